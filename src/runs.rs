//! `segway-fmu runs`: the study tool's native engine. It loads a packed Segway FMU through the FMI C API (the
//! master of `master.rs`, as any importer would), reads parameter sets on stdin, runs the paper's scenario for
//! each on one instance reset between runs, and writes one row of figures per run on stdout. The study tool
//! (`python/segway_study/native.py`) keeps one such process per worker thread and hands it its batches.
//!
//! The FMI calls of a run, and the figures computed from what they return, are those of the study tool's fmpy
//! engine (`python/segway_study/runner.py`), call for call and in the same order, so that both engines give the
//! same bits: fmi2Instantiate once (or fmi2Reset after a completed run), fmi2SetupExperiment (no tolerance, the
//! stop time), one fmi2Set* per value in the order given, fmi2EnterInitializationMode,
//! fmi2ExitInitializationMode, fmi2GetReal of t_hold, then at each communication point k·h fmi2GetReal of
//! x, v, θ, ω and the torque, fmi2GetRealOutputDerivatives of v (order 2) inside the jerk window, and fmi2DoStep
//! but after the last; fmi2GetReal of x_target at the end. A run that fails frees its instance; the next one
//! makes a new instance. Where the engines would part: a status of fmi2Warning fails the run here (the
//! master takes every status but fmi2OK as a failure) and not in fmpy; the FMUs of this project never warn.
//!
//! The protocol, lines of UTF-8 with fields separated by tabs:
//!
//! | from the tool                     | meaning                                                                 |
//! |-----------------------------------|-------------------------------------------------------------------------|
//! | `names` `N1` `N2` ...             | the variables that the runs after it set, in this order                 |
//! | `run` `INDEX` `V1` `V2` ...       | one run: its index in the study and one value per name (Real: any float text; Integer and Enumeration: a whole number; Boolean: 0, 1, true or false) |
//! | `end`                             | the batch is complete: run it                                           |
//!
//! | to the tool                       | meaning                                                                 |
//! |-----------------------------------|-------------------------------------------------------------------------|
//! | `sample` `t` `x` `v` `θ` `ω` `T`  | with `--trajectory`: one communication point of the run whose row follows |
//! | `row` `INDEX` `x_final` `x_target` `stop_error` `settling_time` `peak_torque` `max_abs_theta` `peak_jerk` `toppled` `error` | one run's figures (docs/studies.md): floats as the shortest text that reads back to the same bits, `toppled` true or false, the error (empty, or the FMI call and the FMU's own message) with `\`, tab and newline escaped as `\\`, `\t`, `\n` |
//! | `end`                             | the batch is done (and stdout flushed)                                  |
//!
//! A batch is read whole before its first run, so the tool may write all of it before it reads a row: neither
//! side can block on a full pipe. The process ends with its input. A malformed line ends it with an error naming
//! the line; a value that does not parse, or names a variable the FMU does not have, makes that run's row an
//! error row, as does an FMU that does not load.

use std::f64::consts::FRAC_PI_2;
use std::fmt::Write as _;
use std::io::{self, BufRead, Write};
use std::path::PathBuf;

use clap::Args;

use crate::master::{Fmu, MasterError, Slave, VariableType};

/// The options of `segway-fmu runs`.
#[derive(Args)]
pub struct RunsArgs {
    /// The packed Segway FMU (FMI 2.0 Co-Simulation).
    #[arg(long)]
    fmu: PathBuf,
    /// Communication step, s.
    #[arg(long, default_value_t = 0.01)]
    step: f64,
    /// Length of each run, s.
    #[arg(long, default_value_t = 20.0)]
    stop_time: f64,
    /// How long after the release the wheel's jerk is watched, s.
    #[arg(long, default_value_t = 1.0)]
    jerk_window: f64,
    /// Also write every communication point of each run (`sample` lines) before its row.
    #[arg(long)]
    trajectory: bool,
}

/// How each run is simulated (the study tool's `Scenario`).
#[derive(Clone, Copy, Debug)]
pub struct Scenario {
    pub stop_time: f64,
    pub step: f64,
    pub jerk_window: f64,
}

impl Scenario {
    fn new(args: &RunsArgs) -> Result<Scenario, String> {
        let positive = |name: &str, value: f64| {
            if value > 0.0 && value.is_finite() {
                Ok(value)
            } else {
                Err(format!("--{name} {value}: must be positive and finite"))
            }
        };
        if !(args.jerk_window >= 0.0 && args.jerk_window.is_finite()) {
            return Err(format!("--jerk-window {}: must be >= 0 and finite", args.jerk_window));
        }
        Ok(Scenario {
            stop_time: positive("stop-time", args.stop_time)?,
            step: positive("step", args.step)?,
            jerk_window: args.jerk_window,
        })
    }

    /// Communication steps per run: stop_time / step rounded as Python's `round` does (half to even).
    pub fn steps(&self) -> usize {
        (self.stop_time / self.step).round_ties_even() as usize
    }
}

/// The outputs read at every communication point, in this order.
const OUTPUTS: [&str; 5] = ["x", "v", "theta", "omega", "torque"];

/// At rest: |v|, |θ| and |ω| below this (m/s, rad, rad/s).
const REST_TOLERANCE: f64 = 0.01;

/// One run's figures, or why it failed.
#[derive(Clone, Debug, PartialEq)]
pub struct Row {
    pub x_final: f64,
    pub x_target: f64,
    pub stop_error: f64,
    pub settling_time: f64,
    pub peak_torque: f64,
    pub max_abs_theta: f64,
    pub peak_jerk: f64,
    pub toppled: bool,
    pub error: String,
}

impl Row {
    /// The row of a run that could not be completed: `max_abs_theta` of what was read before the failure.
    fn failed(error: String, max_abs_theta: f64) -> Row {
        let nan = f64::NAN;
        Row {
            x_final: nan,
            x_target: nan,
            stop_error: nan,
            settling_time: nan,
            peak_torque: nan,
            max_abs_theta,
            peak_jerk: nan,
            toppled: max_abs_theta > FRAC_PI_2,
            error,
        }
    }

    fn line(&self, index: u64) -> String {
        let mut text = format!("row\t{index}");
        for value in [
            self.x_final,
            self.x_target,
            self.stop_error,
            self.settling_time,
            self.peak_torque,
            self.max_abs_theta,
            self.peak_jerk,
        ] {
            let _ = write!(text, "\t{value:?}");
        }
        let _ = write!(text, "\t{}\t{}", self.toppled, escape(&self.error));
        text
    }
}

fn escape(text: &str) -> String {
    text.replace('\\', "\\\\").replace('\t', "\\t").replace('\n', "\\n")
}

/// The larger of `a` and `b`, NaN if either is (as numpy's `max` over an array).
fn max_propagating_nan(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

/// The figures of a run, accumulated one communication point at a time (nothing of the trajectory is kept).
#[derive(Debug)]
struct Figures {
    points: usize,
    /// The last communication point at which the Segway was not at rest.
    last_moving: Option<usize>,
    peak_torque: f64,
    max_abs_theta: f64,
    /// max |θ| of the points read so far, NaN ignored: what a failed run's row reports.
    seen_theta: f64,
    jerks: usize,
    peak_jerk: f64,
    x_last: f64,
}

impl Figures {
    fn new() -> Figures {
        Figures {
            points: 0,
            last_moving: None,
            peak_torque: f64::NEG_INFINITY,
            max_abs_theta: f64::NEG_INFINITY,
            seen_theta: f64::NAN,
            jerks: 0,
            peak_jerk: f64::NEG_INFINITY,
            x_last: f64::NAN,
        }
    }

    /// The outputs x, v, θ, ω, torque at the next communication point.
    fn add(&mut self, [x, v, theta, omega, torque]: [f64; 5]) {
        let at_rest = v.abs() < REST_TOLERANCE && theta.abs() < REST_TOLERANCE && omega.abs() < REST_TOLERANCE;
        if !at_rest {
            self.last_moving = Some(self.points);
        }
        self.points += 1;
        self.peak_torque = max_propagating_nan(self.peak_torque, torque.abs());
        self.max_abs_theta = max_propagating_nan(self.max_abs_theta, theta.abs());
        self.seen_theta = self.seen_theta.max(theta.abs());
        self.x_last = x;
    }

    fn add_jerk(&mut self, jerk: f64) {
        self.jerks += 1;
        self.peak_jerk = max_propagating_nan(self.peak_jerk, jerk.abs());
    }

    /// The row of the completed run, its points `step` apart from t = 0.
    fn row(&self, step: f64, x_target: f64) -> Row {
        let settling_time = match self.last_moving {
            None => 0.0,
            Some(k) if k + 1 == self.points => f64::NAN, // not at rest at the end
            Some(k) => (k + 1) as f64 * step,
        };
        let max_abs_theta = self.max_abs_theta;
        Row {
            x_final: self.x_last,
            x_target,
            stop_error: self.x_last - x_target,
            settling_time,
            peak_torque: self.peak_torque,
            max_abs_theta,
            peak_jerk: if self.jerks > 0 { self.peak_jerk } else { f64::NAN },
            toppled: max_abs_theta > FRAC_PI_2 || settling_time.is_nan(),
            error: String::new(),
        }
    }
}

/// Why a run failed, in the words of the fmpy engine: fmpy's exception text for the failed call, then what the
/// FMU logged, so that both engines' error rows are the same.
fn reason(error: &MasterError) -> String {
    match error {
        MasterError::Call { function, status, log } => {
            const LABELS: [&str; 5] = ["ok", "warning", "discard", "error", "fatal"];
            let label = usize::try_from(*status).ok().and_then(|s| LABELS.get(s)).copied().unwrap_or("illegal return code");
            let mut text = format!("{function} failed with status {status} ({label}).");
            if !log.is_empty() {
                let logged: Vec<String> = log.iter().map(|l| format!("[{}] {}", l.category, l.message)).collect();
                let _ = write!(text, " {}", logged.join("; "));
            }
            text
        }
        other => other.to_string(),
    }
}

/// A value to set before initialization, typed as the FMU declares the variable.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Value {
    Real(f64),
    Integer(i32),
    Boolean(bool),
}

fn parse_value(ty: VariableType, name: &str, text: &str) -> Result<Value, String> {
    let refused = |what: &str| format!("{name} = {text:?}: not {what}");
    match ty {
        VariableType::Real => text.parse().map(Value::Real).map_err(|_| refused("a number")),
        VariableType::Integer => text.parse().map(Value::Integer).map_err(|_| refused("a whole number")),
        VariableType::Boolean => match text {
            "1" | "true" => Ok(Value::Boolean(true)),
            "0" | "false" => Ok(Value::Boolean(false)),
            _ => Err(refused("a Boolean (0, 1, true or false)")),
        },
        VariableType::String => Err(format!("{name} is a String variable: a study cannot set it")),
    }
}

/// One run of a batch: its index and, per name, the value or why it cannot be set.
struct Run {
    index: u64,
    values: Vec<(String, Result<Value, String>)>,
}

/// The value references a run reads.
struct References {
    outputs: [u32; 5],
    v: u32,
    t_hold: u32,
    x_target: u32,
}

/// One FMU, one instance at a time, run after run.
struct Runner<'a> {
    fmu: &'a Fmu,
    slave: Option<Slave<'a>>,
    references: References,
}

impl<'a> Runner<'a> {
    fn new(fmu: &'a Fmu) -> Result<Runner<'a>, MasterError> {
        let real = |name: &str| fmu.description.reference(name, VariableType::Real);
        let mut outputs = [0; 5];
        for (vr, name) in outputs.iter_mut().zip(OUTPUTS) {
            *vr = real(name)?;
        }
        let references = References { outputs, v: real("v")?, t_hold: real("t_hold")?, x_target: real("x_target")? };
        Ok(Runner { fmu, slave: None, references })
    }

    /// The instance for the next run: reset after a completed run, made anew after a failure (or a failed
    /// reset, whose instance is freed).
    fn instance(&mut self) -> Result<&mut Slave<'a>, MasterError> {
        let slave = match self.slave.take() {
            Some(mut slave) => {
                slave.reset()?;
                slave
            }
            None => self.fmu.instantiate("study")?,
        };
        Ok(self.slave.insert(slave))
    }

    /// One run; `trajectory` receives every communication point (t and the outputs) when given.
    fn run(&mut self, run: &Run, scenario: &Scenario, mut trajectory: Option<&mut Vec<[f64; 6]>>) -> Row {
        let mut figures = Figures::new();
        match self.simulate(run, scenario, &mut figures, &mut trajectory) {
            Ok(row) => row,
            Err(message) => {
                // As the fmpy engine does: the failed instance (and its state) is not used again.
                self.slave = None;
                Row::failed(message, figures.seen_theta)
            }
        }
    }

    fn simulate(
        &mut self,
        run: &Run,
        scenario: &Scenario,
        figures: &mut Figures,
        trajectory: &mut Option<&mut Vec<[f64; 6]>>,
    ) -> Result<Row, String> {
        let (n, h) = (scenario.steps(), scenario.step);
        let References { outputs, v, t_hold, x_target } = self.references;
        let slave = self.instance().map_err(|e| reason(&e))?;
        slave.setup_experiment(0.0, Some(scenario.stop_time)).map_err(|e| reason(&e))?;
        for (name, value) in &run.values {
            let set = match value.clone()? {
                Value::Real(v) => slave.set_real(name, v),
                Value::Integer(v) => slave.set_integer(name, v),
                Value::Boolean(v) => slave.set_boolean(name, v),
            };
            set.map_err(|e| reason(&e))?;
        }
        slave.enter_initialization_mode().map_err(|e| reason(&e))?;
        slave.exit_initialization_mode().map_err(|e| reason(&e))?;
        let mut one = [0.0];
        slave.get_reals_into(&[t_hold], &mut one).map_err(|e| reason(&e))?;
        let t_hold = one[0];
        let mut sample = [0.0; 5];
        for k in 0..=n {
            let t = k as f64 * h; // from the step count: no drift of the clock
            slave.get_reals_into(&outputs, &mut sample).map_err(|e| reason(&e))?;
            figures.add(sample);
            if let Some(points) = trajectory.as_deref_mut() {
                let [x, v, theta, omega, torque] = sample;
                points.push([t, x, v, theta, omega, torque]);
            }
            if t_hold <= t + 1e-9 && t <= t_hold + scenario.jerk_window + 1e-9 {
                figures.add_jerk(slave.get_real_output_derivative(v, 2).map_err(|e| reason(&e))?);
            }
            if k < n {
                slave.do_step(t, h).map_err(|e| reason(&e))?;
            }
        }
        slave.get_reals_into(&[x_target], &mut one).map_err(|e| reason(&e))?;
        Ok(figures.row(h, one[0]))
    }
}

/// A malformed line of the protocol.
fn protocol_error(number: usize, line: &str, what: &str) -> String {
    format!("stdin line {number}: {what}: {line:?}")
}

/// `segway-fmu runs`: serve batches from stdin until it ends.
pub fn serve(args: &RunsArgs) -> Result<(), String> {
    let scenario = Scenario::new(args)?;
    let loaded = Fmu::load(&args.fmu).map_err(|e| e.to_string());
    let stdin = io::stdin().lock();
    let stdout = io::BufWriter::new(io::stdout().lock());
    serve_on(loaded.as_ref(), &scenario, args.trajectory, stdin, stdout)
}

fn serve_on(
    fmu: Result<&Fmu, &String>,
    scenario: &Scenario,
    with_trajectory: bool,
    input: impl BufRead,
    mut output: impl Write,
) -> Result<(), String> {
    let mut runner = fmu.map(Runner::new).map(|r| r.map_err(|e| e.to_string()));
    let variable_type = |name: &str| match fmu {
        Ok(fmu) => fmu.description.variables.get(name).map(|&(_, ty)| ty).ok_or_else(|| MasterError::UnknownVariable(name.into()).to_string()),
        Err(_) => Ok(VariableType::Real), // every run fails with the load error anyway
    };
    let write_error = |e: io::Error| format!("writing the rows: {e}");
    let mut names: Vec<(String, Result<VariableType, String>)> = Vec::new();
    let mut batch: Vec<Run> = Vec::new();
    let mut points = Vec::new();
    for (number, line) in input.lines().enumerate() {
        let line = line.map_err(|e| format!("reading stdin: {e}"))?;
        let number = number + 1;
        let mut fields = line.split('\t');
        match fields.next() {
            Some("names") => names = fields.map(|name| (name.to_string(), variable_type(name))).collect(),
            Some("run") => {
                let index = fields.next().and_then(|i| i.parse().ok());
                let index = index.ok_or_else(|| protocol_error(number, &line, "a run's index must be a whole number"))?;
                let texts: Vec<&str> = fields.collect();
                if texts.len() != names.len() {
                    let what = format!("{} values for {} names", texts.len(), names.len());
                    return Err(protocol_error(number, &line, &what));
                }
                let values = names
                    .iter()
                    .zip(texts)
                    .map(|((name, ty), text)| (name.clone(), ty.clone().and_then(|ty| parse_value(ty, name, text))))
                    .collect();
                batch.push(Run { index, values });
            }
            Some("end") => {
                for run in batch.drain(..) {
                    let row = match &mut runner {
                        Ok(Ok(runner)) => {
                            points.clear();
                            let row = runner.run(&run, scenario, with_trajectory.then_some(&mut points));
                            for point in &points {
                                let fields: Vec<String> = point.iter().map(|v| format!("{v:?}")).collect();
                                writeln!(output, "sample\t{}", fields.join("\t")).map_err(write_error)?;
                            }
                            row
                        }
                        Ok(Err(message)) => Row::failed(message.clone(), f64::NAN),
                        Err(message) => Row::failed(format!("the FMU could not be loaded: {message}"), f64::NAN),
                    };
                    writeln!(output, "{}", row.line(run.index)).map_err(write_error)?;
                }
                writeln!(output, "end").and_then(|()| output.flush()).map_err(write_error)?;
            }
            _ => return Err(protocol_error(number, &line, "expected names, run or end")),
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn figures_of(points: &[[f64; 5]], jerks: &[f64]) -> Figures {
        let mut figures = Figures::new();
        points.iter().for_each(|p| figures.add(*p));
        jerks.iter().for_each(|j| figures.add_jerk(*j));
        figures
    }

    #[test]
    fn figures_follow_the_readme_definitions() {
        // Moving at points 0 and 1 (t = 0, 0.5), at rest from point 2 (t = 1) to the end.
        let points = [[0.0, 1.0, 0.2, 0.0, 2.0], [0.5, 0.5, -0.3, 0.1, -3.0], [1.0, 0.0, 0.0, 0.0, 0.5], [1.0, 0.0, 0.005, 0.0, 0.0]];
        let row = figures_of(&points, &[1.0, -4.0]).row(0.5, 1.25);
        let want = Row {
            x_final: 1.0,
            x_target: 1.25,
            stop_error: -0.25,
            settling_time: 1.0,
            peak_torque: 3.0,
            max_abs_theta: 0.3,
            peak_jerk: 4.0,
            toppled: false,
            error: String::new(),
        };
        assert_eq!(row, want);
    }

    #[test]
    fn not_at_rest_at_the_end_is_toppled_and_at_rest_throughout_settles_at_zero() {
        let moving = figures_of(&[[0.0, 0.0, 0.0, 0.0, 0.0], [0.0, 0.02, 0.0, 0.0, 0.0]], &[]).row(0.1, 0.0);
        assert!(moving.settling_time.is_nan() && moving.toppled && moving.peak_jerk.is_nan());
        let resting = figures_of(&[[0.0; 5], [0.0; 5]], &[]).row(0.1, 0.0);
        assert_eq!((resting.settling_time, resting.toppled), (0.0, false));
        let fallen = figures_of(&[[0.0, 0.0, 2.0, 0.0, 0.0], [0.0; 5]], &[]).row(0.1, 0.0);
        assert!(fallen.toppled && fallen.settling_time == 0.1);
    }

    #[test]
    fn a_nan_output_makes_its_maximum_nan_but_not_what_a_failed_run_saw() {
        let figures = figures_of(&[[0.0, 0.0, 0.4, 0.0, f64::NAN], [0.0, 0.0, f64::NAN, 0.0, 1.0]], &[]);
        let row = figures.row(0.1, 0.0);
        assert!(row.peak_torque.is_nan() && row.max_abs_theta.is_nan());
        assert_eq!(figures.seen_theta, 0.4);
        assert!(Figures::new().seen_theta.is_nan());
    }

    #[test]
    fn rows_read_back_to_the_same_bits_and_errors_stay_on_one_line() {
        let row = Row::failed("a\tb\nc\\d".into(), 0.1 + 0.2);
        let line = row.line(7);
        let fields: Vec<&str> = line.split('\t').collect();
        assert_eq!(fields[..3], ["row", "7", "NaN"]);
        assert_eq!(fields[7].parse::<f64>().ok(), Some(0.1 + 0.2));
        assert_eq!(fields[9], "false");
        assert_eq!(fields[10..].join("\t"), "a\\tb\\nc\\\\d");
        assert!(!line.contains('\n'));
    }

    #[test]
    fn the_reason_of_a_failed_call_is_fmpys_text_then_the_log() {
        use crate::master::Logged;
        let log = vec![
            Logged { status: 3, category: "logStatusError".into(), message: "rod_mass = -1 is not allowed".into() },
            Logged { status: 3, category: "logStatusError".into(), message: "again".into() },
        ];
        let error = MasterError::Call { function: "fmi2ExitInitializationMode", status: 3, log };
        assert_eq!(
            reason(&error),
            "fmi2ExitInitializationMode failed with status 3 (error). [logStatusError] rod_mass = -1 is not allowed; \
             [logStatusError] again"
        );
        let pending = MasterError::Call { function: "fmi2DoStep", status: 5, log: vec![] };
        assert_eq!(reason(&pending), "fmi2DoStep failed with status 5 (illegal return code).");
    }

    #[test]
    fn values_parse_by_type_and_refuse_what_is_not() {
        assert_eq!(parse_value(VariableType::Real, "a", "1e-05"), Ok(Value::Real(1e-5)));
        assert_eq!(parse_value(VariableType::Integer, "d", "2"), Ok(Value::Integer(2)));
        assert_eq!(parse_value(VariableType::Boolean, "b", "0"), Ok(Value::Boolean(false)));
        assert!(parse_value(VariableType::Integer, "d", "1.5").unwrap_err().contains("d = \"1.5\""));
        assert!(parse_value(VariableType::Boolean, "b", "2").is_err());
        assert!(parse_value(VariableType::Real, "a", "x").is_err());
    }

    #[test]
    fn steps_round_half_to_even_as_python() {
        let scenario = |stop_time, step| Scenario { stop_time, step, jerk_window: 1.0 };
        assert_eq!(scenario(20.0, 0.01).steps(), 2000);
        assert_eq!(scenario(2.5, 1.0).steps(), 2);
        assert_eq!(scenario(3.5, 1.0).steps(), 4);
    }

    #[test]
    fn a_malformed_line_is_refused_naming_it_and_an_unloadable_fmu_gives_error_rows() {
        let scenario = Scenario { stop_time: 1.0, step: 0.5, jerk_window: 1.0 };
        let load_error = String::from("no such file");
        let mut out = Vec::new();
        let input = "names\ttheta_i\nrun\t3\t0.1\nend\n";
        serve_on(Err(&load_error), &scenario, false, input.as_bytes(), &mut out).expect("served");
        let text = String::from_utf8(out).expect("UTF-8");
        assert!(text.starts_with("row\t3\tNaN") && text.contains("the FMU could not be loaded: no such file"), "{text}");
        assert!(text.ends_with("end\n"));
        let error = serve_on(Err(&load_error), &scenario, false, "names\ta\nrun\t1\n".as_bytes(), Vec::<u8>::new()).unwrap_err();
        assert!(error.contains("line 2") && error.contains("0 values for 1 names"), "{error}");
        let error = serve_on(Err(&load_error), &scenario, false, "go\n".as_bytes(), Vec::<u8>::new()).unwrap_err();
        assert!(error.contains("line 1") && error.contains("expected names, run or end"), "{error}");
    }
}
