//! The benchmark suite of segway-fmu (`cargo bench`; `scripts/bench.sh` runs it with the fmpy side and writes the
//! report). A hand-written harness rather than criterion: the figures that count are ratios of two paths timed
//! alternately in one run, the work–precision study and the scale study are not micro-benchmarks, the heap is
//! measured with a counting allocator, and the quick mode must finish in seconds.
//!
//!   cargo bench --bench segway -- [--quick] [--out DIR] [--c-dir DIR]
//!
//! Prints a table and writes DIR/rust.json (default target/bench/full, or target/bench/quick with --quick).
//! `--c-dir` names where scripts/bench.sh built the C programs of benches/c; without it the comparison with C is
//! left out. Run by `cargo test --benches` (no --bench flag), it takes the quick mode.
//! `--count KIND STEPS OF --c-dir DIR` runs one path only, STEPS steps of a run of OF, for callgrind (see
//! against_c.rs).
//! `--against-c-only --c-dir DIR` runs only the comparison with C (section 1b, full counts) and prints it, for
//! judging a change to the hot path in a minute rather than the whole report's several.

mod against_c;
mod alloc;
mod c_api;
mod paper;
mod precision;
mod scale;
mod stats;
mod step_cost;

use std::path::PathBuf;

use stats::{array, num, object, text};
use step_cost::Effort;

#[global_allocator]
static ALLOCATOR: alloc::Counting = alloc::Counting::new();

struct Options {
    quick: bool,
    out: PathBuf,
    c_dir: Option<PathBuf>,
    count: Option<(String, usize, usize)>,
    against_c_only: bool,
}

fn options() -> Options {
    let mut quick = false;
    let mut benching = false;
    let mut out = None;
    let mut c_dir = None;
    let mut count = None;
    let mut against_c_only = false;
    let mut args = std::env::args().skip(1);
    while let Some(arg) = args.next() {
        match arg.as_str() {
            "--quick" => quick = true,
            "--out" => out = Some(PathBuf::from(args.next().expect("--out needs a directory"))),
            "--c-dir" => c_dir = Some(PathBuf::from(args.next().expect("--c-dir needs a directory"))),
            "--count" => {
                let kind = args.next().expect("--count needs a kind");
                let steps = args.next().and_then(|n| n.parse().ok()).expect("--count needs a number of steps");
                let of = args.next().and_then(|n| n.parse().ok()).expect("--count needs the steps of the run");
                count = Some((kind, steps, of));
            }
            "--against-c-only" => against_c_only = true,
            // cargo bench passes --bench; filters are not supported (every figure belongs to one report).
            "--bench" => benching = true,
            other => panic!("unknown argument {other}: expected --quick, --out DIR, --c-dir DIR, --count KIND N OF or --against-c-only"),
        }
    }
    // Without --bench the binary runs as a test (`cargo test --benches`): the quick mode, not minutes of timing.
    let quick = quick || !benching;
    let out = out.unwrap_or_else(|| PathBuf::from(if quick { "target/bench/quick" } else { "target/bench/full" }));
    Options { quick, out, c_dir, count, against_c_only }
}

/// The processor's model name, as /proc/cpuinfo gives it (empty where there is none).
fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|info| {
            info.lines().find(|l| l.starts_with("model name")).and_then(|l| l.split(':').nth(1)).map(|m| m.trim().to_string())
        })
        .unwrap_or_default()
}

/// The 1-minute load average (NaN where there is none): how busy the shared machine was.
fn load_average() -> f64 {
    std::fs::read_to_string("/proc/loadavg")
        .ok()
        .and_then(|l| l.split_whitespace().next().and_then(|x| x.parse().ok()))
        .unwrap_or(f64::NAN)
}

fn main() {
    let options = options();
    if let Some((kind, steps, of)) = &options.count {
        against_c::count_mode(options.c_dir.as_deref().expect("--count needs --c-dir"), kind, *steps, *of);
        return;
    }
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    let effort = if options.quick { Effort { pairs: 3, steps: 100 } } else { Effort { pairs: 101, steps: 1000 } };
    // The free plant is timed over exactly the run the fmpy comparison makes (fmpy_bench.py reads the count from
    // the JSON), so that the share of fmpy's loop time spent in the FMU compares like with like.
    let fmpy_effort = if options.quick { Effort { pairs: 3, steps: 1_000 } } else { Effort { pairs: 15, steps: 100_000 } };
    // The controller costs little per step: it is timed over the whole 20 s scenario (4 s, past the release, in
    // the quick mode).
    let controller_effort =
        if options.quick { Effort { pairs: 3, steps: 4_000 } } else { Effort { pairs: 101, steps: 20_000 } };
    // The closed loop is timed over the paper's whole scenario (20 s at 1 ms; 4 s in the quick mode).
    let scenario_effort =
        if options.quick { Effort { pairs: 3, steps: 4_000 } } else { Effort { pairs: 21, steps: 20_000 } };
    if options.against_c_only {
        let c = options.c_dir.as_deref().and_then(against_c::CPrograms::load).expect("--against-c-only needs --c-dir");
        print!("{}", against_c::plant(&c, effort, true).console());
        print!("{}", against_c::controller(&c, controller_effort, true).console());
        print!("{}", against_c::controller_fmi3(&c, controller_effort, true).console());
        return;
    }
    println!(
        "segway-fmu benchmarks ({} mode), {cores} cores, {}",
        if options.quick { "quick" } else { "full" },
        cpu_model()
    );
    let started = std::time::Instant::now();
    let load_at_start = load_average();

    println!(
        "\n1. Cost of one co-simulation step, h = 1 ms: median [interquartile range] of {} runs of {} steps \
         ({} of {} for the free plant)",
        effort.pairs, effort.steps, fmpy_effort.pairs, fmpy_effort.steps
    );
    let comparisons = vec![
        step_cost::plant(step_cost::Drive::Balanced, effort),
        step_cost::plant(step_cost::Drive::Free, fmpy_effort),
        step_cost::controller(controller_effort),
        step_cost::closed_loop(scenario_effort),
    ];
    for c in &comparisons {
        print!("{}", c.console());
    }

    let c_programs = options.c_dir.as_deref().and_then(against_c::CPrograms::load);
    let against_c = match &c_programs {
        None => {
            println!("\n1b. Against plain C: left out (the C programs of benches/c are built by scripts/bench.sh)");
            Vec::new()
        }
        Some(c) => {
            println!("\n1b. Against plain C doing the same job, h = 1 ms, with instructions per step (callgrind)");
            let rows = vec![
                against_c::plant(c, effort, true),
                against_c::controller(c, controller_effort, true),
                against_c::controller_fmi3(c, controller_effort, true),
            ];
            for row in &rows {
                print!("{}", row.console());
            }
            rows
        }
    };

    let precision = precision::run(options.quick);
    println!("\n{}", precision.1);

    let (scale_json, scale_console) = if options.quick {
        scale::run(10, 0, 1, cores)
    } else {
        scale::run(1000, 20_000_000, 3, cores)
    };
    println!("{scale_console}");

    let json = object(&[
        ("mode", text(if options.quick { "quick" } else { "full" })),
        ("cores", num(cores as f64)),
        ("cpu", text(&cpu_model().replace('"', "'"))),
        ("fmpy_steps", num(fmpy_effort.steps as f64)),
        ("step_cost", array(comparisons.iter().map(|c| c.json()))),
        ("against_c", array(against_c.iter().map(|c| c.json()))),
        ("precision", precision.0),
        ("scale", scale_json),
        ("seconds", num(started.elapsed().as_secs_f64())),
        ("load_average", array([num(load_at_start), num(load_average())])),
    ]);
    std::fs::create_dir_all(&options.out).expect("the output directory can be made");
    let path = options.out.join("rust.json");
    std::fs::write(&path, json + "\n").expect("the results can be written");
    println!("wrote {} ({:.0} s)", path.display(), started.elapsed().as_secs_f64());
}
