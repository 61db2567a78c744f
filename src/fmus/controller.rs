//! The SegwayController FMU: the paper's two-mode state feedback (docs/model.md, "The two-mode controller"), sampling
//! the plant state a master gives it and answering with the wheel torque, with direct feed-through.

use crate::core::model::{Capabilities, Context, DefaultExperiment, EventUpdate, ModelInfo};
use crate::core::variables::{value_reference, value_references};
use crate::core::serialize::refused;
use crate::core::{Causality, Fault, FmiResult, Logger, Model, Reader, Terminal, Variable, Writer};
use crate::segway::control::{self, stop_target, v_ref, CANONICAL_GAIN_NAMES};
use crate::segway::params::PHYSICAL_PARAMETER_NAMES;
use crate::segway::real::{seed, Dual64, Real};
use crate::segway::{design_gains, ControllerParams, Gains, Mode, Params, ScenarioError, State};
use nalgebra::SVector;

use super::plant::{load_params, save_params, PAPER_TILT};
use super::{actuation_terminal, refused_parameters, state_terminal};

/// How close to `t_hold` a communication point counts as reaching it: masters accumulate their clock by float
/// addition, so 3000 steps of 1 ms may end at 2.9999999999996.
pub fn switch_tolerance(t_hold: f64) -> f64 {
    1e-9 * t_hold.abs().max(1.0)
}

/// A row of the table for one entry of a canonical gain vector (a parameter).
macro_rules! canonical_gain {
    ($model:ty, $name:literal, $vector:ident, $i:literal, $start:literal, $description:literal) => {
        Variable::real($name, $description, Causality::Parameter, |m: &$model| m.cp.$vector[$i])
            .start_real($start, |m: &mut $model, v| m.cp.$vector[$i] = v)
    };
}

/// A row of the table for one designed gain (a calculated parameter): a function of the parameters the model
/// designs its gains from and of its mode's canonical coefficients (`depends_on`), known in Initialization Mode.
macro_rules! gain {
    ($model:ty, $name:literal, $mode:ident, $i:literal, $unit:literal, $depends_on:expr, $description:literal) => {
        Variable::real($name, $description, Causality::CalculatedParameter, |m: &$model| m.gains.$mode[$i])
            .unit($unit)
            .initial_depends_on($depends_on)
    };
}

/// The names of `parts`, one after the other, as one list of `N` names for a `dependencies` declaration.
pub(crate) const fn names<const N: usize>(parts: &[&[&'static str]]) -> [&'static str; N] {
    let mut all = [""; N];
    let (mut part, mut n) = (0, 0);
    while part < parts.len() {
        let mut i = 0;
        while i < parts[part].len() {
            all[n] = parts[part][i];
            (i, n) = (i + 1, n + 1);
        }
        part += 1;
    }
    assert!(n == N, "the parts do not make N names");
    all
}

impl Controller {
    /// What the gains of each mode depend on (each model that carries the gains says, for `gain!`): the plant's
    /// linearisation (every physical parameter) and the mode's canonical coefficients.
    pub(crate) const MODE1_GAIN_DEPENDS_ON: &'static [&'static str] = &MODE1_GAIN_DEPENDS_ON;
    pub(crate) const MODE2_GAIN_DEPENDS_ON: &'static [&'static str] = &MODE2_GAIN_DEPENDS_ON;
}
const MODE1_GAIN_DEPENDS_ON: [&str; 12] = names(&[&PHYSICAL_PARAMETER_NAMES, &CANONICAL_GAIN_NAMES[0]]);
const MODE2_GAIN_DEPENDS_ON: [&str; 12] = names(&[&PHYSICAL_PARAMETER_NAMES, &CANONICAL_GAIN_NAMES[1]]);
/// v_ref = v_gain·tanh(v_slope·θ_i).
pub(crate) const V_REF_DEPENDS_ON: &[&str] = &["theta_i", "v_gain", "v_slope"];
/// The parameters the commanded torque depends on in Initialization Mode: the gains', v_ref's, θ_i (the mode 1
/// reference), t_hold (which mode), the limit.
pub(crate) const TORQUE_PARAMETERS: [&str; 21] = names(&[
    &PHYSICAL_PARAMETER_NAMES,
    &CANONICAL_GAIN_NAMES[0],
    &CANONICAL_GAIN_NAMES[1],
    &["theta_i", "t_hold", "v_gain", "v_slope", "torque_limit"],
]);
/// The controller's: also the measured state and, through the stop target of mode 2, stop_factor.
const TORQUE_INITIALLY_DEPENDS_ON: [&str; 26] =
    names(&[&MEASURED_NAMES, &TORQUE_PARAMETERS, &["stop_factor"]]);

/// Where the torque has no derivative with respect to the parameter `by` at the start, say why: with respect to
/// torque_limit where the limit is 0 (no limit) and the torque is not 0, since any small positive limit would
/// saturate it; with respect to t_hold where the start is already in mode 2 (`starts_in_mode_2`: t_hold 0), since
/// any larger t_hold starts in mode 1.
pub(crate) fn check_differentiable(by: &str, cp: &ControllerParams, torque: f64, starts_in_mode_2: bool) -> FmiResult {
    if by == "torque_limit" && cp.torque_limit == 0.0 && torque != 0.0 {
        return Err(Fault::error(format!(
            "the torque ({torque} N.m) has no derivative with respect to torque_limit at torque_limit = 0, which \
             means no limit: any positive limit below {} would saturate it",
            torque.abs()
        )));
    }
    if by == "t_hold" && starts_in_mode_2 {
        return Err(Fault::error(format!(
            "the torque has no derivative with respect to t_hold at t_hold = {}: the start is in mode 2, and a \
             t_hold larger by more than the release tolerance starts in mode 1",
            cp.t_hold
        )));
    }
    Ok(())
}

/// A variable table that starts with the physical parameters, then the controller's parameters and its designed
/// gains, for every model with the fields `params: Params`, `cp: ControllerParams` and `gains: Gains` (the
/// controller and the closed-loop Segway), so that both name and describe them alike. `t_hold` is described by
/// each model: when mode 2 starts is where the two differ. As with `with_physical_parameters!`,
/// `with_controller_parameters![Model as FIELD "PREFIX" "WHAT", ...; t_hold: "..."; rows]` lists the `Params`
/// fields whose physical parameters the table carries.
macro_rules! with_controller_parameters {
    ($model:ty, t_hold: $t_hold_description:literal; $($row:expr),* $(,)?) => {
        $crate::fmus::controller::with_controller_parameters![$model as params "" ""; t_hold: $t_hold_description; $($row),*]
    };
    ($model:ty as $($field:ident $prefix:literal $what:literal),+; t_hold: $t_hold_description:literal; $($row:expr),* $(,)?) => {
        $crate::fmus::with_physical_parameters![$model as $($field $prefix $what),+;
        Variable::real("theta_i", "theta_i: the tilt the rider holds the rod at while the hold lasts", Causality::Parameter,
            |m: &$model| m.cp.theta_i)
            .unit("rad")
            .start_real($crate::fmus::plant::PAPER_TILT, |m: &mut $model, v| m.cp.theta_i = v),
        Variable::real("t_hold", $t_hold_description,
            Causality::Parameter, |m: &$model| m.cp.t_hold)
            .unit("s")
            .min(0.0)
            .start_real(3.0, |m: &mut $model, v| m.cp.t_hold = v),
        Variable::real("v_gain", "a in v_ref = a*tanh(b*theta_i) (the paper's text: 7)", Causality::Parameter, |m: &$model| m.cp.v_gain)
            .unit("m/s")
            .start_real(10.0, |m: &mut $model, v| m.cp.v_gain = v),
        Variable::real("v_slope", "b in v_ref = a*tanh(b*theta_i) (the paper's text: 2.5)", Causality::Parameter,
            |m: &$model| m.cp.v_slope)
            .unit("1/rad")
            .start_real(1.05, |m: &mut $model, v| m.cp.v_slope = v),
        Variable::real("stop_factor", "The stop target is x_target = x + stop_factor*v at the release", Causality::Parameter,
            |m: &$model| m.cp.stop_factor)
            .unit("s")
            .start_real(3.2, |m: &mut $model, v| m.cp.stop_factor = v),
        $crate::fmus::controller::canonical_gain!($model, "canon_mode1_1", canon_mode1, 0, 9.0,
            "Mode 1 canonical gain c1 (K1(1) is set to 0 after the transformation, so it does not matter)"),
        $crate::fmus::controller::canonical_gain!($model, "canon_mode1_2", canon_mode1, 1, 15.0, "Mode 1 canonical gain c2"),
        $crate::fmus::controller::canonical_gain!($model, "canon_mode1_3", canon_mode1, 2, 61.0, "Mode 1 canonical gain c3"),
        $crate::fmus::controller::canonical_gain!($model, "canon_mode1_4", canon_mode1, 3, 110.0, "Mode 1 canonical gain c4"),
        $crate::fmus::controller::canonical_gain!($model, "canon_mode2_1", canon_mode2, 0, 9.0, "Mode 2 canonical gain c1"),
        $crate::fmus::controller::canonical_gain!($model, "canon_mode2_2", canon_mode2, 1, 30.0, "Mode 2 canonical gain c2"),
        $crate::fmus::controller::canonical_gain!($model, "canon_mode2_3", canon_mode2, 2, 38.0, "Mode 2 canonical gain c3"),
        $crate::fmus::controller::canonical_gain!($model, "canon_mode2_4", canon_mode2, 3, 15.0, "Mode 2 canonical gain c4"),
        Variable::real("torque_limit", "|torque| is saturated to this; 0 means no limit", Causality::Parameter, |m: &$model| m.cp.torque_limit)
            .unit("N.m")
            .min(0.0)
            .start_real(0.0, |m: &mut $model, v| m.cp.torque_limit = v),
        $crate::fmus::controller::gain!($model, "K1_x", mode1, 0, "N", &[], "Mode 1 gain on x (0 by design: no position feedback)"),
        $crate::fmus::controller::gain!($model, "K1_v", mode1, 1, "N.s", <$model>::MODE1_GAIN_DEPENDS_ON, "Mode 1 gain on v"),
        $crate::fmus::controller::gain!($model, "K1_theta", mode1, 2, "N.m/rad", <$model>::MODE1_GAIN_DEPENDS_ON, "Mode 1 gain on theta"),
        $crate::fmus::controller::gain!($model, "K1_omega", mode1, 3, "N.m.s/rad", <$model>::MODE1_GAIN_DEPENDS_ON, "Mode 1 gain on omega"),
        $crate::fmus::controller::gain!($model, "K2_x", mode2, 0, "N", <$model>::MODE2_GAIN_DEPENDS_ON, "Mode 2 gain on x"),
        $crate::fmus::controller::gain!($model, "K2_v", mode2, 1, "N.s", <$model>::MODE2_GAIN_DEPENDS_ON, "Mode 2 gain on v"),
        $crate::fmus::controller::gain!($model, "K2_theta", mode2, 2, "N.m/rad", <$model>::MODE2_GAIN_DEPENDS_ON, "Mode 2 gain on theta"),
        $crate::fmus::controller::gain!($model, "K2_omega", mode2, 3, "N.m.s/rad", <$model>::MODE2_GAIN_DEPENDS_ON, "Mode 2 gain on omega"),
        $($row),*
    ] };
}
pub(crate) use {canonical_gain, gain, with_controller_parameters};

/// The measured plant state, in the order of `State`.
const MEASURED_NAMES: [&str; 4] = ["x", "v", "theta", "omega"];
const MEASURED: [u32; 4] = value_references(Controller::VARIABLES, MEASURED_NAMES);
const V_REF: u32 = value_reference(Controller::VARIABLES, "v_ref");
/// The designed gains, mode 1's then mode 2's (`Gains::entry` order).
pub(crate) const GAIN_NAMES: [&str; 8] = ["K1_x", "K1_v", "K1_theta", "K1_omega", "K2_x", "K2_v", "K2_theta", "K2_omega"];
const GAINS: [u32; 8] = value_references(Controller::VARIABLES, GAIN_NAMES);
const TORQUE: u32 = value_reference(Controller::VARIABLES, "torque");
const X_TARGET: u32 = value_reference(Controller::VARIABLES, "x_target");

/// The controller's parameters into an FMU state (shared with the Segway FMU).
pub(crate) fn save_controller_params(out: &mut Writer, cp: &ControllerParams) {
    out.f64s(&[cp.theta_i, cp.t_hold, cp.v_gain, cp.v_slope, cp.stop_factor, cp.torque_limit]);
    out.f64s(&cp.canon_mode1);
    out.f64s(&cp.canon_mode2);
}

pub(crate) fn load_controller_params(input: &mut Reader) -> FmiResult<ControllerParams> {
    let [theta_i, t_hold, v_gain, v_slope, stop_factor, torque_limit] =
        input.f64s(["theta_i", "t_hold", "v_gain", "v_slope", "stop_factor", "torque_limit"])?;
    let canon_mode1 = input.f64s(["canon_mode1_1", "canon_mode1_2", "canon_mode1_3", "canon_mode1_4"])?;
    let canon_mode2 = input.f64s(["canon_mode2_1", "canon_mode2_2", "canon_mode2_3", "canon_mode2_4"])?;
    Ok(ControllerParams { theta_i, t_hold, v_gain, v_slope, stop_factor, canon_mode1, canon_mode2, torque_limit })
}

/// The controller's Real unknowns with their derivatives along one seed ([`Controller::differentiated`]).
struct Differentiated {
    torque: Dual64,
    x_target: Dual64,
    v_ref: Dual64,
    gains: Gains<Dual64>,
}

impl Differentiated {
    /// The derivative part of the unknown `vr`, if it is one of these.
    fn of(&self, vr: u32) -> Option<f64> {
        match vr {
            TORQUE => Some(self.torque.eps),
            X_TARGET => Some(self.x_target.eps),
            V_REF => Some(self.v_ref.eps),
            _ => GAINS.iter().position(|&g| g == vr).map(|i| self.gains.entry(i).eps),
        }
    }
}

#[derive(Clone, Debug)]
pub struct Controller {
    pub params: Params,
    pub cp: ControllerParams,
    /// The measured plant state [x, v, θ, ω] (the inputs).
    pub measured: State,
    /// The gains and the velocity reference; recomputed from the parameters at every `calculate` until
    /// initialization ends, fixed after (the parameters are fixed then too).
    gains: Gains,
    v_ref: f64,
    gains_fixed: bool,
    /// How long the experiment has run at the communication point the controller is at: 0 until its first step,
    /// then the end of its last step less the start time. The rider holds the rod for `t_hold` from the start,
    /// as in the closed-loop Segway FMU.
    elapsed: f64,
    /// The stop target, once latched at the release.
    latched_target: Option<f64>,
    /// Outputs, brought up to date by `calculate`.
    torque: f64,
    x_target: f64,
}

impl Controller {
    /// The mode at the current communication point: 2 once latched, or from `t_hold` on (then the latch follows
    /// at the step that starts there, from the inputs the master set for that point).
    pub fn mode(&self) -> Mode {
        self.mode_at(self.elapsed)
    }

    pub fn gains(&self) -> &Gains {
        &self.gains
    }

    /// The stop target and the torque in `mode` for `gains`, the controller's parameters `cp`, the measured state
    /// and `v_ref`, in the scalar `T`: the law of the mode, with the target latched at the release or, before it,
    /// the one that releasing now would give (mode 2 before the latch thus also acts through the target).
    fn law<T: Real>(&self, mode: Mode, gains: &Gains<T>, cp: &ControllerParams<T>, measured: &SVector<T, 4>, v_ref: T) -> (T, T) {
        let x_target = self.latched_target.map_or_else(|| stop_target(measured, cp), T::constant);
        (x_target, control::torque(mode, gains, cp, measured, v_ref, x_target))
    }

    /// Every Real output and calculated parameter, in dual numbers whose derivative parts follow `seed` (given each
    /// parameter and input by name with its value): one forward-mode evaluation of the same law as `calculate`.
    /// Until initialization ends the gains are designed from the seeded parameters; after it they are fixed.
    fn differentiated(&self, seed: impl Fn(&'static str, f64) -> Dual64) -> FmiResult<Differentiated> {
        let cp = self.cp.map(&seed);
        let measured = SVector::<Dual64, 4>::from_fn(|i, _| seed(MEASURED_NAMES[i], self.measured[i]));
        let gains = if self.gains_fixed {
            self.gains.constants()
        } else {
            design_gains(&self.params.map(&seed).coefficients(), &cp)
                .map_err(|e| Fault::error(format!("the gains have no derivatives here: {e}")))?
        };
        let v_ref = v_ref(&cp);
        let (x_target, torque) = self.law(self.mode(), &gains, &cp, &measured, v_ref);
        Ok(Differentiated { torque, x_target, v_ref, gains })
    }

    /// The checks at the end of initialization (the parameters, then the design) and the gains they give.
    fn designed_gains(&self) -> Result<Gains, ScenarioError> {
        self.params.validate()?;
        self.cp.validate()?;
        Ok(design_gains(&self.params.coefficients(), &self.cp)?)
    }

    fn set_gains_from_parameters(&mut self) {
        let nan = nalgebra::RowVector4::repeat(f64::NAN);
        self.gains = design_gains(&self.params.coefficients(), &self.cp).unwrap_or(Gains { mode1: nan, mode2: nan });
        self.v_ref = v_ref(&self.cp);
    }

    /// The stop target and the torque at the inputs, at the communication point `elapsed` after the start.
    fn law_at(&self, elapsed: f64) -> (f64, f64) {
        self.law(self.mode_at(elapsed), &self.gains, &self.cp, &self.measured, self.v_ref)
    }

    /// Why the step from `t` is refused when the law gives no finite torque. Out of line: it is rare.
    #[cold]
    #[inline(never)]
    fn torque_not_finite(&self, t: f64) -> Fault {
        Fault::discard(format!(
            "the torque for the inputs x = {}, v = {}, theta = {}, omega = {} is not finite; the step from t = {t} is refused",
            self.measured[0], self.measured[1], self.measured[2], self.measured[3]
        ))
    }

    fn mode_at(&self, elapsed: f64) -> Mode {
        if self.latched_target.is_some() || elapsed >= self.cp.t_hold - switch_tolerance(self.cp.t_hold) {
            Mode::Balance
        } else {
            Mode::Hold
        }
    }
}

impl Model for Controller {
    const INFO: ModelInfo = ModelInfo {
        identifier: "SegwayController",
        description: "Two-mode state-feedback controller of the planar Segway: speed tracking while the rider holds the rod, then balance and stop at a calibrated distance",
        types: &[],
        default_experiment: DefaultExperiment { start_time: 0.0, stop_time: 20.0, step_size: 1e-3 },
        capabilities: Capabilities::ALL,
        documentation: include_str!("controller.html"),
    };

    const TERMINALS: &'static [Terminal] = &[
        state_terminal("The measured state, in: connect the plant's state to it"),
        actuation_terminal("The torque and the rider's hold, out: connect it to the plant's actuation"),
    ];

    const VARIABLES: &'static [Variable<Self>] = &with_controller_parameters![Controller,
        t_hold: "t_h: how long the rider holds the rod, from the start time; mode 2 starts at the first communication point at or after it";
        Variable::input::<0>("x", "Measured wheel position", 0.0).unit("m"),
        Variable::input::<1>("v", "Measured wheel velocity", 0.0).unit("m/s"),
        Variable::input::<2>("theta", "Measured rod tilt", PAPER_TILT).unit("rad"),
        Variable::input::<3>("omega", "Measured rod tilt rate", 0.0).unit("rad/s"),
        Variable::output::<0>("torque", "T: the wheel torque commanded for the measured state (direct feed-through)")
            .unit("N.m")
            .depends_on(&MEASURED_NAMES)
            .initial_depends_on(&TORQUE_INITIALLY_DEPENDS_ON),
        Variable::boolean("hold", "True in mode 1: the rider holds the rod (wire it to the plant's hold)", Causality::Output,
            |m: &Self| m.mode() == Mode::Hold)
            .depends_on(&[])
            .initial_depends_on(&["t_hold"]),
        Variable::integer("mode", "1 while the rider holds the rod, 2 after the release", Causality::Output, |m: &Self| m.mode().index())
            .int_range(1, 2)
            .depends_on(&[])
            .initial_depends_on(&["t_hold"]),
        Variable::real("v_ref", "The velocity reference of mode 1, v_gain*tanh(v_slope*theta_i)", Causality::Output, |m: &Self| m.v_ref)
            .unit("m/s")
            .depends_on(&[])
            .initial_depends_on(V_REF_DEPENDS_ON),
        Variable::real("x_target", "The stop position: latched at the release as x + stop_factor*v; before it, the value it would take now",
            Causality::Output, |m: &Self| m.x_target)
            .unit("m")
            .depends_on(&["x", "v"])
            .initial_depends_on(&["x", "v", "stop_factor"]),
    ];

    fn new() -> Self {
        let params = Params::default();
        let cp = ControllerParams::default();
        let mut controller = Controller {
            params,
            cp,
            measured: State::new(0.0, 0.0, cp.theta_i, 0.0),
            gains: Gains { mode1: Default::default(), mode2: Default::default() },
            v_ref: v_ref(&cp),
            gains_fixed: false,
            elapsed: 0.0,
            latched_target: None,
            torque: 0.0,
            x_target: 0.0,
        };
        controller.calculate();
        controller
    }

    fn save(&self, out: &mut Writer) -> FmiResult {
        // The gains, the clock and the outputs are derived again on loading (see `load`).
        save_params(out, &self.params);
        save_controller_params(out, &self.cp);
        out.f64s(self.measured.as_slice());
        out.option_f64(self.latched_target);
        Ok(())
    }

    fn load(&mut self, input: &mut Reader, ctx: &Context, initialized: bool) -> FmiResult {
        self.params = load_params(input, "")?;
        self.cp = load_controller_params(input)?;
        self.measured = State::from(input.f64s(["x", "v", "theta", "omega"])?);
        self.latched_target = input.option_f64("latched_target")?;
        // The gains as exit_initialization designed them (impossible parameters are refused by `validate`);
        // before it they follow the parameters at every `calculate`. The clock is the instance's from the first
        // step on, and 0 before it, when the instance's time is the start time.
        self.gains_fixed = initialized;
        if initialized {
            let nan = nalgebra::RowVector4::repeat(f64::NAN);
            self.gains = self.designed_gains().unwrap_or(Gains { mode1: nan, mode2: nan });
            self.elapsed = ctx.time - ctx.start_time;
        }
        self.v_ref = v_ref(&self.cp);
        self.calculate();
        Ok(())
    }

    fn validate(&self, _ctx: &Context, initialized: bool) -> FmiResult {
        if initialized {
            self.designed_gains().map_err(refused_parameters)?;
        }
        if let Some(target) = self.latched_target {
            if !target.is_finite() {
                return Err(refused("latched_target", format_args!("= {target} is not a finite number")));
            }
            // The target is latched in the first step from t_hold on.
            if !initialized || self.elapsed < self.cp.t_hold - switch_tolerance(self.cp.t_hold) {
                return Err(refused(
                    "latched_target",
                    format_args!("is set {} s after the start, before the release at t_hold = {} s", self.elapsed, self.cp.t_hold),
                ));
            }
        }
        Ok(())
    }

    fn partial_derivative(&self, _ctx: &Context, unknown: u32, known: u32) -> FmiResult<f64> {
        let by = Self::VARIABLES[known as usize].name;
        if unknown == TORQUE {
            // Parameters are knowns only until initialization ends, at the start.
            let starts_in_mode_2 = self.mode() == Mode::Balance && self.latched_target.is_none();
            check_differentiable(by, &self.cp, self.torque, starts_in_mode_2)?;
        }
        self.differentiated(|name, value| seed(by, name, value))?.of(unknown).ok_or_else(|| {
            Fault::error(format!("value reference {unknown} is not a Real unknown of SegwayController"))
        })
    }

    /// The outputs move with the inputs only: d^k T/dt^k = ∂T/∂s · d^k s/dt^k with the plant state's derivatives
    /// as the master set them (zero if it did not: the inputs are then held); the law is linear in s. That is the
    /// derivative along the direction d^k s/dt^k, one forward-mode evaluation.
    fn output_derivative(&self, ctx: &Context, vr: u32, order: u32) -> FmiResult<f64> {
        let along = |name: &str, value: f64| {
            let rate = MEASURED_NAMES.iter().position(|&n| n == name).map_or(0.0, |j| ctx.input_derivative(MEASURED[j], order));
            Dual64::new(value, rate)
        };
        Ok(self.differentiated(along)?.of(vr).unwrap_or(0.0))
    }

    fn exit_initialization(&mut self, _ctx: &Context) -> FmiResult {
        self.gains = self.designed_gains().map_err(|e| Fault::error(e.to_string()))?;
        self.v_ref = v_ref(&self.cp);
        self.gains_fixed = true;
        self.calculate();
        Ok(())
    }

    fn calculate(&mut self) {
        if !self.gains_fixed {
            // In initialization mode the parameters may still change: the gains follow them.
            self.set_gains_from_parameters();
        }
        (self.x_target, self.torque) = self.law_at(self.elapsed);
    }

    // Inlined into the layer's step: it is small and runs at every step, so that calling it and handing it the
    // step's context in memory would cost more than its work.
    #[inline(always)]
    fn do_step(&mut self, ctx: &Context, t: f64, h: f64) -> FmiResult {
        // A master would hold this torque over the step: refuse to step on one that is not a number (inputs so
        // large that the law overflows), keeping the controller where it was. (Worked out without a copy of the
        // controller: this runs at every step.)
        let mode = self.mode_at(t - ctx.start_time);
        let held = self.law(mode, &self.gains, &self.cp, &self.measured, self.v_ref);
        if !held.1.is_finite() {
            return Err(self.torque_not_finite(t));
        }
        // The master's clock is the controller's: a step starts where the last ended.
        let latched_now = self.arrive_in(ctx, t, mode);
        self.elapsed = t + h - ctx.start_time;
        // The outputs at t + h (the layer reads them without `calculate`): the inputs are those of t, so the law
        // is the one just evaluated unless the release latched the target now or the mode switches within the
        // step.
        (self.x_target, self.torque) =
            if !latched_now && self.mode() == mode { held } else { self.law_at(self.elapsed) };
        Ok(())
    }

    fn inputs(&self) -> &[f64] {
        self.measured.as_slice()
    }

    fn inputs_mut(&mut self) -> &mut [f64] {
        self.measured.as_mut_slice()
    }

    fn outputs(&self) -> &[f64] {
        std::slice::from_ref(&self.torque)
    }

    const EVENT_INDICATORS: usize = 2;

    /// The torque limit's kinks: the unsaturated law reaching +limit and −limit.
    fn event_indicators(&self, _ctx: &Context, out: &mut [f64]) {
        let law = control::limit_indicators(self.mode(), &self.gains, &self.cp, &self.measured, self.v_ref, self.x_target);
        out.copy_from_slice(&law);
    }

    /// Model Exchange's event iteration: the release is the time event at t_hold (from the start), where the stop
    /// target latches from the inputs the master set for that event, as at a communication point in
    /// Co-Simulation.
    fn update_discrete_states(&mut self, ctx: &Context) -> FmiResult<EventUpdate> {
        self.arrive_at(ctx, ctx.time);
        let next_time_event = self.latched_target.is_none().then_some(ctx.start_time + self.cp.t_hold);
        Ok(EventUpdate { states_changed: false, next_time_event })
    }
}

impl Controller {
    /// The controller at the point `t` (a communication point, or an event): from t_hold on it releases the rod,
    /// latching the stop target from the inputs, which are the plant's state at `t`.
    fn arrive_at(&mut self, ctx: &Context, t: f64) {
        let mode = self.mode_at(t - ctx.start_time);
        self.arrive_in(ctx, t, mode);
    }

    /// [`Controller::arrive_at`] where the caller has the mode at `t` (`mode_at(t − start)`, before the latch);
    /// whether the target latched now.
    #[inline]
    fn arrive_in(&mut self, ctx: &Context, t: f64, mode: Mode) -> bool {
        self.elapsed = t - ctx.start_time;
        let latches = mode == Mode::Balance && self.latched_target.is_none();
        if latches {
            self.latch(ctx.logger, t);
        }
        latches
    }

    /// The release at `t`: the stop target latches from the inputs the master set there. Once per run. (Given the
    /// logger alone, so that a step's context need not be kept in memory for it.)
    #[cold]
    fn latch(&mut self, logger: &Logger, t: f64) {
        let target = stop_target(&self.measured, &self.cp);
        self.latched_target = Some(target);
        logger.event(&format!(
            "released the rod at t = {t}: mode 2, stop target x_target = {target} m (x = {}, v = {})",
            self.measured[0], self.measured[1]
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::core::Value;
    use crate::fmus::closed_loop::Segway;

    /// Applies every Real parameter start value of `M`'s table to `model`.
    fn apply_real_parameter_starts<M: Model>(model: &mut M) {
        for var in M::VARIABLES.iter().filter(|v| v.causality == Causality::Parameter) {
            if let Value::Real { start: Some(s), set: Some(set), .. } = var.value {
                set(model, s);
            }
        }
    }

    fn nan_controller_params() -> ControllerParams {
        let nan = f64::NAN;
        ControllerParams {
            theta_i: nan, t_hold: nan, v_gain: nan, v_slope: nan, stop_factor: nan,
            canon_mode1: [nan; 4], canon_mode2: [nan; 4], torque_limit: nan,
        }
    }

    #[test]
    fn parameter_starts_are_the_domain_defaults() {
        let mut controller = Controller::new();
        controller.cp = nan_controller_params();
        apply_real_parameter_starts(&mut controller);
        assert_eq!((controller.params, controller.cp), (Params::default(), ControllerParams::default()));
        let mut segway = Segway::new();
        segway.cp = nan_controller_params();
        segway.design.rod_mass = f64::NAN;
        apply_real_parameter_starts(&mut segway);
        assert_eq!((segway.params, segway.cp), (Params::default(), ControllerParams::default()));
        assert_eq!(segway.design, Params::default(), "the design_ parameters start at the paper's values");
    }
}
