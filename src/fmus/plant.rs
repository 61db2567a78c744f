//! The SegwayPlant FMU: the wheel and rod of docs/model.md, driven by a torque, with the rider's hold.

use crate::core::model::{Capabilities, Context, DefaultExperiment, EnumerationType, EventUpdate, ModelInfo};
use crate::core::variables::{value_reference, value_references};
use crate::core::serialize::refused;
use crate::core::{Causality, Fault, FmiResult, Initial, Model, Reader, Terminal, Variable, Writer};
use crate::integrate::Stepper;
use crate::segway::real::{seed, Dual64, Real};
use crate::segway::sensitivity::{held_jacobian, jacobian};
use crate::segway::{derivative, held_derivative, Coefficients, Dynamics, Params, RateMemo, State};
use nalgebra::SVector;

use super::{actuation_terminal, refused_parameters, state_terminal, with_physical_parameters};

/// The paper's initial tilt, π/12.
pub const PAPER_TILT: f64 = std::f64::consts::PI / 12.0;

#[derive(Clone, Debug)]
pub struct Plant {
    pub params: Params,
    dynamics: Dynamics,
    /// Derived from `params` when initialization ends.
    coefficients: Coefficients,
    stepper: Stepper,
    /// [x, v, θ, ω]
    pub state: State,
    torque: f64,
    hold: bool,
    /// Whether the log already said that the rod passed the horizontal (said once per run).
    turned_over: bool,
    /// The derivative the last step evaluated last, usually at the state it ended in: the next step's first
    /// evaluation when it starts from there, whatever torque was set in between. Keyed by the state, so no set,
    /// restored state or reset can make it answer wrongly; not part of the FMU state (a restored copy recomputes
    /// the same bits).
    memo: RateMemo,
}

/// ṡ for the parameters, state and inputs given, in the scalar `T` (see `real.rs`).
fn rate_of<T: Real>(params: &Params<T>, dynamics: Dynamics, hold: bool, state: &SVector<T, 4>, torque: T) -> SVector<T, 4> {
    let c = params.coefficients();
    if hold {
        held_derivative(&c, dynamics, state, torque)
    } else {
        derivative(&c, dynamics, state, torque)
    }
}

impl Plant {
    /// ṡ at the current state and inputs. The coefficients come from the current parameters, which in
    /// Initialization Mode may have changed since the last exit (after it they are the stepped ones, bit for bit).
    fn rate(&self) -> State {
        rate_of(&self.params, self.dynamics, self.hold, &self.state, self.torque)
    }

    /// ṡ and its derivative with respect to the Real variable named `by` (a parameter, a state or the torque), by
    /// one forward-mode evaluation of the same right-hand side.
    fn rate_differentiated(&self, by: &str) -> SVector<Dual64, 4> {
        let params = self.params.map(|name, value| seed(by, name, value));
        let state = SVector::<Dual64, 4>::from_fn(|i, _| seed(by, STATE_NAMES[i], self.state[i]));
        rate_of(&params, self.dynamics, self.hold, &state, seed(by, "torque", self.torque))
    }

    /// (∂ṡ/∂s, ∂ṡ/∂T) at the current state and inputs.
    fn rate_jacobian(&self) -> (nalgebra::Matrix4<f64>, nalgebra::Vector4<f64>) {
        let c = self.params.coefficients();
        if self.hold {
            held_jacobian(&c, self.dynamics, &self.state, self.torque)
        } else {
            jacobian(&c, self.dynamics, &self.state, self.torque)
        }
    }
}

/// Value references, looked up in the table when the crate is built.
const TORQUE: u32 = value_reference(Plant::VARIABLES, "torque");
/// The state [x, v, θ, ω] and its derivative, in the order of `State`.
const STATE_NAMES: [&str; 4] = ["x", "v", "theta", "omega"];
const STATE: [u32; 4] = value_references(Plant::VARIABLES, STATE_NAMES);
const RATE: [u32; 4] = value_references(Plant::VARIABLES, ["der(x)", "der(v)", "der(theta)", "der(omega)"]);

fn position(vrs: &[u32; 4], vr: u32) -> Option<usize> {
    vrs.iter().position(|&r| r == vr)
}

/// What the accelerations depend on at a communication point, where the knowns are the inputs and the states
/// (FMI 2.0, section 2.2.8: parameters are not knowns there).
const DER_V_DEPENDS_ON: &[&str] = &["theta", "omega", "torque", "hold"];
/// ... and in Initialization Mode, where every variable with initial = "exact" is a known too: the parameters.
const DER_V_INITIALLY_DEPENDS_ON: &[&str] = &[
    "theta", "omega", "torque", "hold", "wheel_mass", "rod_mass", "wheel_radius", "wheel_inertia", "rod_inertia",
    "rod_length", "gravity", "torque_ratio", "dynamics",
];
const DER_THETA_DEPENDS_ON: &[&str] = &["omega", "hold"];

fn set_hold(plant: &mut Plant, hold: bool) {
    // The rider takes the rod where it is and stops it turning: ω is set to 0 where the rod is held from, at the
    // end of initialization or at the start of the next step, and logged there (a setter has no logger, and ω at
    // this communication point does not depend on the input hold).
    plant.hold = hold;
}

const DYNAMICS_ITEMS: [(&str, &str); 3] = [
    ("nonlinear", "the full nonlinear equations of motion"),
    ("linear", "the paper's linear state space about theta = 0 (s' = A s + B T)"),
    ("small_angle", "the paper's code's variant: sin(theta) -> theta, cos(theta) -> 1, theta*omega^2 terms kept"),
];

impl Model for Plant {
    const INFO: ModelInfo = ModelInfo {
        identifier: "SegwayPlant",
        description: "Planar two-wheeled Segway (wheel plus rod) driven by a wheel torque, with the rider's hold of the rod",
        types: &[EnumerationType {
            name: "Dynamics",
            description: "Which form of the equations of motion the plant integrates",
            items: &DYNAMICS_ITEMS,
        }],
        default_experiment: DefaultExperiment { start_time: 0.0, stop_time: 1.0, step_size: 1e-3 },
        capabilities: Capabilities::ALL,
        documentation: include_str!("plant.html"),
    };

    const TERMINALS: &'static [Terminal] = &[
        state_terminal("The plant's state, out: connect it to the controller's state"),
        actuation_terminal("The torque and the rider's hold, in: connect the controller's actuation to it"),
    ];

    const VARIABLES: &'static [Variable<Self>] = &with_physical_parameters![Plant;
        Variable::enumeration("dynamics", "Which form of the equations of motion to integrate", Causality::Parameter,
            "Dynamics", |m: &Self| m.dynamics.index())
            .start_int(1, |m: &mut Self, i| m.dynamics = Dynamics::from_index(i).unwrap_or_default()),
        Variable::input::<0>("torque", "T: wheel torque; the rod receives -K*T", 0.0).unit("N.m"),
        Variable::boolean("hold", "While true the rider holds the rod: theta stays where it was when the hold began, omega = 0",
            Causality::Input, |m: &Self| m.hold)
            .start_bool(false, set_hold),
        Variable::output::<0>("x", "Wheel position")
            .unit("m")
            .initial(Initial::Exact)
            .depends_on(&["x"])
            .start_real(0.0, |m: &mut Self, v| m.state[0] = v),
        Variable::output::<1>("v", "Wheel velocity")
            .unit("m/s")
            .initial(Initial::Exact)
            .depends_on(&["v"])
            .start_real(0.0, |m: &mut Self, v| m.state[1] = v),
        Variable::output::<2>("theta", "Rod tilt from the vertical, positive toward +x")
            .unit("rad")
            .initial(Initial::Exact)
            .depends_on(&["theta"])
            .start_real(PAPER_TILT, |m: &mut Self, v| m.state[2] = v),
        // Reset to 0 at the event where the rider takes hold of the rod.
        Variable::output::<3>("omega", "Rod tilt rate")
            .unit("rad/s")
            .initial(Initial::Exact)
            .reinit()
            .depends_on(&["omega"])
            .start_real(0.0, |m: &mut Self, v| m.state[3] = v),
        // The state derivatives, for the directional derivatives (the Jacobian of the plant) and for reading.
        Variable::real("der(x)", "Time derivative of x: v", Causality::Local, |m: &Self| m.rate()[0])
            .unit("m/s")
            .derivative_of("x")
            .depends_on(&["v"])
            .initial_depends_on(&["v"]),
        Variable::real("der(v)", "Time derivative of v: the wheel's acceleration", Causality::Local, |m: &Self| m.rate()[1])
            .unit("m/s2")
            .derivative_of("v")
            .depends_on(DER_V_DEPENDS_ON)
            .initial_depends_on(DER_V_INITIALLY_DEPENDS_ON),
        Variable::real("der(theta)", "Time derivative of theta: omega (0 while held)", Causality::Local, |m: &Self| m.rate()[2])
            .unit("rad/s")
            .derivative_of("theta")
            .depends_on(DER_THETA_DEPENDS_ON)
            .initial_depends_on(DER_THETA_DEPENDS_ON),
        Variable::real("der(omega)", "Time derivative of omega: the rod's angular acceleration (0 while held)",
            Causality::Local, |m: &Self| m.rate()[3])
            .unit("rad/s2")
            .derivative_of("omega")
            .depends_on(DER_V_DEPENDS_ON)
            .initial_depends_on(DER_V_INITIALLY_DEPENDS_ON),
    ];

    fn new() -> Self {
        let params = Params::default();
        Plant {
            params,
            dynamics: Dynamics::default(),
            coefficients: params.coefficients(),
            stepper: Stepper::default(),
            state: State::zeros(),
            torque: 0.0,
            hold: false,
            turned_over: false,
            memo: RateMemo::default(),
        }
    }

    fn partial_derivative(&self, _ctx: &Context, unknown: u32, known: u32) -> FmiResult<f64> {
        match (position(&RATE, unknown), position(&STATE, unknown)) {
            (Some(i), _) => Ok(self.rate_differentiated(Self::VARIABLES[known as usize].name)[i].eps),
            // An output is its state: ∂s_i/∂s_j = δ_ij (and the layer asks for nothing else).
            (None, Some(i)) => Ok(if position(&STATE, known) == Some(i) { 1.0 } else { 0.0 }),
            (None, None) => Err(Fault::error(format!("value reference {unknown} is not an unknown of SegwayPlant"))),
        }
    }

    fn output_derivative(&self, ctx: &Context, vr: u32, order: u32) -> FmiResult<f64> {
        let i = position(&STATE, vr)
            .ok_or_else(|| Fault::error(format!("value reference {vr} is not an output of SegwayPlant")))?;
        let rate = self.rate();
        match order {
            1 => Ok(rate[i]),
            // s̈ = ∂ṡ/∂s · ṡ + ∂ṡ/∂T · Ṫ, with Ṫ as the master set it for the next step (0 if it did not).
            _ => {
                let (a, b) = self.rate_jacobian();
                Ok((a * rate + b * ctx.input_derivative(TORQUE, 1))[i])
            }
        }
    }

    fn save(&self, out: &mut Writer) -> FmiResult {
        // The coefficients and the stepper are derived again on loading (see `load`).
        save_params(out, &self.params);
        out.i32(self.dynamics.index());
        out.f64s(self.state.as_slice());
        out.f64(self.torque);
        out.bool(self.hold);
        out.bool(self.turned_over);
        Ok(())
    }

    fn load(&mut self, input: &mut Reader, ctx: &Context, initialized: bool) -> FmiResult {
        self.params = load_params(input, "")?;
        let index = input.i32("dynamics")?;
        self.dynamics = Dynamics::from_index(index)
            .ok_or_else(|| refused("dynamics", format_args!("holds {index}, which is no item of Dynamics")))?;
        self.state = State::from(input.f64s(["x", "v", "theta", "omega"])?);
        self.torque = input.f64("torque")?;
        self.hold = input.bool("hold")?;
        self.turned_over = input.bool("turned_over")?;
        // What exit_initialization derived, derived again the same way (before it, both are unused: exit derives
        // them anew).
        self.coefficients = self.params.coefficients();
        self.memo.clear();
        self.stepper = if initialized { stepper_for(ctx.tolerance) } else { Stepper::default() };
        Ok(())
    }

    fn validate(&self, _ctx: &Context, initialized: bool) -> FmiResult {
        if initialized {
            self.params.validate().map_err(|e| refused_parameters(e.into()))?;
        }
        Ok(())
    }

    fn exit_initialization(&mut self, ctx: &Context) -> FmiResult {
        self.params.validate().map_err(|e| Fault::error(e.to_string()))?;
        self.coefficients = self.params.coefficients();
        self.memo.clear();
        self.stepper = stepper_for(ctx.tolerance);
        self.stop_the_held_rod(ctx, || "at the end of initialization".into());
        Ok(())
    }

    const EVENT_INDICATORS: usize = 2;

    /// The right-hand side the Co-Simulation step integrates, evaluated once.
    fn derivatives(&self, _ctx: &Context, out: &mut [f64]) {
        out.copy_from_slice(self.rate().as_slice());
    }

    /// The rod passing the horizontal, forward (θ = π/2) and backward (θ = −π/2): the event the plant logs.
    fn event_indicators(&self, _ctx: &Context, out: &mut [f64]) {
        let half_turn = std::f64::consts::FRAC_PI_2;
        out.copy_from_slice(&[self.state[2] - half_turn, self.state[2] + half_turn]);
    }

    /// Model Exchange's event iteration: a hold the master set in Event Mode stops the rod (a state reset), and the
    /// rod passing the horizontal is said once in the log, as in Co-Simulation.
    fn update_discrete_states(&mut self, ctx: &Context) -> FmiResult<EventUpdate> {
        let omega = self.state[3];
        self.stop_the_held_rod(ctx, || format!("at the event at t = {}", ctx.time));
        // The solver locates the crossing to its own tolerance: count θ within 1e-9 of ±π/2 as there.
        let half_turn = std::f64::consts::FRAC_PI_2;
        if !self.turned_over && self.state[2].abs() >= half_turn * (1.0 - 1e-9) {
            ctx.logger.event(&format!(
                "the rod passed the horizontal (|theta| = pi/2) at t = {:.9} s; the equations stay valid and the plant keeps integrating them",
                ctx.time
            ));
            self.turned_over = true;
        }
        Ok(EventUpdate { states_changed: self.state[3] != omega, next_time_event: None })
    }

    fn inputs(&self) -> &[f64] {
        std::slice::from_ref(&self.torque)
    }

    fn inputs_mut(&mut self) -> &mut [f64] {
        std::slice::from_mut(&mut self.torque)
    }

    fn outputs(&self) -> &[f64] {
        self.state.as_slice()
    }

    fn do_step(&mut self, ctx: &Context, t: f64, h: f64) -> FmiResult {
        let (c, dynamics, torque) = (self.coefficients, self.dynamics, self.torque);
        // The step starts from the rod stopped if it is held; the plant's own state changes only if the step
        // succeeds (a discarded step leaves the plant as it was at t, `Model::do_step`).
        let start = self.held_start(ctx, || format!("at t = {t}"));
        // Within the step the torque follows the polynomial of the master's derivatives, if it gave any.
        let polynomial = ctx.input_polynomial(TORQUE).filter(|p| !p.is_constant());
        let torque_at = move |time: f64| polynomial.map_or(torque, |p| p.value_at(time));
        let held = self.hold;
        // Pick the right-hand side once per step, not once per evaluation: each form below compiles to its own loop.
        // Every evaluation goes through the memo: the torque-free part of the derivative is the expensive one (sin,
        // cos), the torque enters after it.
        if polynomial.is_none() {
            self.integrate(ctx, t, h, &start, |_, s, memo| memo.rate(&c, dynamics, held, s).at(torque))
        } else {
            self.integrate(ctx, t, h, &start, |time, s, memo| memo.rate(&c, dynamics, held, s).at(torque_at(time)))
        }
    }
}

impl Plant {
    /// A held rod does not turn: set ω to 0 while `hold` is true, and say so when that changes ω (the master
    /// may have set it, initial = "exact"), so that the master knows why its value changed.
    /// `when` is only made when there is something to say (this runs at every step).
    fn stop_the_held_rod(&mut self, ctx: &Context, when: impl FnOnce() -> String) {
        self.state = self.held_start(ctx, when);
    }

    /// The state with the rod stopped if it is held (`stop_the_held_rod`'s, without setting it), said as there.
    #[inline(always)]
    fn held_start(&self, ctx: &Context, when: impl FnOnce() -> String) -> State {
        let mut start = self.state;
        if self.hold && start[3] != 0.0 {
            ctx.logger.event(&format!(
                "the rider holds the rod: omega = {} rad/s is set to 0 {} (a held rod does not turn)",
                start[3],
                when()
            ));
            start[3] = 0.0;
        }
        start
    }

    /// The rod passed the horizontal within the step from `t` by `h`: find when |θ| reached π/2 by bisection on
    /// the integrated solution, so that the time logged does not depend on the communication step, and say so.
    /// It happens once per run: out of line, so that the step's own path stays small.
    #[cold]
    #[inline(never)]
    fn log_turning_over(
        &mut self,
        ctx: &Context,
        t: f64,
        h: f64,
        start: &State,
        rhs: impl Fn(f64, &State, &mut RateMemo) -> State + Copy,
    ) {
        let half_turn = std::f64::consts::FRAC_PI_2;
        let (mut before, mut after) = (0.0, h);
        for _ in 0..60 {
            let mid = 0.5 * (before + after);
            let mut scratch = RateMemo::default();
            if self.stepper.advance(|time, s| rhs(time, s, &mut scratch), t, start, mid).y[2].abs() > half_turn {
                after = mid;
            } else {
                before = mid;
            }
        }
        let at = t + after;
        ctx.logger.event(&format!(
            "the rod passed the horizontal (|theta| = pi/2) at t = {at:.9} s; the equations stay valid and the plant keeps integrating them"
        ));
        self.turned_over = true;
    }

    /// Advance from `start`, the state at `t`, by `h` under the right-hand side `rhs` into the plant's state; a
    /// non-finite result is a discard that keeps the plant's state as it was.
    fn integrate(
        &mut self,
        ctx: &Context,
        t: f64,
        h: f64,
        start: &State,
        rhs: impl Fn(f64, &State, &mut RateMemo) -> State + Copy,
    ) -> FmiResult {
        // A local copy: the compiler keeps it out of the model, which the stepper's state may alias.
        let mut memo = self.memo;
        memo.start();
        let out = self.stepper.advance(|time, s| rhs(time, s, &mut memo), t, start, h);
        if let Some(reason) = out.gave_up {
            return Err(Fault::discard(format!("{reason} (in the step from t = {t} by h = {h})")));
        }
        let next = out.y;
        if !next.iter().all(|x| x.is_finite()) {
            return Err(Fault::discard(format!(
                "the state became non-finite in the step from t = {t} by h = {h}"
            )));
        }
        if !self.turned_over && next[2].abs() > std::f64::consts::FRAC_PI_2 {
            self.log_turning_over(ctx, t, h, start, rhs);
        }
        self.state = next;
        self.memo = memo;
        Ok(())
    }
}

/// The stepper for the tolerance a master asked for: a tighter one than the default is honoured, a looser one
/// is not, so that the accuracy promised in the documentation always holds.
fn stepper_for(tolerance: Option<f64>) -> Stepper {
    match tolerance {
        Some(tol) if tol < Stepper::default().tolerance() => Stepper::with_tolerance(tol),
        _ => Stepper::default(),
    }
}

/// The physical parameters in a serialized FMU state, for every model that carries them.
pub(crate) fn save_params(out: &mut Writer, p: &Params) {
    out.f64s(&[
        p.wheel_mass,
        p.rod_mass,
        p.wheel_radius,
        p.wheel_inertia,
        p.rod_inertia,
        p.rod_length,
        p.gravity,
        p.torque_ratio,
    ]);
}

/// The physical parameters of a serialized FMU state, each named as its variable: `prefix` and the field's name.
pub(crate) fn load_params(input: &mut Reader, prefix: &str) -> FmiResult<Params> {
    const NAMES: [&str; 8] =
        ["wheel_mass", "rod_mass", "wheel_radius", "wheel_inertia", "rod_inertia", "rod_length", "gravity", "torque_ratio"];
    let names = NAMES.map(|name| format!("{prefix}{name}"));
    let [wheel_mass, rod_mass, wheel_radius, wheel_inertia, rod_inertia, rod_length, gravity, torque_ratio] =
        input.f64s(names.each_ref().map(String::as_str))?;
    Ok(Params { wheel_mass, rod_mass, wheel_radius, wheel_inertia, rod_inertia, rod_length, gravity, torque_ratio })
}
