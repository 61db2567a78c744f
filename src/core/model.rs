//! What a model tells the generic layer: its identity, its variable table, and how it initializes and steps.

use super::logging::Logger;
use super::serialize::{Reader, Writer};
use super::status::{Fault, FmiResult};
use super::variables::{Value, Variable};

/// A named enumeration type of the description's `TypeDefinitions`: items are numbered from 1 in order.
pub struct EnumerationType {
    pub name: &'static str,
    pub description: &'static str,
    /// (item name, item description)
    pub items: &'static [(&'static str, &'static str)],
}

pub struct DefaultExperiment {
    pub start_time: f64,
    pub stop_time: f64,
    pub step_size: f64,
}

/// The optional capabilities of FMI 2.0 Co-Simulation, as the description declares them.
pub struct Capabilities {
    pub can_interpolate_inputs: bool,
    pub max_output_derivative_order: u32,
    pub can_get_and_set_fmu_state: bool,
    pub can_serialize_fmu_state: bool,
    pub provides_directional_derivative: bool,
}

impl Capabilities {
    /// Every optional capability of FMI 2.0 Co-Simulation but asynchronous stepping, which every FMU of this
    /// crate declares.
    pub const ALL: Capabilities = Capabilities {
        can_interpolate_inputs: true,
        max_output_derivative_order: 2,
        can_get_and_set_fmu_state: true,
        can_serialize_fmu_state: true,
        provides_directional_derivative: true,
    };
}

/// What the event iteration of Model Exchange tells the master after one update of the discrete states
/// (`fmi2NewDiscreteStates`): whether the continuous states changed, and when the next time event is.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EventUpdate {
    /// The update changed the continuous states (a state reset): `valuesOfContinuousStatesChanged`.
    pub states_changed: bool,
    /// The time of the next time event, if the model has one ahead: `nextEventTime`.
    pub next_time_event: Option<f64>,
}

/// The identity of a model: everything of its description that is not a variable.
pub struct ModelInfo {
    /// The model identifier: the name of the binary and of the `.fmu`.
    pub identifier: &'static str,
    pub description: &'static str,
    pub types: &'static [EnumerationType],
    pub default_experiment: DefaultExperiment,
    pub capabilities: Capabilities,
    /// The body of `documentation/index.html`: the model, its equations and its variables (HTML fragment).
    pub documentation: &'static str,
}

/// A Real input as the master gave it with `fmi2SetRealInputDerivatives`: from the communication point `from` on,
/// `u(t) = value + Σₖ u⁽ᵏ⁾·(t − from)ᵏ/k!`, derivatives of any order (FMI 2.0 declares no highest order, so none
/// is refused). It stays in force over every following step until the master sets that input's value or
/// derivatives at a later communication point.
#[derive(Clone, Debug, PartialEq)]
pub struct InputPolynomial {
    pub vr: u32,
    /// The communication point the value and the derivatives were given for.
    pub from: f64,
    /// The input's value at `from`: what the master set, and what `fmi2GetReal` of the input reads back.
    pub value: f64,
    /// (order, derivative at `from`), orders ascending and unique, none zero.
    pub derivatives: Vec<(u32, f64)>,
}

impl InputPolynomial {
    /// The `order`-th time derivative of the input at `time` (order 0: its value).
    pub fn derivative_at(&self, time: f64, order: u32) -> f64 {
        let tau = time - self.from;
        let mut sum = if order == 0 { self.value } else { 0.0 };
        // c = τ^(k − order)/(k − order)!, built term by term: factorials of high orders would overflow, the
        // quotient does not until the terms stop mattering.
        let mut c = 1.0;
        let mut k = order;
        for &(n, d) in self.derivatives.iter().filter(|&&(n, d)| n >= order && d != 0.0) {
            while k < n {
                k += 1;
                c *= tau / (k - order) as f64;
                if c == 0.0 {
                    return sum;
                }
            }
            sum += c * d;
            if !sum.is_finite() {
                return sum;
            }
        }
        sum
    }

    pub fn value_at(&self, time: f64) -> f64 {
        self.derivative_at(time, 0)
    }

    /// Whether the input stays at its value (every derivative given is zero).
    pub fn is_constant(&self) -> bool {
        self.derivatives.iter().all(|&(_, d)| d == 0.0)
    }
}

/// What a model may use while it initializes or steps: the experiment's settings and the instance's logger.
pub struct Context<'a> {
    /// The relative tolerance the master asked for in `fmi2SetupExperiment`, if any.
    pub tolerance: Option<f64>,
    /// The experiment's start time (`startTime` of `fmi2SetupExperiment`, 0 when it was not called): models that
    /// count time from the start, like the rider's hold, count from here.
    pub start_time: f64,
    /// The communication point the instance is at.
    pub time: f64,
    pub logger: &'a Logger,
    /// The inputs that follow a polynomial the master gave (empty unless it set input derivatives).
    pub input_polynomials: &'a [InputPolynomial],
}

impl Context<'_> {
    /// The polynomial the Real input `vr` follows, if the master gave it derivatives; without one the input holds
    /// its value.
    pub fn input_polynomial(&self, vr: u32) -> Option<&InputPolynomial> {
        self.input_polynomials.iter().find(|p| p.vr == vr)
    }

    /// The `order`-th time derivative (order ≥ 1) of the Real input `vr` at the current communication point; 0
    /// where none was given.
    pub fn input_derivative(&self, vr: u32, order: u32) -> f64 {
        self.input_polynomial(vr).map_or(0.0, |p| p.derivative_at(self.time, order))
    }
}

/// A group of a model's variables that a system tool connects to another model's in one connection (FMI 3.0's
/// terminals): the plant's measured state to the controller's inputs, the controller's torque and hold back to the
/// plant's. Two terminals of the same `kind` plug together member by member, each member named as its variable.
#[derive(Debug)]
pub struct Terminal {
    pub name: &'static str,
    /// The kind both ends of a connection share, so that a tool offers to connect only terminals that fit.
    pub kind: &'static str,
    pub description: &'static str,
    /// The names of the member variables, each a row of the model's variable table.
    pub members: &'static [&'static str],
}

/// A model the generic layer can run. `Clone` is the FMU state: a copy of the model is a complete snapshot.
pub trait Model: Clone + Send + 'static {
    const INFO: ModelInfo;
    /// The variable table. The value reference of a variable is its position.
    const VARIABLES: &'static [Variable<Self>];
    /// The model's terminals (FMI 3.0's `terminalsAndIcons.xml`); none unless a model declares them.
    const TERMINALS: &'static [Terminal] = &[];

    /// The model before start values are applied; the generic layer then applies every start value of the table.
    fn new() -> Self;

    /// End of initialization: check the parameters (an impossible one is an `fmi2Error` naming it) and derive
    /// whatever stepping needs.
    fn exit_initialization(&mut self, ctx: &Context) -> FmiResult;

    /// Bring calculated outputs up to date after inputs changed (direct feed-through). Called lazily, before
    /// values are read.
    fn calculate(&mut self) {}

    /// Advance from `t` to `t + h`, leaving the calculated outputs up to date at `t + h` for the inputs in force
    /// (the layer then reads them without [`Model::calculate`]: a model that works out its outputs anyway while
    /// stepping saves the second evaluation). On `Err` the model must be left as it was at `t` (a `Discard` keeps
    /// the last good state).
    fn do_step(&mut self, ctx: &Context, t: f64, h: f64) -> FmiResult;

    /// The Real inputs the model keeps side by side in one array, in the order of their rows (each declared with
    /// [`Variable::input`]): the hot `fmi2SetReal` writes them here. None by default. (`inputs` and `inputs_mut`
    /// are the same array.)
    fn inputs(&self) -> &[f64] {
        &[]
    }

    fn inputs_mut(&mut self) -> &mut [f64] {
        &mut []
    }

    /// The Real outputs the model keeps side by side in one array, in the order of their rows (each declared with
    /// [`Variable::output`]): the hot `fmi2GetReal` reads them here. None by default.
    fn outputs(&self) -> &[f64] {
        &[]
    }

    /// Where the model refuses to take a step of any size (a precondition on inputs), say why.
    fn check_inputs(&self) -> FmiResult {
        Ok(())
    }

    // The optional capabilities. Each is only called when the model's `Capabilities` declare it; the defaults
    // refuse, so that a model declares and implements a capability together.

    /// Write everything of the model that a copy needs to continue exactly as this one would: every field that
    /// changes after instantiation and that cannot be derived again from the others, reals as they are (FMU state
    /// serialization, `can_serialize_fmu_state`).
    fn save(&self, _out: &mut Writer) -> FmiResult {
        Err(unsupported("serializing the FMU state", Self::INFO.identifier))
    }

    /// Read back, into a model fresh from [`Model::new`], exactly what [`Model::save`] wrote, naming each field as
    /// the variable it holds where it holds one, and derive the rest as the model would have: with `initialized`,
    /// as [`Model::exit_initialization`] derived it from the parameters with `ctx`. The bytes come from outside:
    /// what is read is checked afterwards by [`Model::validate`], so a derivation from impossible values must only
    /// not panic.
    fn load(&mut self, _input: &mut Reader, _ctx: &Context, _initialized: bool) -> FmiResult {
        Err(unsupported("deserializing the FMU state", Self::INFO.identifier))
    }

    /// Check a restored FMU state (deserialized, or handed to `fmi2SetFMUstate`) as a whole, beyond what the
    /// generic layer checks (the instance's fields, and every Real variable with a setter finite, as
    /// `fmi2SetReal` keeps it): whatever is not a variable, and, with `initialized` (`fmi2ExitInitializationMode` succeeded), the
    /// parameters through the same checks that exit makes. A field the model cannot have produced is an
    /// `fmi2Error` naming it ([`super::serialize::refused`]).
    fn validate(&self, _ctx: &Context, _initialized: bool) -> FmiResult {
        Err(unsupported("restoring an FMU state", Self::INFO.identifier))
    }

    /// ∂unknown/∂known at the current point (`fmi2GetDirectionalDerivative`, `provides_directional_derivative`).
    /// The layer has checked that `unknown` is an unknown and `known` a known of the current mode (FMI 2.0,
    /// section 2.1.9), both Real, and that the model structure declares that `unknown` depends on `known`; it
    /// answers 0 itself for the pairs the structure declares independent.
    fn partial_derivative(&self, _ctx: &Context, _unknown: u32, _known: u32) -> FmiResult<f64> {
        Err(unsupported("fmi2GetDirectionalDerivative", Self::INFO.identifier))
    }

    /// The `order`-th time derivative of the Real output `vr` at the current time (`fmi2GetRealOutputDerivatives`),
    /// with 1 ≤ `order` ≤ `max_output_derivative_order` checked by the layer.
    fn output_derivative(&self, _ctx: &Context, _vr: u32, _order: u32) -> FmiResult<f64> {
        Err(unsupported("fmi2GetRealOutputDerivatives", Self::INFO.identifier))
    }

    // Model Exchange. The continuous-time states are the variables the table's derivative rows name, in the order
    // of those rows; the right-hand side is the same function the model's Co-Simulation step integrates.

    /// The number of event indicators (`numberOfEventIndicators`): the zero crossings where the model has a kink
    /// or an event, so that a solver steps onto them instead of across.
    const EVENT_INDICATORS: usize = 0;

    /// The continuous-time states, in the order of the derivative rows. The default reads them through the table.
    fn continuous_states(&self, out: &mut [f64]) {
        for (x, state) in out.iter_mut().zip(state_rows::<Self>()) {
            if let Value::Real { get, .. } = state.value {
                *x = get(self);
            }
        }
    }

    /// Set the continuous-time states, in the order of the derivative rows. The default writes them through the
    /// table's setters; a model whose states have none (calculated outputs) overrides it.
    fn set_continuous_states(&mut self, x: &[f64]) {
        for (&value, state) in x.iter().zip(state_rows::<Self>()) {
            if let Value::Real { set: Some(set), .. } = state.value {
                set(self, value);
            }
        }
    }

    /// The state derivatives at the current time, states and inputs. The default reads the derivative rows.
    fn derivatives(&self, _ctx: &Context, out: &mut [f64]) {
        let rows = Self::VARIABLES.iter().filter(|v| v.derivative_of.is_some());
        for (dx, row) in out.iter_mut().zip(rows) {
            if let Value::Real { get, .. } = row.value {
                *dx = get(self);
            }
        }
    }

    /// The event indicators now ([`Model::EVENT_INDICATORS`] of them): an event where one changes sign.
    fn event_indicators(&self, _ctx: &Context, _out: &mut [f64]) {}

    /// Event Mode at time `ctx.time`: update the discrete states (a time event due now, a zero crossing of an
    /// indicator, a discrete input the master set in Event Mode) and say what changed and when the next time
    /// event is. Called once per `fmi2NewDiscreteStates`; the layer asks again only if the master does.
    fn update_discrete_states(&mut self, _ctx: &Context) -> FmiResult<EventUpdate> {
        Ok(EventUpdate::default())
    }
}

/// The continuous-time states of `M`: the rows its derivative rows name, in the order of the derivative rows.
pub fn state_rows<M: Model>() -> impl Iterator<Item = &'static Variable<M>> {
    let table: &'static [Variable<M>] = M::VARIABLES;
    table.iter().filter_map(move |d| d.derivative_of.and_then(|name| table.iter().find(|v| v.name == name)))
}

/// The number of continuous-time states of `M`.
pub fn number_of_states<M: Model>() -> usize {
    M::VARIABLES.iter().filter(|v| v.derivative_of.is_some()).count()
}

/// The error for a capability this model does not have, with the reason logged.
pub fn unsupported(what: &str, identifier: &str) -> Fault {
    Fault::error(format!("{what} is not supported by {identifier} (its capability flag is false)"))
}

#[cfg(test)]
mod tests {
    use super::InputPolynomial;

    #[test]
    fn a_polynomial_gives_its_value_and_derivatives_at_any_time() {
        // u(t) = 2 + 3τ + 4τ²/2 + 6τ³/6 with τ = t − 1.
        let p = InputPolynomial { vr: 0, from: 1.0, value: 2.0, derivatives: vec![(1, 3.0), (2, 4.0), (3, 6.0)] };
        let tau: f64 = 0.5;
        assert_eq!(p.value_at(1.0), 2.0);
        assert!((p.value_at(1.5) - (2.0 + 3.0 * tau + 2.0 * tau * tau + tau.powi(3))).abs() < 1e-15);
        assert!((p.derivative_at(1.5, 1) - (3.0 + 4.0 * tau + 3.0 * tau * tau)).abs() < 1e-15);
        assert!((p.derivative_at(1.5, 2) - (4.0 + 6.0 * tau)).abs() < 1e-15);
        assert_eq!(p.derivative_at(1.5, 3), 6.0);
        assert_eq!(p.derivative_at(1.5, 4), 0.0);
        assert!(!p.is_constant());
    }

    #[test]
    fn orders_far_beyond_what_matters_neither_overflow_nor_take_long() {
        let p = InputPolynomial { vr: 0, from: 0.0, value: 1.0, derivatives: vec![(1, 1.0), (u32::MAX, 1e300)] };
        assert_eq!(p.value_at(0.5), 1.5);
        assert_eq!(p.value_at(0.0), 1.0);
    }
}
