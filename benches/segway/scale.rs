//! Many instances of SegwayPlant in one process, each stepped through 1 s of simulated time (1000 steps of
//! 1 ms, the balancing feedback of the step-cost figure computed from its outputs), on one thread and on every
//! core: time per instance-step, the speed-up, and the heap memory each instance holds.
//!
//! The instances are independent, so on several threads each thread steps its share through the whole second
//! with no synchronisation; a master that couples them would add a barrier per step.

use nalgebra::RowVector4;
use segway_fmu::fmus::Plant;

use crate::c_api::{value_reference, CInstance};
use crate::paper;
use crate::stats::{array, num, object, seconds, Samples};
use crate::ALLOCATOR;

pub const COUNTS: [usize; 5] = [1, 10, 100, 1000, 10_000];

struct Stepping {
    gain: RowVector4<f64>,
    torque_vr: [u32; 1],
    outputs: [u32; 4],
    steps: usize,
}

/// Every instance back to its start (not timed).
fn restart(instances: &mut [CInstance]) {
    instances.iter_mut().for_each(CInstance::restart);
}

impl Stepping {
    fn run(&self, instances: &mut [CInstance]) {
        let mut y = [0.0; 4];
        for k in 0..self.steps {
            let t = k as f64 * 1e-3;
            for instance in instances.iter_mut() {
                instance.get_real(&self.outputs, &mut y);
                let torque = paper::balancing_torque(&self.gain, &y);
                instance.set_real(&self.torque_vr, &[torque]);
                instance.do_step(t, 1e-3);
            }
        }
    }
}

/// `instances` split into `threads` contiguous shares, each run on its own thread.
fn run_parallel(stepping: &Stepping, instances: &mut [CInstance], threads: usize) {
    let share = instances.len().div_ceil(threads);
    std::thread::scope(|scope| {
        for chunk in instances.chunks_mut(share) {
            scope.spawn(move || stepping.run(chunk));
        }
    });
}

/// `steps`: communication steps per run (1000 = 1 s); `budget`: instance-steps to spend per count and mode, at
/// least `min_runs` runs.
pub fn run(steps: usize, budget: usize, min_runs: usize, threads: usize) -> (String, String) {
    let stepping = Stepping {
        gain: paper::balancing_gain(),
        torque_vr: [value_reference::<Plant>("torque")],
        outputs: ["x", "v", "theta", "omega"].map(value_reference::<Plant>),
        steps,
    };
    let mut console = format!(
        "4. Scale: SegwayPlant instances, {steps} steps of 1 ms each, 1 thread vs {threads} threads\n\
         \x20 instances | heap/instance | ns per instance-step, 1 thread | {threads} threads | speed-up\n"
    );
    let mut rows = Vec::new();
    for n in COUNTS {
        let before = ALLOCATOR.live_bytes();
        let mut instances: Vec<CInstance> = (0..n).map(|_| CInstance::new("SegwayPlant")).collect();
        // The Vec of handles is the master's, not the FMU's.
        let heap = (ALLOCATOR.live_bytes() - before - instances.capacity() * std::mem::size_of::<CInstance>()) as f64
            / n as f64;
        let runs = (budget / (n * steps)).max(min_runs);
        let per_step = 1e9 / (n * steps) as f64;
        let (mut single, mut parallel, mut speedup) = (Samples::default(), Samples::default(), Samples::default());
        restart(&mut instances);
        stepping.run(&mut instances);
        for run in 0..runs {
            let single_run = |instances: &mut Vec<CInstance>| {
                restart(instances);
                seconds(|| stepping.run(instances))
            };
            let parallel_run = |instances: &mut Vec<CInstance>| {
                restart(instances);
                seconds(|| run_parallel(&stepping, instances, threads))
            };
            let (s, p) = if run % 2 == 0 {
                let s = single_run(&mut instances);
                (s, parallel_run(&mut instances))
            } else {
                let p = parallel_run(&mut instances);
                (single_run(&mut instances), p)
            };
            single.push(s * per_step);
            parallel.push(p * per_step);
            speedup.push(s / p);
        }
        console += &format!(
            "  {n:>9} | {heap:>9.0} B   | {:>30} | {:>16} | {}\n",
            single.show(0),
            parallel.show(0),
            speedup.show(2)
        );
        rows.push(object(&[
            ("instances", num(n as f64)),
            ("heap_bytes_per_instance", num(heap)),
            ("runs", num(runs as f64)),
            ("single_ns", single.json()),
            ("parallel_ns", parallel.json()),
            ("speedup", speedup.json()),
        ]));
    }
    let json = object(&[("steps", num(steps as f64)), ("threads", num(threads as f64)), ("rows", array(rows))]);
    (json, console)
}
