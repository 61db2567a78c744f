//! The Segway FMU: the plant and the two-mode controller in one FMU ([`ClosedLoop`] of the domain), for masters
//! that want the paper's scenario without wiring two FMUs. Inside it the controller acts continuously and the mode
//! switch happens exactly at `t_hold`, so the result does not depend on the communication step.

use crate::core::model::{Capabilities, Context, DefaultExperiment, EventUpdate, ModelInfo};
use crate::core::variables::{value_reference, value_references};
use crate::core::serialize::refused;
use crate::core::{Causality, Fault, FmiResult, Model, Reader, Terminal, Variability, Variable, Writer};
use crate::integrate::Stepper;
use crate::segway::control::{self, limit_indicators, stop_target, torque_jacobian, v_ref, CANONICAL_GAIN_NAMES};
use crate::segway::dynamics::{derivative, held_derivative};
use crate::segway::params::PHYSICAL_PARAMETER_NAMES;
use crate::segway::real::{seed, Dual64};
use crate::segway::sensitivity::{held_jacobian, jacobian};
use crate::segway::{
    design_gains, ClosedLoop, ControllerParams, Dynamics, Gains, Mode, Params, RateMemo, ScenarioError,
    State,
};
use nalgebra::SVector;

use super::controller::{
    check_differentiable, load_controller_params, save_controller_params,
    names, with_controller_parameters, GAIN_NAMES, TORQUE_PARAMETERS, V_REF_DEPENDS_ON,
};
use crate::segway::scenario::switch_reached;
use super::plant::{load_params, save_params, Plant, PAPER_TILT};
use super::{refused_parameters, state_terminal};

#[derive(Clone, Debug)]
pub struct Segway {
    pub params: Params,
    pub cp: ControllerParams,
    /// Whether the controller is designed for `params` (the paper's loop) or for `design` (a controller designed
    /// for a plant other than the real one).
    design_for_plant: bool,
    pub(crate) design: Params,
    dynamics: Dynamics,
    /// The gains of `closed_loop`, where the shared variable rows read them.
    gains: Gains,
    /// The loop at the current communication point. Until initialization ends it is rebuilt from the parameters
    /// at every `calculate`, so that a master reading in initialization mode sees what its parameters give.
    closed_loop: ClosedLoop,
    initialized: bool,
    /// The plant derivative the last step evaluated last, for the next step's first evaluation (see
    /// [`crate::segway::RateMemo`]); cleared whenever `closed_loop` is replaced, not part of the FMU state.
    memo: RateMemo,
}

impl Segway {
    /// The loop at t = 0 for the current parameters: s(0) = [0, 0, θ_i, 0].
    fn start(&self) -> Result<ClosedLoop, ScenarioError> {
        let design = if self.design_for_plant { &self.params } else { &self.design };
        ClosedLoop::from_rest_designed_for(self.params, design, self.dynamics, self.cp)
    }

    fn state(&self, i: usize) -> f64 {
        self.closed_loop.s[i]
    }

    /// ∂(ṡ)/∂s of the closed loop now: the plant's Jacobian with the controller's torque gradient fed back.
    /// Also the torque's gradient ∂T/∂s it feeds back.
    fn closed_loop_jacobian(&self) -> (nalgebra::Matrix4<f64>, nalgebra::RowVector4<f64>) {
        let l = &self.closed_loop;
        let gradient = torque_jacobian(l.mode, &l.gains, &l.cp, &l.s, l.v_ref, l.x_target);
        let (a, b) = match l.mode {
            Mode::Hold => held_jacobian(&l.coefficients, l.dynamics, &l.s, l.torque()),
            Mode::Balance => jacobian(&l.coefficients, l.dynamics, &l.s, l.torque()),
        };
        (a + b * gradient, gradient)
    }

    /// ṡ, s̈ and the torque's gradient of the closed loop now: s̈ = (∂f/∂s + ∂f/∂T·∂T/∂s)·ṡ, the hold's
    /// equations in mode 1 (the law is linear in s, and the stop target is fixed within a mode's equations).
    fn rates(&self) -> (State, State, nalgebra::RowVector4<f64>) {
        let first = self.closed_loop.derivative();
        let (jacobian, gradient) = self.closed_loop_jacobian();
        (first, jacobian * first, gradient)
    }
}

const STATE_NAMES: &[&str] = &["x", "v", "theta", "omega"];
const STATE_OUTPUTS: [u32; 4] = value_references(Segway::VARIABLES, ["x", "v", "theta", "omega"]);
const RATE: [u32; 4] = value_references(Segway::VARIABLES, ["der(x)", "der(v)", "der(theta)", "der(omega)"]);
const TORQUE: u32 = value_reference(Segway::VARIABLES, "torque");
const X_TARGET: u32 = value_reference(Segway::VARIABLES, "x_target");
const V_REF: u32 = value_reference(Segway::VARIABLES, "v_ref");
const GAINS: [u32; 8] = value_references(Segway::VARIABLES, GAIN_NAMES);

/// The parameters of the plant the controller is designed for when design_for_plant is false (`Params` field
/// names with the prefix `design_`).
const DESIGN_PARAMETER_NAMES: [&str; 8] = [
    "design_wheel_mass",
    "design_rod_mass",
    "design_wheel_radius",
    "design_wheel_inertia",
    "design_rod_inertia",
    "design_rod_length",
    "design_gravity",
    "design_torque_ratio",
];
/// The gains are designed for the plant's parameters or for the design_ ones, as design_for_plant says.
const DESIGNED_FROM: [&str; 17] = names(&[&PHYSICAL_PARAMETER_NAMES, &DESIGN_PARAMETER_NAMES, &["design_for_plant"]]);
const MODE1_GAIN_DEPENDS_ON: [&str; 21] = names(&[&DESIGNED_FROM, &CANONICAL_GAIN_NAMES[0]]);
const MODE2_GAIN_DEPENDS_ON: [&str; 21] = names(&[&DESIGNED_FROM, &CANONICAL_GAIN_NAMES[1]]);
/// The torque at the start: the controller's parameters (`TORQUE_PARAMETERS`) and the design_ ones.
const TORQUE_INITIALLY_DEPENDS_ON: [&str; 30] =
    names(&[&TORQUE_PARAMETERS, &DESIGN_PARAMETER_NAMES, &["design_for_plant"]]);
/// The accelerations at the start: the torque's parameters and the plant's own (with its `dynamics`). The
/// velocities der(x) = v and der(theta) = omega start at 0 whatever the parameters.
const RATE_INITIALLY_DEPENDS_ON: [&str; 31] = names(&[&TORQUE_INITIALLY_DEPENDS_ON, &["dynamics"]]);

impl Segway {
    /// For `gain!`: see `DESIGNED_FROM`.
    pub(crate) const MODE1_GAIN_DEPENDS_ON: &'static [&'static str] = &MODE1_GAIN_DEPENDS_ON;
    pub(crate) const MODE2_GAIN_DEPENDS_ON: &'static [&'static str] = &MODE2_GAIN_DEPENDS_ON;

    /// ∂unknown/∂(the parameter named `by`) at the start, where the loop is a function of the parameters alone:
    /// the start [0, 0, θ_i, 0], the gains, v_ref and the first mode's torque of `ClosedLoop::new`, evaluated once
    /// in dual numbers (see `real.rs`).
    fn initial_partial(&self, unknown: u32, by: &str) -> FmiResult<f64> {
        // Parameters that make no loop read as not a number (see `calculate`): they have no derivatives either.
        self.start().map_err(|e| Fault::error(format!("no derivatives at parameters that make no closed loop: {e}")))?;
        let seeded = |name: &'static str, value: f64| seed(by, name, value);
        let cp = self.cp.map(seeded);
        let zero = Dual64::from_re(0.0);
        let start = SVector::<Dual64, 4>::new(zero, zero, cp.theta_i, zero);
        let design = if self.design_for_plant {
            self.params.map(seeded)
        } else {
            let by_design = by.strip_prefix("design_");
            self.design.map(|name, value| Dual64::new(value, if by_design == Some(name) { 1.0 } else { 0.0 }))
        };
        let gains = design_gains(&design.coefficients(), &cp)
            .map_err(|e| Fault::error(format!("the gains have no derivatives here: {e}")))?;
        let l = &self.closed_loop;
        let torque = || {
            check_differentiable(by, &self.cp, l.torque(), l.mode == Mode::Balance)?;
            Ok(control::torque(l.mode, &gains, &cp, &start, v_ref(&cp), stop_target(&start, &cp)).eps)
        };
        let rate = |i: usize| -> FmiResult<f64> {
            let torque = control::torque(l.mode, &gains, &cp, &start, v_ref(&cp), stop_target(&start, &cp));
            // der(v) goes through the torque; der(omega) too once the rod is free (held, it is 0 whatever).
            if i == 1 || (i == 3 && l.mode == Mode::Balance) {
                check_differentiable(by, &self.cp, l.torque(), l.mode == Mode::Balance)?;
            }
            let plant = self.params.map(seeded).coefficients();
            let rate = match l.mode {
                Mode::Hold => held_derivative(&plant, self.dynamics, &start, torque),
                Mode::Balance => derivative(&plant, self.dynamics, &start, torque),
            };
            Ok(rate[i].eps)
        };
        if let Some(i) = RATE.iter().position(|&r| r == unknown) {
            return rate(i);
        }
        match unknown {
            TORQUE => torque(),
            V_REF => Ok(v_ref(&cp).eps),
            _ if unknown == STATE_OUTPUTS[2] => Ok(start[2].eps),
            _ => GAINS.iter().position(|&g| g == unknown).map(|i| gains.entry(i).eps).ok_or_else(|| {
                Fault::error(format!("Segway declares no dependency of value reference {unknown} on '{by}'"))
            }),
        }
    }
}

impl Model for Segway {
    const INFO: ModelInfo = ModelInfo {
        identifier: "Segway",
        description: "The paper's closed loop in one FMU: the planar Segway and its two-mode controller, with the switch exactly at t_hold",
        // The plant's `Dynamics` type: the same parameter, the same items.
        types: Plant::INFO.types,
        default_experiment: DefaultExperiment { start_time: 0.0, stop_time: 20.0, step_size: 0.01 },
        // No inputs: nothing to interpolate.
        capabilities: Capabilities { can_interpolate_inputs: false, ..Capabilities::ALL },
        documentation: include_str!("closed_loop.html"),
    };

    const TERMINALS: &'static [Terminal] = &[state_terminal("The Segway's state, out")];

    const VARIABLES: &'static [Variable<Self>] = &with_controller_parameters![Segway as
        params "" "",
        design "design_" "The plant the controller is designed for, used for the gains when design_for_plant is false: ";
        t_hold: "t_h: how long the rider holds the rod, from the start time; mode 2 starts exactly at t_hold";
        Variable::enumeration("dynamics", "Which form of the equations of motion to integrate", Causality::Parameter,
            "Dynamics", |m: &Self| m.dynamics.index())
            .start_int(1, |m: &mut Self, i| m.dynamics = Dynamics::from_index(i).unwrap_or_default()),
        // The state: at a communication point (and in Model Exchange) each output is its own continuous-time state.
        Variable::real("x", "Wheel position; x(0) = 0", Causality::Output, |m: &Self| m.state(0)).unit("m").depends_on(&["x"]).initial_depends_on(&[]),
        Variable::real("v", "Wheel velocity; v(0) = 0", Causality::Output, |m: &Self| m.state(1)).unit("m/s").depends_on(&["v"]).initial_depends_on(&[]),
        Variable::real("theta", "Rod tilt from the vertical, positive toward +x; theta(0) = theta_i", Causality::Output,
            |m: &Self| m.state(2))
            .unit("rad")
            .depends_on(&["theta"]).initial_depends_on(&["theta_i"]),
        Variable::real("omega", "Rod tilt rate; omega(0) = 0", Causality::Output, |m: &Self| m.state(3)).unit("rad/s").depends_on(&["omega"]).initial_depends_on(&[]),
        // At a communication point (and in Model Exchange) the knowns are the four states; at the start, where the
        // state is [0, 0, theta_i, 0], the outputs are functions of the parameters.
        Variable::real("torque", "T: the wheel torque the controller commands now", Causality::Output, |m: &Self| m.closed_loop.torque())
            .unit("N.m")
            .depends_on(STATE_NAMES).initial_depends_on(&TORQUE_INITIALLY_DEPENDS_ON),
        Variable::integer("mode", "1 while the rider holds the rod, 2 from t_hold on", Causality::Output,
            |m: &Self| m.closed_loop.mode.index())
            .int_range(1, 2)
            .depends_on(&[]).initial_depends_on(&["t_hold"]),
        Variable::boolean("hold", "True in mode 1: the rider holds the rod", Causality::Output,
            |m: &Self| m.closed_loop.mode == Mode::Hold)
            .depends_on(&[]).initial_depends_on(&["t_hold"]),
        Variable::real("v_ref", "The velocity reference of mode 1, v_gain*tanh(v_slope*theta_i)", Causality::Output,
            |m: &Self| m.closed_loop.v_ref)
            .unit("m/s")
            .depends_on(&[]).initial_depends_on(V_REF_DEPENDS_ON),
        Variable::real("x_target", "The stop position: latched at t_hold as x + stop_factor*v; before it, the value it would take now",
            Causality::Output, |m: &Self| m.closed_loop.x_target)
            .unit("m")
            .depends_on(&["x", "v"]).initial_depends_on(&[]),
        // The state derivatives of the closed loop: the right-hand side both interfaces integrate.
        Variable::real("der(x)", "Time derivative of x: v", Causality::Local, |m: &Self| m.closed_loop.derivative()[0])
            .unit("m/s")
            .derivative_of("x")
            .depends_on(&["v"])
            .initial_depends_on(&[]),
        Variable::real("der(v)", "Time derivative of v: the wheel's acceleration under the controller's torque", Causality::Local,
            |m: &Self| m.closed_loop.derivative()[1])
            .unit("m/s2")
            .derivative_of("v")
            .depends_on(STATE_NAMES)
            .initial_depends_on(&RATE_INITIALLY_DEPENDS_ON),
        Variable::real("der(theta)", "Time derivative of theta: omega (0 while the rider holds the rod)", Causality::Local,
            |m: &Self| m.closed_loop.derivative()[2])
            .unit("rad/s")
            .derivative_of("theta")
            .depends_on(&["omega"])
            .initial_depends_on(&[]),
        Variable::real("der(omega)", "Time derivative of omega: the rod's angular acceleration (0 while held)", Causality::Local,
            |m: &Self| m.closed_loop.derivative()[3])
            .unit("rad/s2")
            .derivative_of("omega")
            .depends_on(STATE_NAMES)
            .initial_depends_on(&RATE_INITIALLY_DEPENDS_ON),
        Variable::boolean("design_for_plant",
            "True: the gains are designed for the plant's own parameters; false: for the design_ parameters",
            Causality::Parameter, |m: &Self| m.design_for_plant)
            .variability(Variability::Fixed)
            .start_bool(true, |m: &mut Self, b| m.design_for_plant = b),
    ];

    fn new() -> Self {
        let params = Params::default();
        let cp = ControllerParams { theta_i: PAPER_TILT, ..ControllerParams::default() };
        let closed_loop = ClosedLoop::from_rest(params, Dynamics::default(), cp)
            .expect("the paper's scenario is a valid closed loop");
        Segway {
            params,
            cp,
            design_for_plant: true,
            design: params,
            dynamics: Dynamics::default(),
            gains: closed_loop.gains,
            closed_loop,
            initialized: false,
            memo: RateMemo::default(),
        }
    }

    fn save(&self, out: &mut Writer) -> FmiResult {
        save_params(out, &self.params);
        save_controller_params(out, &self.cp);
        out.bool(self.design_for_plant);
        save_params(out, &self.design);
        out.i32(self.dynamics.index());
        // Once initialized, the loop's own course; all else of it derives from the parameters (see `load`), and
        // before initialization all of it does.
        if self.initialized {
            let l = &self.closed_loop;
            out.i32(l.mode.index());
            out.f64s(&[l.x_target, l.t]);
            out.f64s(l.s.as_slice());
        }
        Ok(())
    }

    fn load(&mut self, input: &mut Reader, _ctx: &Context, initialized: bool) -> FmiResult {
        self.params = load_params(input, "")?;
        self.cp = load_controller_params(input)?;
        self.design_for_plant = input.bool("design_for_plant")?;
        self.design = load_params(input, "design_")?;
        let index = input.i32("dynamics")?;
        self.dynamics = Dynamics::from_index(index)
            .ok_or_else(|| refused("dynamics", format_args!("holds {index}, which is no item of Dynamics")))?;
        self.initialized = initialized;
        if !initialized {
            self.calculate();
            return Ok(());
        }
        let index = input.i32("mode")?;
        let mode = Mode::from_index(index).ok_or_else(|| refused("mode", format_args!("holds {index}, which is neither 1 nor 2")))?;
        let [x_target, t] = input.f64s(["x_target", "elapsed"])?;
        let s = State::from(input.f64s(["x", "v", "theta", "omega"])?);
        // The loop as exit_initialization built it (impossible parameters are refused by `validate`), on its course.
        let start = self.start().unwrap_or(self.closed_loop);
        self.closed_loop = ClosedLoop { mode, x_target, t, s, ..start };
        self.gains = self.closed_loop.gains;
        self.memo.clear();
        Ok(())
    }

    fn validate(&self, _ctx: &Context, initialized: bool) -> FmiResult {
        if !initialized {
            return Ok(());
        }
        self.start().map_err(refused_parameters)?;
        let l = &self.closed_loop;
        for (name, value) in [("x_target", l.x_target), ("elapsed", l.t), ("x", l.s[0]), ("v", l.s[1]), ("theta", l.s[2]), ("omega", l.s[3])] {
            if !value.is_finite() {
                return Err(refused(name, format_args!("= {value} is not a finite number")));
            }
        }
        let t_hold = self.cp.t_hold;
        match l.mode {
            _ if l.t < 0.0 => Err(refused("elapsed", format_args!("= {} is before the start", l.t))),
            Mode::Hold if l.t >= t_hold => {
                Err(refused("mode", format_args!("is 1 (hold) {} s after the start, past t_hold = {t_hold} s", l.t)))
            }
            Mode::Balance if !switch_reached(t_hold, l.t) => {
                Err(refused("mode", format_args!("is 2 (balance) {} s after the start, before t_hold = {t_hold} s", l.t)))
            }
            // While the rider holds the rod it stays at theta_i, still, and the target follows x + stop_factor·v.
            Mode::Hold if l.s[2] != self.cp.theta_i || l.s[3] != 0.0 => Err(refused(
                if l.s[3] != 0.0 { "omega" } else { "theta" },
                format_args!("is not where the rider holds the rod (theta = theta_i = {}, omega = 0)", self.cp.theta_i),
            )),
            Mode::Hold if l.x_target != stop_target(&l.s, &self.cp) => Err(refused(
                "x_target",
                format_args!("= {} is not x + stop_factor*v = {} while the rider holds the rod", l.x_target, stop_target(&l.s, &self.cp)),
            )),
            _ => Ok(()),
        }
    }

    fn exit_initialization(&mut self, _ctx: &Context) -> FmiResult {
        self.closed_loop = self.start().map_err(|e| Fault::error(e.to_string()))?;
        self.memo.clear();
        self.gains = self.closed_loop.gains;
        self.initialized = true;
        Ok(())
    }

    fn calculate(&mut self) {
        if self.initialized {
            return;
        }
        match self.start() {
            Ok(closed_loop) => {
                self.gains = closed_loop.gains;
                self.closed_loop = closed_loop;
            }
            // Parameters that cannot make a loop are refused when initialization ends; until then the values
            // read are not a number rather than those of other parameters.
            Err(_) => {
                let nan = nalgebra::RowVector4::repeat(f64::NAN);
                self.gains = Gains { mode1: nan, mode2: nan };
                self.closed_loop.s = State::repeat(f64::NAN);
                self.closed_loop.x_target = f64::NAN;
            }
        }
    }

    /// Only asked in Initialization Mode: at a communication point the Segway has no known to differentiate by.
    /// The time derivatives of the outputs along the closed loop.
    fn output_derivative(&self, _ctx: &Context, vr: u32, order: u32) -> FmiResult<f64> {
        let (first, second, gradient) = self.rates();
        let rate = if order == 1 { first } else { second };
        Ok(match vr {
            TORQUE => gradient.dot(&rate.transpose()),
            // Before t_hold the target is x + stop_factor·v; from t_hold on it is latched.
            X_TARGET if self.closed_loop.mode == Mode::Hold => rate[0] + self.cp.stop_factor * rate[1],
            _ => STATE_OUTPUTS.iter().position(|&r| r == vr).map_or(0.0, |i| rate[i]),
        })
    }

    /// ∂unknown/∂known: in Initialization Mode with respect to the parameters ([`Segway::initial_partial`]); at a
    /// communication point and in Model Exchange with respect to the four states, the knowns there.
    fn partial_derivative(&self, _ctx: &Context, unknown: u32, known: u32) -> FmiResult<f64> {
        if !self.initialized {
            return self.initial_partial(unknown, Self::VARIABLES[known as usize].name);
        }
        let j = STATE_OUTPUTS.iter().position(|&r| r == known).ok_or_else(|| {
            Fault::error(format!("Segway declares no dependency of value reference {unknown} on value reference {known}"))
        })?;
        let l = &self.closed_loop;
        if let Some(i) = RATE.iter().position(|&r| r == unknown) {
            return Ok(self.closed_loop_jacobian().0[(i, j)]);
        }
        if let Some(i) = STATE_OUTPUTS.iter().position(|&r| r == unknown) {
            return Ok(if i == j { 1.0 } else { 0.0 });
        }
        match unknown {
            TORQUE => Ok(torque_jacobian(l.mode, &l.gains, &l.cp, &l.s, l.v_ref, l.x_target)[j]),
            // Before the release the target follows x + stop_factor·v; latched, it is fixed.
            X_TARGET => Ok(match (l.mode, j) {
                (Mode::Hold, 0) => 1.0,
                (Mode::Hold, 1) => l.cp.stop_factor,
                _ => 0.0,
            }),
            _ => Err(Fault::error(format!("value reference {unknown} is not an unknown of Segway with respect to a state"))),
        }
    }

    const EVENT_INDICATORS: usize = 2;

    fn set_continuous_states(&mut self, x: &[f64]) {
        self.closed_loop.set_state(State::from_column_slice(x));
    }

    fn derivatives(&self, _ctx: &Context, out: &mut [f64]) {
        out.copy_from_slice(self.closed_loop.derivative().as_slice());
    }

    /// The torque limit's kinks, as in the controller.
    fn event_indicators(&self, _ctx: &Context, out: &mut [f64]) {
        let l = &self.closed_loop;
        out.copy_from_slice(&limit_indicators(l.mode, &l.gains, &l.cp, &l.s, l.v_ref, l.x_target));
    }

    /// Model Exchange's event iteration: the release is the time event at t_hold (from the start), where the stop
    /// target latches from the state there.
    fn update_discrete_states(&mut self, ctx: &Context) -> FmiResult<EventUpdate> {
        let l = &mut self.closed_loop;
        l.t = ctx.time - ctx.start_time;
        if l.release_if_due() {
            ctx.logger.event(&format!(
                "released the rod at t = {} (t_hold = {} s): mode 2, stop target x_target = {} m",
                ctx.time, l.cp.t_hold, l.x_target
            ));
        }
        let next_time_event = (l.mode == Mode::Hold).then_some(ctx.start_time + l.cp.t_hold);
        Ok(EventUpdate { states_changed: false, next_time_event })
    }

    fn do_step(&mut self, ctx: &Context, t: f64, h: f64) -> FmiResult {
        let before = self.closed_loop.mode;
        // `advance` leaves the loop unchanged when it fails, which is what a discarded step promises.
        self.closed_loop.advance_with(h, &Stepper::default(), &mut self.memo).map_err(|e| match e {
            ScenarioError::NonFinite { .. } | ScenarioError::StepperGaveUp(_) => {
                Fault::discard(format!("{e} (communication point t = {t}, h = {h})"))
            }
            other => Fault::error(other.to_string()),
        })?;
        if before == Mode::Hold && self.closed_loop.mode == Mode::Balance {
            ctx.logger.event(&format!(
                "released the rod at t_hold = {} s (in the step from t = {t}): mode 2, stop target x_target = {} m",
                self.cp.t_hold, self.closed_loop.x_target
            ));
        }
        Ok(())
    }
}
