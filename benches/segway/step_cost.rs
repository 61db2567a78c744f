//! The cost of one co-simulation step: each FMU through its exported C functions against the same domain code
//! called directly (the limit: no FMI layer). The two paths compute the same trajectory, checked bit for bit, and
//! are timed alternately so that the machine's noise hits both alike; the ratio is taken per pair.

use std::hint::black_box;

use nalgebra::RowVector4;
use segway_fmu::fmus::plant::PAPER_TILT;
use segway_fmu::fmus::closed_loop::Segway;
use segway_fmu::fmus::controller::{switch_tolerance, Controller};
use segway_fmu::fmus::Plant;
use segway_fmu::integrate::Stepper;
use segway_fmu::segway::control::{self, stop_target};
use segway_fmu::segway::{derivative, Dynamics, Mode, Params, State};

use crate::c_api::{value_reference, CInstance};
use crate::paper;
use crate::stats::{num, object, seconds, text, Samples};
use crate::ALLOCATOR;

/// How many times and how long each figure is measured.
#[derive(Clone, Copy, Debug)]
pub struct Effort {
    /// Timed pairs (FMU, direct).
    pub pairs: usize,
    /// Communication steps per timed run.
    pub steps: usize,
}

/// The communication step of every timing, s.
pub const H: f64 = 1e-3;

/// Timings of one FMU against its no-FMI limit.
pub struct Comparison {
    pub name: &'static str,
    /// Steps per timed run.
    pub steps: usize,
    /// What one step of the FMU path does.
    pub calls: &'static str,
    pub fmu_ns: Samples,
    pub direct_ns: Samples,
    pub ratio: Samples,
    /// Right-hand-side evaluations per step (the stepper's work, the same on both paths).
    pub evaluations_per_step: f64,
    /// Heap allocations per step on the FMU path.
    pub allocations_per_step: f64,
}

impl Comparison {
    pub fn json(&self) -> String {
        object(&[
            ("name", text(self.name)),
            ("steps", num(self.steps as f64)),
            ("calls", text(self.calls)),
            ("fmu_ns", self.fmu_ns.json()),
            ("direct_ns", self.direct_ns.json()),
            ("ratio", self.ratio.json()),
            ("evaluations_per_step", num(self.evaluations_per_step)),
            ("allocations_per_step", num(self.allocations_per_step)),
        ])
    }

    pub fn console(&self) -> String {
        format!(
            "  {:<18} FMU {:>10} ns/step   direct {:>10} ns/step   ratio {}   ({:.1} rhs/step, {} allocations/step)\n",
            self.name,
            self.fmu_ns.show(0),
            self.direct_ns.show(0),
            self.ratio.show(3),
            self.evaluations_per_step,
            self.allocations_per_step
        )
    }
}

/// Times `fmu` and `direct` (each returns a checksum of its trajectory and runs `steps` steps), alternating which
/// goes first; both must return the same checksum.
fn compare(
    name: &'static str,
    calls: &'static str,
    effort: Effort,
    evaluations_per_step: f64,
    mut fmu: impl FnMut() -> f64,
    mut direct: impl FnMut() -> f64,
) -> Comparison {
    // Warm-up, and the check that both paths compute the same thing.
    let before = ALLOCATOR.allocations();
    let (a, b) = (fmu(), direct());
    let allocations = ALLOCATOR.allocations() - before;
    assert_eq!(a.to_bits(), b.to_bits(), "{name}: the FMU and the direct path disagree ({a} vs {b})");
    let (fmu_ns, direct_ns, ratio) = alternately(effort, fmu, direct);
    Comparison {
        name,
        steps: effort.steps,
        calls,
        fmu_ns,
        direct_ns,
        ratio,
        evaluations_per_step,
        // The warm-up run on the FMU path includes no instantiation: anything counted is per step.
        allocations_per_step: allocations as f64 / effort.steps as f64,
    }
}

/// Times `a` and `b` (each runs `effort.steps` steps) in `effort.pairs` pairs, alternating which goes first:
/// (a's ns per step, b's ns per step, the ratio a/b per pair).
pub fn alternately<A, B>(effort: Effort, mut a: impl FnMut() -> A, mut b: impl FnMut() -> B) -> (Samples, Samples, Samples) {
    let per_step = 1e9 / effort.steps as f64;
    let (mut a_ns, mut b_ns, mut ratio) = (Samples::default(), Samples::default(), Samples::default());
    for pair in 0..effort.pairs {
        let (ta, tb) = if pair % 2 == 0 {
            let ta = seconds(|| { black_box(a()); });
            (ta, seconds(|| { black_box(b()); }))
        } else {
            let tb = seconds(|| { black_box(b()); });
            (seconds(|| { black_box(a()); }), tb)
        };
        a_ns.push(ta * per_step);
        b_ns.push(tb * per_step);
        ratio.push(ta / tb);
    }
    (a_ns, b_ns, ratio)
}

/// What drives the plant in a timing run.
#[derive(Clone, Copy)]
pub enum Drive {
    /// The balancing state feedback, set as the `torque` input before every step.
    Balanced,
    /// No input at all: the rod released at π/12 falls and swings, as in the fmpy comparison (which sets no
    /// input and reads the four outputs after every step).
    Free,
}

/// SegwayPlant: [set torque,] fmi2DoStep, get x, v, theta, omega; against `Stepper::advance` of `derivative`.
pub fn plant(drive: Drive, effort: Effort) -> Comparison {
    let gain = match drive {
        Drive::Balanced => paper::balancing_gain(),
        Drive::Free => RowVector4::zeros(),
    };
    let set_torque = matches!(drive, Drive::Balanced);
    let torque_of = move |y: &[f64; 4]| paper::balancing_torque(&gain, y);
    let torque_vr = [value_reference::<Plant>("torque")];
    let outputs = ["x", "v", "theta", "omega"].map(value_reference::<Plant>);
    let steps = effort.steps;

    let mut instance = CInstance::new("SegwayPlant");
    let fmu = move || {
        instance.restart();
        let mut y = [0.0; 4];
        instance.get_real(&outputs, &mut y);
        for k in 0..steps {
            if set_torque {
                instance.set_real(&torque_vr, &[torque_of(&y)]);
            }
            instance.do_step(k as f64 * H, H);
            instance.get_real(&outputs, &mut y);
        }
        y.iter().sum::<f64>()
    };

    let c = Params::default().coefficients();
    let stepper = Stepper::default();
    let mut evaluations = 0u64;
    let direct = |count: &mut u64| {
        let mut s = State::new(0.0, 0.0, PAPER_TILT, 0.0);
        for k in 0..steps {
            let torque = if set_torque { torque_of(&[s[0], s[1], s[2], s[3]]) } else { 0.0 };
            let out = stepper.advance(|_, y| derivative(&c, Dynamics::Nonlinear, y, torque), k as f64 * H, &s, H);
            *count += out.evaluations as u64;
            s = out.y;
        }
        s.iter().sum::<f64>()
    };
    direct(&mut evaluations);
    let per_step = evaluations as f64 / steps as f64;
    let (name, calls) = match drive {
        Drive::Balanced => (
            "SegwayPlant",
            "fmi2SetReal(torque), fmi2DoStep(h = 1 ms), fmi2GetReal(x, v, theta, omega); balancing feedback",
        ),
        Drive::Free => (
            "SegwayPlant, free",
            "fmi2DoStep(h = 1 ms), fmi2GetReal(x, v, theta, omega); no input, the rod falls (fmpy's run)",
        ),
    };
    compare(name, calls, effort, per_step, fmu, move || direct(&mut 0))
}

/// The plant states the controller is fed: the paper's closed loop sampled every 1 ms from t = 0, through the
/// release at 3 s when there are enough steps.
pub fn sampled_closed_loop(steps: usize) -> Vec<State> {
    let mut closed_loop = paper::closed_loop();
    let stepper = Stepper::default();
    (0..steps)
        .map(|_| {
            let s = closed_loop.s;
            closed_loop.advance(H, &stepper).expect("the scenario runs");
            s
        })
        .collect()
}

/// SegwayController: set x, v, theta, omega, fmi2DoStep, get torque; against the control law called directly,
/// with the controller's release: the mode follows the clock, and the stop target latches at the first
/// communication point at or after t_hold.
pub fn controller(effort: Effort) -> Comparison {
    let states = sampled_closed_loop(effort.steps);
    let inputs = ["x", "v", "theta", "omega"].map(value_reference::<Controller>);
    let torque_vr = [value_reference::<Controller>("torque")];

    let mut instance = CInstance::new("SegwayController");
    let fed = states.clone();
    let fmu = move || {
        instance.restart();
        let mut sum = 0.0;
        let mut torque = [0.0];
        for (k, s) in fed.iter().enumerate() {
            instance.set_real(&inputs, &[s[0], s[1], s[2], s[3]]);
            instance.do_step(k as f64 * H, H);
            instance.get_real(&torque_vr, &mut torque);
            sum += torque[0];
        }
        sum
    };

    let closed_loop = paper::closed_loop();
    let (gains, cp, v_ref) = (closed_loop.gains, closed_loop.cp, closed_loop.v_ref);
    let released = move |t: f64| t >= cp.t_hold - switch_tolerance(cp.t_hold);
    let direct = move || {
        let mut latched = None;
        let mut sum = 0.0;
        for (k, s) in states.iter().enumerate() {
            let t = k as f64 * H;
            if latched.is_none() && released(t) {
                latched = Some(stop_target(s, &cp));
            }
            let mode = if latched.is_some() || released(t + H) { Mode::Balance } else { Mode::Hold };
            let x_target = latched.unwrap_or_else(|| stop_target(s, &cp));
            sum += control::torque(mode, &gains, &cp, s, v_ref, x_target);
        }
        sum
    };
    compare(
        "SegwayController",
        "fmi2SetReal(x, v, theta, omega), fmi2DoStep(h = 1 ms), fmi2GetReal(torque); the paper's closed loop sampled",
        effort,
        0.0,
        fmu,
        direct,
    )
}

/// The Segway closed-loop FMU through the 20 s scenario: fmi2DoStep, get x, v, theta, omega, torque; against the
/// domain's `ClosedLoop::advance` (the same stepper over the same continuous loop, the switch at t_hold).
pub fn closed_loop(effort: Effort) -> Comparison {
    let outputs = ["x", "v", "theta", "omega", "torque"].map(value_reference::<Segway>);
    let steps = effort.steps;
    let mut instance = CInstance::new("Segway");
    let fmu = move || {
        instance.restart();
        let mut y = [0.0; 5];
        for k in 0..steps {
            instance.do_step(k as f64 * H, H);
            instance.get_real(&outputs, &mut y);
        }
        y.iter().sum::<f64>()
    };
    let stepper = Stepper::default();
    let mut evaluations = 0u64;
    let direct = |count: &mut u64| {
        let mut closed_loop = paper::closed_loop();
        let mut y = [0.0; 5];
        for _ in 0..steps {
            *count += closed_loop.advance(H, &stepper).expect("the scenario runs") as u64;
            let s = closed_loop.s;
            y = [s[0], s[1], s[2], s[3], closed_loop.torque()];
        }
        y.iter().sum::<f64>()
    };
    direct(&mut evaluations);
    compare(
        "Segway (closed loop)",
        "fmi2DoStep(h = 1 ms), fmi2GetReal(x, v, theta, omega, torque); the paper's 20 s scenario",
        effort,
        evaluations as f64 / steps as f64,
        fmu,
        move || direct(&mut 0),
    )
}
