//! The command line. Without a subcommand it reproduces the paper: it packs every FMU and the system file into the
//! output folder, simulates the paper's scenario by loading the packed Segway FMU through the FMI C API (as any
//! master would), writes the trajectory as CSV and SVG, and prints the key figures beside the paper's.
//! `analysis` prints the paper's open-loop analysis computed from the parameters; `pack` only packs (`--all-platforms`:
//! every platform's binary, or an error); `description` prints a model description; `runs` is the study tool's
//! native engine (see `runs.rs`).

#![deny(unsafe_code)]

mod master;
mod plot;
mod runs;
mod ssp;

use std::f64::consts::PI;
use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};
use nalgebra::{Complex, Matrix4, RowVector4};

use segway_fmu::core::Model as _;
use segway_fmu::fmus::controller::Controller;
use segway_fmu::fmus::Plant;
use segway_fmu::registry;
use segway_fmu::package;
use segway_fmu::segway::control::characteristic_polynomial;
use segway_fmu::segway::analysis::{controllability_matrix, open_loop_poles, rank, transfer_functions};
use segway_fmu::segway::{design_gains, linearization, ControllerParams, Dynamics, Params};

use master::VariableType;

#[derive(Parser)]
#[command(
    version,
    about = "The Segway FMUs: pack them, and reproduce the paper",
    long_about = "The Segway FMUs: pack them, and reproduce the paper.\n\nWithout a subcommand: pack every FMU, Segway.ssp and SegwayME.ssp into --out, simulate the scenario by loading <out>/Segway.fmu through the FMI C API, write <out>/trajectory.csv and <out>/trajectory.svg, and print the key figures beside the paper's.",
    args_conflicts_with_subcommands = true
)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    run: RunArgs,
}

/// The options of the default command.
#[derive(Args)]
struct RunArgs {
    /// θ_i: the tilt the rider holds the rod at, rad (the paper: π/12).
    #[arg(long, default_value_t = PI / 12.0, allow_negative_numbers = true)]
    theta_i: f64,
    /// t_hold: how long the rider holds the rod, s.
    #[arg(long, default_value_t = 3.0, allow_negative_numbers = true)]
    t_hold: f64,
    /// The plant's equations: nonlinear, linear (the paper's state space) or small_angle (the paper's code's
    /// "linear" run, its Figure 7).
    #[arg(long, default_value = "nonlinear", value_parser = parse_dynamics)]
    dynamics: Dynamics,
    /// Simulated time, s.
    #[arg(long, default_value_t = 20.0)]
    stop_time: f64,
    /// Where the FMUs, Segway.ssp, trajectory.csv and trajectory.svg are written.
    #[arg(long, default_value = "target/fmu")]
    out: PathBuf,
}

fn parse_dynamics(name: &str) -> Result<Dynamics, String> {
    Dynamics::ALL.into_iter().find(|d| d.name() == name).ok_or_else(|| {
        let names: Vec<&str> = Dynamics::ALL.iter().map(|d| d.name()).collect();
        format!("'{name}' is not one of {}", names.join(", "))
    })
}

#[derive(Subcommand)]
enum Command {
    /// Pack every FMU into <out>/<identifier>.fmu and the system files into <out>/Segway.ssp (Co-Simulation) and
    /// <out>/SegwayME.ssp (Model Exchange).
    Pack {
        /// Output folder.
        #[arg(long, default_value = "target/fmu")]
        out: PathBuf,
        /// Fail unless every platform's binary of these sources is in the cache (`bash scripts/platforms.sh`
        /// builds them all and packs with this flag).
        #[arg(long)]
        all_platforms: bool,
    },
    /// Print the folder the cross-built binaries of these sources go to (for `scripts/platforms.sh`).
    #[command(hide = true)]
    CacheFolder,
    /// Print the paper's open-loop analysis and the gain design, computed from the parameters, beside the paper's
    /// values.
    Analysis,
    /// Print the generated modelDescription.xml of a model (SegwayPlant writes the committed root file).
    Description {
        /// Model identifier.
        #[arg(default_value = "SegwayPlant")]
        model: String,
    },
    /// The study tool's native engine: run the scenario for each parameter set read on stdin through the packed
    /// Segway FMU's C API, one row of figures per run on stdout (the protocol: src/runs.rs).
    Runs(runs::RunsArgs),
}

/// The paper's scenario, which the system file is parametrized for.
const PAPER_SCENARIO: ssp::Scenario = ssp::Scenario { theta_i: PI / 12.0, t_hold: 3.0, stop_time: 20.0 };

/// Pack with the host's binary and every cross-built binary of the same sources in the cache; with
/// `all_platforms`, refuse when one is missing.
fn pack(out: &Path, all_platforms: bool) -> Result<(), String> {
    let exe = std::env::current_exe().map_err(|e| format!("cannot locate this program: {e}"))?;
    let binary = package::find_cdylib(&exe).ok_or_else(|| {
        format!("the FMU binary was not found beside {}; build it with `cargo build --release`", exe.display())
    })?;
    let host = fs::read(&binary).map_err(|e| format!("{}: {e}", binary.display()))?;
    let cache = package::cache_root();
    let binaries = package::binaries_with_cache(&host, cache.as_deref()).map_err(|e| format!("reading the cache: {e}"))?;
    let missing = binaries.missing();
    if !missing.is_empty() {
        let folder = cache.as_deref().map(package::cached_binaries_folder);
        let place = folder.map_or("no cache folder (neither XDG_CACHE_HOME nor HOME is set)".into(), |f| f.display().to_string());
        let text = format!("no binary of these sources for {} in {place}", missing.join(", "));
        if all_platforms {
            return Err(format!("{text}; `bash scripts/platforms.sh` builds them"));
        }
        println!("not packed: {text} (`bash scripts/platforms.sh` builds and packs every platform)");
    }
    let fmi2_folders: Vec<&str> = binaries.fmi2.iter().map(|(f, _, _)| f.as_str()).collect();
    let fmi3_folders: Vec<&str> = binaries.fmi3.iter().map(|(f, _, _)| f.as_str()).collect();
    println!("binaries: FMI 2.0 {}; FMI 3.0 {}", fmi2_folders.join(", "), fmi3_folders.join(", "));
    let written = package::pack_platforms(registry::MODELS, &binaries, out).map_err(|e| format!("packing failed: {e}"))?;
    let read = |identifier: &str| {
        let path = out.join(format!("{identifier}.fmu"));
        fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))
    };
    let (plant, controller) = (read(Plant::INFO.identifier)?, read(Controller::INFO.identifier)?);
    let mut systems = Vec::new();
    for coupling in [ssp::Coupling::CoSimulation, ssp::Coupling::ModelExchange] {
        let system = ssp::ssp_bytes(&PAPER_SCENARIO, coupling, &plant, &controller)
            .map_err(|e| format!("writing the system file failed: {e}"))?;
        let path = out.join(coupling.file_name());
        fs::write(&path, system).map_err(|e| format!("{}: {e}", path.display()))?;
        systems.push(path);
    }
    for path in written.iter().chain(&systems) {
        let size = fs::metadata(path).map(|m| m.len()).unwrap_or(0);
        println!("wrote {} ({} KiB)", path.display(), size.div_ceil(1024));
    }
    let cross_check = out.join("cross-check");
    let folders = segway_fmu::cross_check::write(&cross_check, out, &fmi2_folders)
        .map_err(|e| format!("writing the cross-check files failed: {e}"))?;
    println!("wrote {} (the FMI cross-check files of {} FMUs)", cross_check.display(), folders.len());
    Ok(())
}

/// The sampled closed loop: one row per communication point.
struct Trajectory {
    time: Vec<f64>,
    /// x, v, θ, ω, torque, x_target per row.
    columns: [Vec<f64>; 6],
    mode: Vec<i32>,
}

const COLUMNS: [&str; 6] = ["x", "v", "theta", "omega", "torque", "x_target"];

impl Trajectory {
    fn column(&self, name: &str) -> &[f64] {
        let i = COLUMNS.iter().position(|c| *c == name).expect("a known column");
        &self.columns[i]
    }

    /// The row at time `t` (the nearest communication point).
    fn row_at(&self, t: f64) -> usize {
        let i = self.time.partition_point(|&s| s < t);
        if i > 0 && (i == self.time.len() || (t - self.time[i - 1]) < (self.time[i] - t)) {
            i - 1
        } else {
            i
        }
    }

    fn csv(&self) -> String {
        let mut text = format!("time,{},mode\n", COLUMNS.join(","));
        for (i, t) in self.time.iter().enumerate() {
            let _ = write!(text, "{t}");
            for column in &self.columns {
                let _ = write!(text, ",{}", column[i]);
            }
            let _ = writeln!(text, ",{}", self.mode[i]);
        }
        text
    }
}

/// The communication grid: every `h` from 0 to `stop`, with `t_hold` itself among the points so that the state
/// at the release is read there.
fn grid(h: f64, stop: f64, t_hold: f64) -> Vec<f64> {
    let n = (stop / h).round() as usize;
    let mut points: Vec<f64> = (0..=n).map(|k| (k as f64 * h).min(stop)).collect();
    points.dedup();
    if points.last().is_some_and(|&t| t < stop) {
        points.push(stop);
    }
    if t_hold > 0.0 && t_hold < stop && !points.iter().any(|t| (t - t_hold).abs() < 1e-9) {
        let at = points.partition_point(|&t| t < t_hold);
        points.insert(at, t_hold);
    }
    points
}

/// The communication step of the main command's simulation: the Segway FMU's results do not depend on it, so it
/// is the output resolution.
const OUTPUT_STEP: f64 = 0.01;

/// Load `fmu` (the packed Segway FMU) through the C API and run `args`'s scenario.
fn simulate(fmu: &Path, args: &RunArgs) -> Result<Trajectory, master::MasterError> {
    let fmu = master::Fmu::load(fmu)?;
    let mut slave = fmu.instantiate("Segway")?;
    slave.setup_experiment(0.0, Some(args.stop_time))?;
    slave.set_real("theta_i", args.theta_i)?;
    slave.set_real("t_hold", args.t_hold)?;
    slave.set_integer("dynamics", args.dynamics.index())?;
    slave.enter_initialization_mode()?;
    slave.exit_initialization_mode()?;
    let reals = slave.references(&COLUMNS, VariableType::Real)?;
    let mode = slave.references(&["mode"], VariableType::Integer)?;
    let points = grid(OUTPUT_STEP, args.stop_time, args.t_hold);
    let mut trajectory = Trajectory { time: Vec::new(), columns: Default::default(), mode: Vec::new() };
    for (k, &t) in points.iter().enumerate() {
        let values = slave.get_reals(&reals)?;
        for (column, value) in trajectory.columns.iter_mut().zip(values) {
            column.push(value);
        }
        trajectory.mode.push(slave.get_integers(&mode)?[0]);
        trajectory.time.push(t);
        if let Some(&next) = points.get(k + 1) {
            slave.do_step(t, next - t)?;
        }
    }
    slave.terminate()?;
    Ok(trajectory)
}

/// The figures the main command prints.
struct Figures {
    v_ref: f64,
    x_release: f64,
    v_release: f64,
    x_target: f64,
    x_end: f64,
    /// Time after which x stays within 2 % of the mode-2 travel of the target.
    settling_time: Option<f64>,
    /// (the torque of largest magnitude, at t)
    peak_torque: (f64, f64),
    /// (the velocity of largest magnitude after the release, at t)
    peak_v: (f64, f64),
    /// (the tilt furthest past upright, on the side opposite θ_i, after the release, at t)
    theta_overshoot: (f64, f64),
}

/// The band of the settling time, as a fraction of the distance travelled in mode 2.
const SETTLING_BAND: f64 = 0.02;

fn figures(tr: &Trajectory, theta_i: f64, t_hold: f64, v_ref: f64) -> Figures {
    let release = tr.row_at(t_hold);
    let (x, v, theta, torque) = (tr.column("x"), tr.column("v"), tr.column("theta"), tr.column("torque"));
    let x_target = tr.column("x_target")[tr.time.len() - 1];
    let band = SETTLING_BAND * (x_target - x[release]).abs();
    let last_outside = (release..tr.time.len()).rev().find(|&i| (x[i] - x_target).abs() > band);
    let settling_time = match last_outside {
        Some(i) if i + 1 < tr.time.len() => Some(tr.time[i + 1]),
        Some(_) => None,
        None => Some(tr.time[release]),
    };
    let extreme = |values: &[f64], from: usize, key: &dyn Fn(f64) -> f64| {
        let i = (from..values.len()).max_by(|&a, &b| key(values[a]).total_cmp(&key(values[b]))).unwrap_or(from);
        (values[i], tr.time[i])
    };
    Figures {
        v_ref,
        x_release: x[release],
        v_release: v[release],
        x_target,
        x_end: x[x.len() - 1],
        settling_time,
        peak_torque: extreme(torque, 0, &f64::abs),
        peak_v: extreme(v, release, &f64::abs),
        theta_overshoot: extreme(theta, release, &|t| -t * theta_i.signum()),
    }
}

/// One printed line: quantity, this run, the reference of docs/model.md, the paper's.
fn line(quantity: &str, run: String, reference: &str, paper: &str) -> String {
    format!("  {quantity:<36} {run:>18}   {reference:<32} {paper}\n")
}

fn report(f: &Figures, args: &RunArgs, paper_scenario: bool) -> String {
    // docs/model.md's and the paper's figures are for the paper's scenario only.
    let refs = |reference: &'static str, paper: &'static str| if paper_scenario { (reference, paper) } else { ("", "") };
    let mut text = format!(
        "Closed loop: theta_i = {} rad, t_hold = {} s, {} plant, {} s (Segway FMU through the FMI C API)\n\n",
        args.theta_i,
        args.t_hold,
        args.dynamics.name(),
        args.stop_time
    );
    text += &line("quantity", "this run".into(), "reference (docs/model.md)", "paper");
    let rows: [(&str, String, (&str, &str)); 9] = [
        ("v_ref (m/s)", format!("{:.6}", f.v_ref), refs("2.681685", "-")),
        ("x(t_hold) (m)", format!("{:.6}", f.x_release), refs("6.544749", "about 7 (Fig. 7, 8)")),
        ("v(t_hold) (m/s)", format!("{:.6}", f.v_release), refs("2.416747", "around 2.5 (Fig. 8)")),
        ("stop target x_target (m)", format!("{:.5}", f.x_target), refs("14.27834", "-")),
        (
            "stop position x(end) (m)",
            format!("{:.5}", f.x_end),
            refs("14.27733 (t = 20 s)", "around 14 (Fig. 7), roughly 15 (text)"),
        ),
        (
            "settling time, x within 2 % (s)",
            f.settling_time.map_or("not settled".into(), |t| format!("{t:.2}")),
            refs("-", "about 12 (Fig. 7, 8)"),
        ),
        ("peak torque (N.m) at t (s)", format!("{:.5} at {:.2}", f.peak_torque.0, f.peak_torque.1), refs("3.74403 at 3 (after the switch)", "-")),
        ("peak v after release (m/s) at t (s)", format!("{:.4} at {:.2}", f.peak_v.0, f.peak_v.1), refs("3.652 at 3.31", "-")),
        (
            "theta overshoot (rad) at t (s)",
            format!("{:.4} at {:.2}", f.theta_overshoot.0, f.theta_overshoot.1),
            refs("-0.1781 at 4.62", "a minor overshoot below 0 (text)"),
        ),
    ];
    for (quantity, run, (reference, paper)) in rows {
        text += &line(quantity, run, reference, paper);
    }
    if !paper_scenario {
        text += "\n  (the references are for theta_i = pi/12, t_hold = 3 s, the nonlinear plant and 20 s: not shown)\n";
    }
    text
}

/// Pack, simulate, write the CSV and the plot, print the figures.
fn reproduce(args: &RunArgs) -> Result<(), String> {
    if !(args.stop_time > 0.0 && args.stop_time.is_finite()) {
        return Err(format!("--stop-time {} must be positive", args.stop_time));
    }
    pack(&args.out, false)?;
    let fmu = args.out.join("Segway.fmu");
    let trajectory = simulate(&fmu, args).map_err(|e| format!("simulating {}: {e}", fmu.display()))?;
    let csv_path = args.out.join("trajectory.csv");
    fs::write(&csv_path, trajectory.csv()).map_err(|e| format!("{}: {e}", csv_path.display()))?;
    let cp = ControllerParams { theta_i: args.theta_i, t_hold: args.t_hold, ..ControllerParams::default() };
    let v_ref = segway_fmu::segway::control::v_ref(&cp);
    let f = figures(&trajectory, args.theta_i, args.t_hold, v_ref);
    let svg_path = args.out.join("trajectory.svg");
    let title = format!(
        "Segway closed loop: theta_i = {:.4} rad, t_hold = {} s, {} plant",
        args.theta_i,
        args.t_hold,
        args.dynamics.name()
    );
    let panels = [
        plot::Panel { label: "x (m)", values: trajectory.column("x"), references: vec![(f.x_target, format!("x_target = {:.3} m", f.x_target))] },
        plot::Panel { label: "v (m/s)", values: trajectory.column("v"), references: vec![(v_ref, format!("v_ref = {v_ref:.3} m/s"))] },
        plot::Panel { label: "theta (rad)", values: trajectory.column("theta"), references: vec![] },
        plot::Panel { label: "omega (rad/s)", values: trajectory.column("omega"), references: vec![] },
        plot::Panel { label: "torque (N.m)", values: trajectory.column("torque"), references: vec![] },
    ];
    let release = format!("release, t = {} s", args.t_hold);
    plot::write_svg(&svg_path, &title, &trajectory.time, &panels, &[(args.t_hold, &release)])?;
    println!("wrote {} and {}\n", csv_path.display(), svg_path.display());
    let paper_scenario = args.theta_i == PAPER_SCENARIO.theta_i
        && args.t_hold == PAPER_SCENARIO.t_hold
        && args.dynamics == Dynamics::Nonlinear
        && args.stop_time == PAPER_SCENARIO.stop_time;
    print!("{}", report(&f, args, paper_scenario));
    Ok(())
}

fn complex(z: &Complex<f64>) -> String {
    if z.im.abs() < 1e-12 * z.norm().max(1.0) {
        format!("{:.6}", z.re)
    } else {
        format!("{:.6}{:+.6}j", z.re, z.im)
    }
}

fn list(values: &[Complex<f64>]) -> String {
    values.iter().map(complex).collect::<Vec<_>>().join(", ")
}

/// `s^4 + a3 s^3 + a2 s^2 + a1 s + a0` from `[a0, a1, a2, a3]`.
fn polynomial(coefficients: &[f64; 4]) -> String {
    let mut text = String::from("s^4");
    for (power, c) in coefficients.iter().enumerate().rev() {
        let c = if c.abs() < 1e-9 { 0.0 } else { *c };
        let sign = if c < 0.0 { '-' } else { '+' };
        let term = match power {
            0 => String::new(),
            1 => " s".to_string(),
            p => format!(" s^{p}"),
        };
        let _ = write!(text, " {sign} {:.4}{term}", c.abs());
    }
    text
}

fn row(values: &RowVector4<f64>) -> String {
    format!("[{}]", values.iter().map(|v| format!("{v:.6}")).collect::<Vec<_>>().join(", "))
}

/// The analysis of the paper's Section III and the gain design of Section IV, from the default parameters.
fn analysis() -> Result<String, String> {
    let c = Params::default().coefficients();
    let cp = ControllerParams::default();
    let mut text = String::from("Open-loop analysis of the linear model (paper Section III), K = 6\n\n");
    let paper_tf = [
        "4.3735 (s-2.062)(s+2.062) / (s^2 (s-2.597)(s+2.597))",
        "4.3735 s (s-2.062)(s+2.062) / (s^2 (s-2.597)(s+2.597))",
        "-2.927 s^2 / (s^2 (s-2.597)(s+2.597))",
        "-2.927 s^3 / (s^2 (s-2.597)(s+2.597))",
    ];
    let paper_zeros = ["±2.062", "±2.062, 0", "0, 0", "0, 0, 0"];
    let names = ["G1 = X/T", "G2 = V/T", "G3 = theta/T", "G4 = omega/T"];
    for (i, tf) in transfer_functions(&c).iter().enumerate() {
        let _ = writeln!(text, "  {}:  {tf}", names[i]);
        let _ = writeln!(text, "  {:>14}  paper (Table 3): {}", "", paper_tf[i]);
        let _ = writeln!(text, "  {:>14}  zeros {}   (paper, Table 4: {})", "", list(&tf.zeros()), paper_zeros[i]);
        let _ = writeln!(text, "  {:>14}  poles {}   (paper: ±2.597, 0, 0)\n", "", list(&tf.poles()));
    }
    let _ = writeln!(text, "  open-loop poles (eigenvalues of A): {}   (docs/model.md: 0, 0, ±2.596638)\n", list(&open_loop_poles(&c)));
    let ctrb = controllability_matrix(&c);
    let paper_ctrb: Matrix4<f64> = Matrix4::new(
        0.0, 4.3735, 0.0, 10.8885, 4.3735, 0.0, 10.8885, 0.0, 0.0, -2.9270, 0.0, -19.7354, -2.9270, 0.0, -19.7354, 0.0,
    );
    text += "  controllability matrix [B AB A^2B A^3B]                paper\n";
    for i in 0..4 {
        let ours: Vec<String> = ctrb.row(i).iter().map(|v| format!("{v:>10.4}")).collect();
        let theirs: Vec<String> = paper_ctrb.row(i).iter().map(|v| format!("{v:>9.4}")).collect();
        let _ = writeln!(text, "    {}      {}", ours.join(""), theirs.join(""));
    }
    let _ = writeln!(text, "  rank {}   (paper: full rank, 4)\n", rank(&ctrb));

    let gains = design_gains(&c, &cp).map_err(|e| e.to_string())?;
    let (a, b) = linearization(&c);
    let eig = |k: &RowVector4<f64>| {
        let mut e: Vec<Complex<f64>> = (a - b * k).complex_eigenvalues().iter().copied().collect();
        e.sort_by(|p, q| q.re.total_cmp(&p.re).then(q.im.total_cmp(&p.im)));
        e
    };
    text += "Gains by pole placement in controllable canonical form, K = K_canon Cx Cz^-1 (paper Section IV)\n\n";
    let _ = writeln!(text, "  mode 1, K_canon = {:?}, then K1(1) := 0", cp.canon_mode1);
    let _ = writeln!(text, "    K1 = {}", row(&gains.mode1));
    let _ = writeln!(text, "    paper:  [0, -0.8064, -21.5634, -38.7861]");
    let _ = writeln!(text, "    det(sI - A + B K1) = {}", polynomial(&characteristic_polynomial(&(a - b * gains.mode1))));
    let _ = writeln!(text, "    paper:               s^4 + 110 s^3 + 54.2575 s^2 + 15 s (from its text's K_canon [0, 15, 61, 110])");
    let _ = writeln!(text, "    eig(A - B K1) = {}", list(&eig(&gains.mode1)));
    let _ = writeln!(text, "    paper: a pole at 0, one at about -109.56, a dominant pair of damping 0.668");
    let _ = writeln!(text, "  mode 2, K_canon = {:?}", cp.canon_mode2);
    let _ = writeln!(text, "    K2 = {}", row(&gains.mode2));
    let _ = writeln!(text, "    paper:  [-0.4839, -1.6129, -13.7056, -7.5347]");
    let _ = writeln!(text, "    eig(A - B K2) = {}", list(&eig(&gains.mode2)));
    let _ = writeln!(text, "    docs/model.md: -12.7244, -0.50020, -0.88769 ± 0.79124j");
    Ok(text)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match cli.command {
        None => reproduce(&cli.run),
        Some(Command::Pack { out, all_platforms }) => pack(&out, all_platforms),
        Some(Command::Runs(args)) => runs::serve(&args),
        Some(Command::CacheFolder) => match package::cache_root() {
            Some(cache) => {
                println!("{}", package::cached_binaries_folder(&cache).display());
                Ok(())
            }
            None => Err("no cache folder: neither XDG_CACHE_HOME nor HOME is set".into()),
        },
        Some(Command::Analysis) => analysis().map(|text| print!("{text}")),
        Some(Command::Description { model }) => match registry::entry(&model) {
            Some(entry) => package::dated_description(&(entry.description)())
                .map(|text| print!("{text}"))
                .map_err(|e| e.to_string()),
            None => Err(format!("unknown model '{model}'; the models are {}", registry::known())),
        },
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(message) => {
            eprintln!("error: {message}");
            ExitCode::FAILURE
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_holds_the_release_point() {
        let g = grid(0.01, 1.0, 0.333);
        assert!(g.contains(&0.333));
        assert_eq!(g.len(), 102);
        assert!(g.windows(2).all(|w| w[1] > w[0]));
        assert_eq!(grid(0.5, 1.0, 0.5), vec![0.0, 0.5, 1.0]);
        // A stop time off the grid is still the last point.
        assert_eq!(grid(0.5, 1.1, 0.5), vec![0.0, 0.5, 1.0, 1.1]);
        assert_eq!(grid(0.5, 1.3, 0.5), vec![0.0, 0.5, 1.0, 1.3]);
    }

    #[test]
    fn dynamics_names_parse() {
        for d in Dynamics::ALL {
            assert_eq!(parse_dynamics(d.name()), Ok(d));
        }
        assert!(parse_dynamics("quadratic").unwrap_err().contains("small_angle"));
    }
}
