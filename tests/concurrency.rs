//! Many instances of each FMU stepping in parallel threads give results bit-identical to the same instances
//! stepped one after another: instances share nothing (no global state), so the thread they run on cannot matter.

mod common;

use std::thread;

use common::*;
use segway_fmu::registry::MODELS;

const INSTANCES: usize = 16;
const STEPS: usize = 300;

/// Instance `k` of `identifier`, made different from the others by one input or parameter, run for `STEPS` steps
/// of 10 ms: the Real values after every step, bit for bit.
fn run(identifier: &'static str, k: usize) -> Vec<Vec<u64>> {
    let slave = Slave::new(identifier);
    let nudge = 0.01 * k as f64;
    match identifier {
        "SegwayPlant" => {
            slave.initialize(None);
            slave.ok(slave.set_real("torque", nudge), "fmi2SetReal(torque)");
        }
        "SegwayController" => {
            slave.initialize(None);
            slave.ok(slave.set_reals(&[("v", nudge), ("omega", -nudge)]), "fmi2SetReal(inputs)");
        }
        _ => {
            slave.ok(slave.set_real("theta_i", 0.2 + nudge), "fmi2SetReal(theta_i)");
            slave.initialize(None);
        }
    }
    let mut t = 0.0;
    (0..STEPS)
        .map(|_| {
            slave.ok(slave.step(t, 0.01), "fmi2DoStep");
            t += 0.01;
            slave.real_values()
        })
        .collect()
}

#[test]
fn instances_stepping_in_parallel_threads_match_sequential_runs_bit_for_bit() {
    for model in MODELS {
        let id = model.identifier;
        let sequential: Vec<_> = (0..INSTANCES).map(|k| run(id, k)).collect();
        let parallel: Vec<_> = thread::scope(|scope| {
            let handles: Vec<_> = (0..INSTANCES).map(|k| scope.spawn(move || run(id, k))).collect();
            handles.into_iter().map(|h| h.join().expect("a thread panicked")).collect()
        });
        for k in 0..INSTANCES {
            assert_eq!(parallel[k], sequential[k], "{id} instance {k}");
        }
        // The instances really differ from one another, so the comparison above could have failed.
        assert_ne!(sequential[0], sequential[1], "{id}");
        println!("{id}: {INSTANCES} instances x {STEPS} steps in parallel threads, bit-identical to sequential");
    }
}
