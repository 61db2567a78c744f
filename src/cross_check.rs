//! The FMI cross-check files of every FMU: the FMU with its reference result, its input signals and its simulation
//! options, laid out as the cross-check rules of the FMI community ask (`fmus/<FMI version>/<interface>/<platform>/
//! <tool>/<tool version>/<model>/`), so that importing tools can run each FMU and report on it.
//!
//! The reference result is the exporter's own simulation: the model run through the generic FMI layer in this
//! process (the same instance code the C exports drive), at every `StepSize` from `StartTime` to `StopTime` with the
//! input signals applied as the cross-check rules read them: a Real input is interpolated linearly between the rows
//! of `<model>_in.csv`, a Boolean one holds the value of the last row at or before the time, and at a time listed
//! twice (a step of a Real input) the later row counts. Every time where an input steps is a communication point,
//! so that the result does not depend on how an importer lays out its own communication points.

use std::fmt::Write as _;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use crate::core::logging::{Logger, NoSink};
use crate::core::model::number_of_states;
use crate::core::variables::BaseType;
use crate::core::{Causality, Component, FmiResult, Instance, Interface, Model, Standard, Value, Variable};
use crate::fmus::{closed_loop::Segway, controller::Controller, Plant};
use crate::segway::{ClosedLoop, ControllerParams, Dynamics, Params};

/// The tool name of the cross-check tree, and its version.
pub const TOOL: &str = "segway-fmu";
pub const TOOL_VERSION: &str = env!("CARGO_PKG_VERSION");
/// The platform folders the cross-check rules know (fmpy's validator refuses any other): an archive's FMI 2.0
/// binary folders among these get a folder of the tree each; `aarch64-linux` has no cross-check name and none.
pub const PLATFORMS: [&str; 5] = ["darwin64", "linux32", "linux64", "win32", "win64"];

/// The simulation options of `<model>_ref.opt`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Options {
    pub start_time: f64,
    pub stop_time: f64,
    pub step_size: f64,
    pub rel_tol: f64,
}

/// Input signals: a column per input, a row per time (a time may appear twice: the input steps there).
#[derive(Clone, Debug, PartialEq)]
pub struct Signals {
    pub names: Vec<&'static str>,
    /// (time, one value per name); Booleans as 0 or 1.
    pub rows: Vec<(f64, Vec<f64>)>,
}

/// One FMU's cross-check case.
pub struct Case {
    pub identifier: &'static str,
    pub options: Options,
    pub inputs: Option<Signals>,
    /// What the scenario is, for `ReadMe.txt`.
    pub readme: String,
    /// The exporter's reference result of the case ([`reference`] of its model).
    pub reference: fn(&Case, Interface) -> FmiResult<Reference>,
}

/// The cases of every FMU of this binary.
pub fn cases() -> Vec<Case> {
    vec![plant_case(), controller_case(), segway_case()]
}

/// SegwayPlant: the rider holds the rod at the start tilt π/12 while the torque rises in two steps, lets go at
/// 1.5 s, and the constant torque turns the free rod backward (the plant alone is open-loop unstable).
fn plant_case() -> Case {
    let row = |t: f64, torque: f64, hold: bool| (t, vec![torque, hold as u8 as f64]);
    let rows = vec![row(0.0, 0.0, true), row(0.5, 0.0, true), row(0.5, 0.5, true), row(1.0, 0.5, true), row(1.0, 1.0, true),
        row(1.5, 1.0, true), row(1.5, 1.0, false), row(2.5, 1.0, false)];
    Case {
        identifier: Plant::INFO.identifier,
        reference: reference::<Plant>,
        options: Options { start_time: 0.0, stop_time: 2.5, step_size: 0.01, rel_tol: 1e-8 },
        inputs: Some(Signals { names: vec!["torque", "hold"], rows }),
        readme: "SegwayPlant from its start values (theta = pi/12, at rest), nonlinear equations, the paper's \
                 parameters. Input: the rider holds the rod (hold = true) while the wheel torque steps from 0 to \
                 0.5 N.m at 0.5 s and to 1 N.m at 1 s; at 1.5 s the rider lets go (hold = false) and the torque \
                 stays at 1 N.m, which turns the free rod backward (the plant alone is unstable). Outputs: the state \
                 x, v, theta, omega."
            .into(),
    }
}

/// SegwayController: fed the paper's closed-loop trajectory as its measured state (sampled every 0.1 s, linear in
/// between), through the release at t_hold = 3 s.
fn controller_case() -> Case {
    let options = Options { start_time: 0.0, stop_time: 8.0, step_size: 0.01, rel_tol: 1e-8 };
    let mut closed_loop = ClosedLoop::from_rest(Params::default(), Dynamics::Nonlinear, ControllerParams::default())
        .expect("the paper's scenario is a valid closed loop");
    let mut rows = Vec::new();
    let sample = 0.1;
    for k in 0..=(options.stop_time / sample).round() as usize {
        let t = k as f64 * sample;
        if t > closed_loop.t {
            closed_loop.advance(t - closed_loop.t, &Default::default()).expect("the paper's loop advances");
        }
        rows.push((t, closed_loop.s.iter().copied().collect()));
    }
    Case {
        identifier: Controller::INFO.identifier,
        reference: reference::<Controller>,
        options,
        inputs: Some(Signals { names: vec!["x", "v", "theta", "omega"], rows }),
        readme: "SegwayController with its start values (the paper's scenario: theta_i = pi/12, t_hold = 3 s). \
                 Input: the measured state x, v, theta, omega of the paper's continuous closed loop, sampled every \
                 0.1 s (linear in between). At the communication point t = 3 s the controller releases the rod \
                 (mode 2) and latches its stop target from the inputs there. Outputs: torque, hold, mode, v_ref, \
                 x_target."
            .into(),
    }
}

/// Segway: the paper's scenario, 20 s.
fn segway_case() -> Case {
    Case {
        identifier: Segway::INFO.identifier,
        reference: reference::<Segway>,
        options: Options { start_time: 0.0, stop_time: 20.0, step_size: 0.01, rel_tol: 1e-8 },
        inputs: None,
        readme: "Segway (plant and controller in one FMU) with its start values: the paper's scenario, theta_i = \
                 pi/12 held for t_hold = 3 s, nonlinear equations, then balance and stop at x_target = 14.278 m. \
                 No inputs. Outputs: the state, the torque, mode, hold, v_ref, x_target."
            .into(),
    }
}

impl Signals {
    /// The value of each input at `t`, as the cross-check rules read the table (see the module's comment).
    pub fn at(&self, t: f64, booleans: &[bool]) -> Vec<f64> {
        let rows = &self.rows;
        // The last row at or before t: for a time listed twice, the later row.
        let last = rows.iter().rposition(|(time, _)| *time <= t);
        (0..self.names.len())
            .map(|j| match last {
                None => rows[0].1[j],
                Some(i) if booleans[j] || i + 1 == rows.len() || rows[i].0 == t => rows[i].1[j],
                Some(i) => {
                    // Weighted as fmpy weighs them, so that both read the same value.
                    let ((t0, y0), (t1, y1)) = ((rows[i].0, rows[i].1[j]), (rows[i + 1].0, rows[i + 1].1[j]));
                    let w0 = (t1 - t) / (t1 - t0);
                    w0 * y0 + (1.0 - w0) * y1
                }
            })
            .collect()
    }

    /// The times where some input steps (a time listed twice, or a Boolean that changes).
    pub fn events(&self, booleans: &[bool]) -> Vec<f64> {
        let mut events: Vec<f64> = self
            .rows
            .windows(2)
            .filter(|w| w[0].0 == w[1].0 || booleans.iter().zip(&w[0].1).zip(&w[1].1).any(|((&b, a), c)| b && a != c))
            .map(|w| w[1].0)
            .collect();
        events.dedup();
        events
    }

    pub fn csv(&self) -> String {
        let mut text = format!("time,{}\n", self.names.join(","));
        for (t, values) in &self.rows {
            let values: Vec<String> = values.iter().map(|v| v.to_string()).collect();
            let _ = writeln!(text, "{t},{}", values.join(","));
        }
        text
    }
}

impl Options {
    pub fn opt(&self) -> String {
        format!(
            "StartTime,{}\nStopTime,{}\nStepSize,{}\nRelTol,{}\n",
            self.start_time, self.stop_time, self.step_size, self.rel_tol
        )
    }

    /// The communication points of the reference run: every `StepSize` from the start (computed from the step
    /// count, not accumulated), with the input events added.
    pub fn grid(&self, events: &[f64]) -> Vec<f64> {
        let n = ((self.stop_time - self.start_time) / self.step_size).round() as usize;
        let mut grid: Vec<f64> = (0..=n).map(|k| self.start_time + k as f64 * self.step_size).collect();
        grid.extend(events.iter().filter(|&&t| t > self.start_time && t < self.stop_time));
        grid.sort_by(f64::total_cmp);
        grid.dedup_by(|a, b| (*a - *b).abs() <= 1e-9 * b.abs().max(1.0));
        grid
    }
}

/// A reference result: its column names (`time`, then the model's outputs) and rows.
pub struct Reference {
    pub names: Vec<&'static str>,
    pub rows: Vec<Vec<f64>>,
}

impl Reference {
    pub fn csv(&self) -> String {
        let mut text = self.names.join(",") + "\n";
        for row in &self.rows {
            let values: Vec<String> = row.iter().map(|v| v.to_string()).collect();
            text += &values.join(",");
            text.push('\n');
        }
        text
    }
}

/// The output variables of `M`, in table order, with their value references.
fn outputs<M: Model>() -> Vec<(u32, &'static Variable<M>)> {
    let table: &'static [Variable<M>] = M::VARIABLES;
    table.iter().enumerate().filter(|(_, v)| v.causality == Causality::Output).map(|(i, v)| (i as u32, v)).collect()
}

/// Run `case` for model `M` through the generic layer and sample its outputs at every communication point.
///
/// In Co-Simulation the inputs of a point reach the outputs after the step from it; in Model Exchange, where the
/// importer reads an output at the time it set the inputs for, they reach them at once. So a model whose outputs
/// follow its inputs directly and that has no states (the controller) has its Model Exchange reference run as
/// Model Exchange, with its time events; for a model with states both interfaces give the same result (the
/// states are continuous, the plant's inputs step at points of the grid), which the Co-Simulation run gives
/// exactly.
///
/// Each case names it for its model ([`Case::reference`]).
pub fn reference<M: Model>(case: &Case, interface: Interface) -> FmiResult<Reference> {
    let interface = if number_of_states::<M>() == 0 { interface } else { Interface::CoSimulation };
    let logger = Logger::new(Box::new(NoSink), format!("{} cross-check reference", M::INFO.identifier), false);
    // The run takes no FMU state, so its instance needs no GUID to seal one with.
    let mut instance: Box<dyn Component> =
        Box::new(Instance::<M>::new(Standard::Fmi2, interface, logger, false, None, |_| ""));
    let table: &'static [Variable<M>] = M::VARIABLES;
    let inputs: Vec<(u32, &Variable<M>)> = case
        .inputs
        .iter()
        .flat_map(|s| s.names.iter())
        .map(|name| {
            let vr = table.iter().position(|v| v.name == *name).unwrap_or_else(|| panic!("no input {name}"));
            (vr as u32, &table[vr])
        })
        .collect();
    let booleans: Vec<bool> = inputs.iter().map(|(_, v)| v.base_type() == BaseType::Boolean).collect();
    let apply = |instance: &mut Box<dyn Component>, t: f64| -> FmiResult {
        let Some(signals) = &case.inputs else { return Ok(()) };
        for ((vr, var), value) in inputs.iter().zip(signals.at(t, &booleans)) {
            match var.base_type() {
                BaseType::Boolean => instance.set_boolean(&[*vr], &[(value != 0.0) as i32])?,
                _ => instance.set_real(&[*vr], &[value])?,
            }
        }
        Ok(())
    };
    let options = &case.options;
    instance.setup_experiment(None, options.start_time, Some(options.stop_time))?;
    instance.enter_initialization_mode()?;
    apply(&mut instance, options.start_time)?;
    instance.exit_initialization_mode()?;
    let outputs = outputs::<M>();
    let mut rows = Vec::new();
    let sample = |instance: &mut Box<dyn Component>, t: f64| -> FmiResult<Vec<f64>> {
        let mut row = vec![t];
        for (vr, var) in &outputs {
            row.push(match var.value {
                Value::Real { .. } => {
                    let mut x = [0.0];
                    instance.get_real(&[*vr], &mut x)?;
                    x[0]
                }
                Value::Boolean { .. } => {
                    let mut b = [0];
                    instance.get_boolean(&[*vr], &mut b)?;
                    b[0] as f64
                }
                Value::Integer { .. } | Value::Enumeration { .. } => {
                    let mut i = [0];
                    instance.get_integer(&[*vr], &mut i)?;
                    i[0] as f64
                }
            });
        }
        Ok(row)
    };
    let events = case.inputs.as_ref().map_or_else(Vec::new, |s| s.events(&booleans));
    let grid = options.grid(&events);
    match interface {
        Interface::CoSimulation => {
            rows.push(sample(&mut instance, grid[0])?);
            for pair in grid.windows(2) {
                apply(&mut instance, pair[0])?;
                instance.do_step(pair[0], pair[1] - pair[0])?;
                rows.push(sample(&mut instance, pair[1])?);
            }
        }
        Interface::ModelExchange => {
            let mut next_event = instance.new_discrete_states()?.next_time_event;
            instance.enter_continuous_time_mode()?;
            rows.push(sample(&mut instance, grid[0])?);
            for &t in &grid[1..] {
                instance.set_time(t)?;
                apply(&mut instance, t)?;
                if next_event.is_some_and(|e| (e - t).abs() <= 1e-9 * t.abs().max(1.0)) {
                    instance.enter_event_mode()?;
                    next_event = instance.new_discrete_states()?.next_time_event;
                    instance.enter_continuous_time_mode()?;
                }
                rows.push(sample(&mut instance, t)?);
            }
        }
    }
    let mut names = vec!["time"];
    names.extend(outputs.iter().map(|(_, v)| v.name));
    Ok(Reference { names, rows })
}

/// The reference result of `case` in `interface`, whichever model it is for.
pub fn reference_of(case: &Case, interface: Interface) -> FmiResult<Reference> {
    (case.reference)(case, interface)
}

/// The folder of one FMU in the cross-check tree under `root`: `fmus/2.0/<interface>/<platform>/segway-fmu/
/// <version>/<model>`.
pub fn fmu_folder(root: &Path, interface: &str, platform: &str, identifier: &str) -> PathBuf {
    root.join("fmus").join("2.0").join(interface).join(platform).join(TOOL).join(TOOL_VERSION).join(identifier)
}

/// Write the cross-check tree under `root` for every case and every platform of `platforms` (the FMI 2.0 binary
/// folders of the packed archives) that the cross-check rules name, each beside a copy of its packed FMU from
/// `fmu_dir` (one archive serves every platform); returns the folders written.
pub fn write(root: &Path, fmu_dir: &Path, platforms: &[&str]) -> io::Result<Vec<PathBuf>> {
    // A platform packed before and not now must not keep its folder (with an FMU of other sources).
    match fs::remove_dir_all(root.join("fmus")) {
        Err(e) if e.kind() != io::ErrorKind::NotFound => return Err(e),
        _ => {}
    }
    let mut written = Vec::new();
    for platform in platforms.iter().filter(|p| PLATFORMS.contains(p)) {
        written.extend(write_platform(root, fmu_dir, platform)?);
    }
    Ok(written)
}

fn write_platform(root: &Path, fmu_dir: &Path, platform: &str) -> io::Result<Vec<PathBuf>> {
    let mut written = Vec::new();
    for case in cases() {
        // One FMU serves both interfaces, with the same inputs and options.
        for (interface, how, kind) in [
            ("cs", "Co-Simulation", Interface::CoSimulation),
            ("me", "Model Exchange (the importer's solver integrates it)", Interface::ModelExchange),
        ] {
            let reference = reference_of(&case, kind)
                .map_err(|f| io::Error::other(format!("{} ({how}): {}", case.identifier, f.message)))?;
            let folder = fmu_folder(root, interface, platform, case.identifier);
            fs::create_dir_all(&folder)?;
            let name = case.identifier;
            fs::copy(fmu_dir.join(format!("{name}.fmu")), folder.join(format!("{name}.fmu")))?;
            fs::write(folder.join(format!("{name}_ref.csv")), reference.csv())?;
            fs::write(folder.join(format!("{name}_ref.opt")), case.options.opt())?;
            if let Some(inputs) = &case.inputs {
                fs::write(folder.join(format!("{name}_in.csv")), inputs.csv())?;
            }
            fs::write(folder.join("ReadMe.txt"), format!("{} Interface: {how}.\n", case.readme))?;
            written.push(folder);
        }
    }
    Ok(written)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn signals() -> Signals {
        let rows = vec![(0.0, vec![0.0, 1.0]), (1.0, vec![2.0, 1.0]), (1.0, vec![5.0, 1.0]), (2.0, vec![5.0, 0.0])];
        Signals { names: vec!["u", "b"], rows }
    }

    #[test]
    fn inputs_are_read_as_the_cross_check_rules_read_them() {
        let s = signals();
        let booleans = [false, true];
        assert_eq!(s.at(-1.0, &booleans), vec![0.0, 1.0], "before the first row: the first row");
        assert_eq!(s.at(0.5, &booleans), vec![1.0, 1.0], "a Real in between: linear; a Boolean: held");
        assert_eq!(s.at(1.0, &booleans), vec![5.0, 1.0], "at a time listed twice: the later row");
        assert_eq!(s.at(1.999, &booleans)[1], 1.0);
        assert_eq!(s.at(2.0, &booleans), vec![5.0, 0.0]);
        assert_eq!(s.at(7.0, &booleans), vec![5.0, 0.0], "after the last row: the last row");
        assert_eq!(s.events(&booleans), vec![1.0, 2.0], "the Real's step and the Boolean's change");
    }

    #[test]
    fn the_grid_holds_every_step_and_every_event_once() {
        let options = Options { start_time: 0.0, stop_time: 1.0, step_size: 0.25, rel_tol: 1e-8 };
        assert_eq!(options.grid(&[0.5, 0.6, 1.0]), vec![0.0, 0.25, 0.5, 0.6, 0.75, 1.0]);
    }
}
