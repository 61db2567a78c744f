//! One FMU instance: the generic half of every call, whichever standard made it. [`Instance<M>`] enforces the
//! state machine's rules that are the core's (what a failure leads to, which variable may be set when), checks
//! arguments, keeps the time, applies start values and reads and writes the variable table; the model `M` only
//! initializes, steps and evaluates. [`Component`] is its object-safe face, which the fronts' C exports call: one
//! trait per concern, each in its own file of this module.
//!
//! - [`lifecycle`]: what the instance is, and its life from instantiation to termination and reset;
//! - [`call`]: how every call ends (its outcome concluded into a status), and the hot calls' statics;
//! - [`access`]: getting and setting variables, with the hot set and get of a stepping master;
//! - [`stepping`]: the communication step (Co-Simulation) and the input polynomials it follows;
//! - [`events`]: Model Exchange's modes, events, continuous states, derivatives and event indicators;
//! - [`derivatives`]: partial derivatives (directional, adjoint), dependencies and output derivatives;
//! - [`snapshot`]: FMU states: taking, restoring, serializing and checking them.

use super::kept::kept_rows;
use super::logging::{LogCategory, Logger};
use super::model::{unsupported, Context, InputPolynomial, Model};
use super::state::{Interface, Standard, State};
use super::status::{Fault, FmiResult, Status};
use super::variables::{BaseType, Kept, Value, Variable};
use call::StepCall;

pub mod access;
pub mod call;
pub mod derivatives;
pub mod events;
pub mod lifecycle;
pub mod snapshot;
pub mod stepping;

pub use access::Access;
pub use derivatives::{Derivatives, Product};
pub use events::{Events, COMPLETED_INTEGRATOR_STEP_NEEDED, INDICATOR_SHIFT};
pub use lifecycle::Lifecycle;
pub use snapshot::Snapshots;
pub use stepping::Stepping;

/// How far a master's communication point may lie from the instance's time and still be taken as the same
/// point: masters accumulate their clock by float addition, so drift of a few ulps per step is normal.
fn time_tolerance(t: f64) -> f64 {
    1e-9 * t.abs().max(1.0)
}

/// Everything of an instance that an FMU state captures: all but the logger and the resource location.
#[derive(Clone)]
struct Snapshot<M> {
    model: M,
    /// The standard the instance was made through: a state restores only into an instance of the same one.
    standard: Standard,
    /// The interface the instance was made for: a state restores only into an instance of the same one.
    interface: Interface,
    state: State,
    /// Whether `fmi2ExitInitializationMode` succeeded since the instance was made or reset: the model's
    /// parameters are then checked and what derives from them fixed. The state tells it but in `Error`, which
    /// an instance can reach before or after.
    initialized: bool,
    time: f64,
    last_successful_time: f64,
    start_time: f64,
    stop_time: Option<f64>,
    tolerance: Option<f64>,
    dirty: bool,
    /// The inputs the master gave derivatives (`fmi2SetRealInputDerivatives`), at most one entry per input. The
    /// value and the derivatives given at one communication point, in either order, make one polynomial; it
    /// stays in force over the following steps until the master sets that input's value or derivatives at a
    /// later point. The model's own copy of the input follows the polynomial from step to step; `fmi2GetReal`
    /// reads back the polynomial's `value`, which is what the master set.
    input_polynomials: Vec<InputPolynomial>,
    /// FMI 2.0 Model Exchange: the discrete inputs the master changed in Continuous-Time Mode, (value reference,
    /// value), at most one entry per input, which take effect when the next event begins (`fmi2EnterEventMode`);
    /// `fmi2CompletedIntegratorStep` asks for that event. See [`Instance::discrete_in_continuous_time`].
    pending_discrete: Vec<(u32, i32)>,
    /// Model Exchange: bit j is whether event indicator j was ≥ 0 where the integration last (re)started. The
    /// indicators are handed out shifted away from zero to that side by [`INDICATOR_SHIFT`], so that a restart
    /// never sits on a zero (FMI 2.0, 3.2.2: "The FMU must guarantee that at an event restart z_j ≠ 0, for
    /// example, by shifting z_j with a small value"): a hysteresis of 2·[`INDICATOR_SHIFT`] about each zero.
    indicator_sides: u32,
}

/// An FMU instance of model `M`.
pub struct Instance<M: Model> {
    logger: Logger,
    logging_on: bool,
    resource_location: Option<String>,
    /// FMI 3.0 Co-Simulation with `eventModeUsed`: initialization ends in Event Mode, and a step that changes a
    /// discrete variable asks the master for Event Mode (`eventHandlingNeeded`).
    event_mode_used: bool,
    /// The hot step's front ([`Stepping::step_or`]): its function's name and its full path, which the front that
    /// made the instance gave it ([`Lifecycle::use_step_call`]).
    step_call: Option<&'static StepCall>,
    /// The GUID (FMI 2.0) or instantiation token (FMI 3.0) of the model, by standard: serialized states carry the
    /// one of the standard the instance was made through, and a state of the other is named as such.
    key_of: fn(Standard) -> &'static str,
    now: Snapshot<M>,
    /// Per state (indexed by [`state_index`]), the model's inputs ([`Model::inputs`]) the hot set call may set then,
    /// bit k for the input at index k: what `Variable::check_settable` answers, worked out once at instantiation
    /// so that the usual set call checks a value with one bit test (the rule stays the variable's own; see
    /// `set_real`).
    settable_inputs: [u64; STATES],
    /// The Real rows' getters by value reference (`None` for the rows of other types), copied out of the table at
    /// instantiation: the hot get call indexes these rather than match each row's `Value`.
    real_getters: Box<[Option<RealGetter<M>>]>,
}

/// The getter of a Real row of the table.
type RealGetter<M> = fn(&M) -> f64;

/// The calls of an instance, whatever its model: what the fronts' C exports see, one trait per concern.
pub trait Component: Lifecycle + Access + Stepping + Events + Derivatives + Snapshots {}

impl<T: Lifecycle + Access + Stepping + Events + Derivatives + Snapshots> Component for T {}

/// The number of [`State`]s, for per-state tables.
const STATES: usize = 9;

/// The position of `state` in per-state tables.
#[inline]
fn state_index(state: State) -> usize {
    (state as u32).trailing_zeros() as usize
}

impl<M: Model> Instance<M> {
    /// Where the rows of the model's inputs and outputs are ([`kept_rows`]).
    const INPUTS: (u32, u32) = kept_rows::<M>(Kept::Inputs);

    const OUTPUTS: (u32, u32) = kept_rows::<M>(Kept::Outputs);

    /// The sides of the event indicators are bits of a u32 (`Snapshot::indicator_sides`): the build fails for a
    /// model with more.
    const FEW_INDICATORS: () = assert!(M::EVENT_INDICATORS <= 32, "at most 32 event indicators");

    /// `key_of` gives the model's GUID (FMI 2.0) or instantiation token (FMI 3.0), which the registry works out
    /// once; serialized states carry the one of `standard`.
    pub fn new(
        standard: Standard,
        interface: Interface,
        logger: Logger,
        logging_on: bool,
        resource_location: Option<String>,
        key_of: fn(Standard) -> &'static str,
    ) -> Self {
        let () = Self::FEW_INDICATORS;
        Instance {
            logger,
            logging_on,
            resource_location,
            event_mode_used: false,
            step_call: None,
            key_of,
            now: Self::fresh(standard, interface),
            settable_inputs: Self::settable_inputs(),
            real_getters: M::VARIABLES.iter().map(|v| if let Value::Real { get, .. } = v.value { Some(get) } else { None }).collect(),
        }
    }

    /// See [`Instance::settable_inputs`].
    fn settable_inputs() -> [u64; STATES] {
        let (first, count) = Self::INPUTS;
        let mut masks = [0; STATES];
        for state in State::RESTORABLE.into_iter().chain([State::Fatal]) {
            for (k, var) in M::VARIABLES.iter().skip(first as usize).take(count as usize).enumerate() {
                if var.settable_in(state, M::VARIABLES) {
                    masks[state_index(state)] |= 1 << k;
                }
            }
        }
        masks
    }

    /// The instance as `fmi2Instantiate` leaves it, and `fmi2Reset` again.
    fn fresh(standard: Standard, interface: Interface) -> Snapshot<M> {
        Snapshot {
            model: Self::model_with_start_values(),
            standard,
            interface,
            state: State::Instantiated,
            initialized: false,
            time: 0.0,
            last_successful_time: 0.0,
            start_time: 0.0,
            stop_time: None,
            tolerance: None,
            dirty: true,
            input_polynomials: Vec::new(),
            pending_discrete: Vec::new(),
            indicator_sides: 0,
        }
    }

    fn model_with_start_values() -> M {
        let mut model = M::new();
        for var in M::VARIABLES {
            match var.value {
                Value::Real { start: Some(s), set: Some(set), .. } => set(&mut model, s),
                Value::Integer { start: Some(s), set: Some(set), .. }
                | Value::Enumeration { start: Some(s), set: Some(set), .. } => set(&mut model, s),
                Value::Boolean { start: Some(s), set: Some(set), .. } => set(&mut model, s),
                _ => {}
            }
        }
        model
    }

    /// The model, as the instance holds it (read-only: tests and benchmarks look at it).
    pub fn model(&self) -> &M {
        &self.now.model
    }

    pub fn time(&self) -> f64 {
        self.now.time
    }

    fn context(&self) -> Context<'_> {
        self.now.context(&self.logger)
    }

    /// Refuse a call whose capability the model does not declare.
    fn require(declared: bool, what: &str) -> FmiResult {
        if declared {
            Ok(())
        } else {
            Err(unsupported(what, M::INFO.identifier))
        }
    }

    /// Log a call and its arguments in the `logCalls` category; the text is only made when someone listens.
    /// The core names its operations as FMI 2.0's functions without their prefix: an FMI 2.0 instance traces its
    /// calls by those names, an FMI 3.0 instance says which operation of the core its call came to instead (its
    /// own function is named in the messages of a failure).
    #[inline(always)]
    fn trace(&self, call: impl FnOnce() -> String) {
        if self.logger.is_enabled(LogCategory::Calls) {
            self.log_call(call);
        }
    }

    /// Out of line, so that the hot calls do not carry the formatting when no one listens.
    #[cold]
    #[inline(never)]
    fn log_call(&self, call: impl FnOnce() -> String) {
        let call = call();
        match self.now.standard {
            Standard::Fmi2 => self.logger.log(Status::Ok, LogCategory::Calls, &format!("fmi2{call}")),
            Standard::Fmi3 => self.logger.log(Status::Ok, LogCategory::Calls, &format!("core operation {call}")),
        }
    }

    /// The row of value reference `vr`, which must be of type `expected`. Inlined for the hot path of every get
    /// and set; the messages are made out of line, only when the reference is wrong.
    #[inline]
    fn variable(&self, vr: u32, expected: BaseType) -> FmiResult<&'static Variable<M>> {
        Self::variable_of(vr, expected, self.now.standard)
    }

    /// The variable `vr` of the table, which must be of type `expected`; `standard` numbers the value references.
    fn variable_of(vr: u32, expected: BaseType, standard: Standard) -> FmiResult<&'static Variable<M>> {
        let table: &'static [Variable<M>] = M::VARIABLES;
        match table.get(vr as usize) {
            Some(var) if var.base_type() == expected => Ok(var),
            _ => Err(Self::wrong_reference(vr, expected, standard)),
        }
    }

    /// The last value reference of the model as `standard` numbers them: FMI 3.0 puts the independent variable
    /// and one Float64 per event indicator after the table's rows (see `fmi3::description`).
    pub(crate) fn last_value_reference(standard: Standard) -> usize {
        let rows = M::VARIABLES.len();
        match standard {
            Standard::Fmi2 => rows.saturating_sub(1),
            Standard::Fmi3 => rows + M::EVENT_INDICATORS,
        }
    }

    #[cold]
    #[inline(never)]
    fn wrong_reference(vr: u32, expected: BaseType, standard: Standard) -> Fault {
        let table: &'static [Variable<M>] = M::VARIABLES;
        let Some(var) = table.get(vr as usize) else {
            let last = Self::last_value_reference(standard);
            if (vr as usize) <= last {
                return Fault::error(format!(
                    "value reference {vr} is the independent variable or an event indicator of {} (a Float64), not {} {}",
                    M::INFO.identifier,
                    if expected == BaseType::Integer { "an" } else { "a" },
                    expected.name()
                ));
            }
            return Fault::error(format!(
                "unknown value reference {vr} ({} has value references 0 to {last})",
                M::INFO.identifier
            ));
        };
        Fault::error(format!(
            "value reference {vr} is the {} variable '{}', not {} {}",
            var.base_type().name(),
            var.name,
            if expected == BaseType::Integer { "an" } else { "a" },
            expected.name()
        ))
    }

    /// The values an Integer or enumeration variable can take.
    fn integer_range(var: &Variable<M>) -> std::ops::RangeInclusive<i32> {
        match var.value {
            Value::Integer { min, max, .. } => min.unwrap_or(i32::MIN)..=max.unwrap_or(i32::MAX),
            Value::Enumeration { type_name, .. } => {
                let n = M::INFO.types.iter().find(|t| t.name == type_name).map_or(0, |t| t.items.len());
                1..=n as i32
            }
            _ => i32::MIN..=i32::MAX,
        }
    }

    fn check_lengths(vr: &[u32], n: usize) -> FmiResult {
        if vr.len() == n {
            Ok(())
        } else {
            Err(Fault::error(format!("{} value references but {n} values", vr.len())))
        }
    }

    #[inline(always)]
    fn refresh(&mut self) {
        if self.now.dirty {
            self.recalculate();
        }
    }

    /// The outputs brought up to date after inputs changed. Out of line: after a step they are.
    #[inline(never)]
    fn recalculate(&mut self) {
        self.now.model.calculate();
        self.now.dirty = false;
    }

    /// Whether the master may set `var` now: the variable's own rule, and in FMI 3.0's Event Mode of Model
    /// Exchange the continuous-time states the model does not reset (FMI 3.0, 2.3.5: fmi3Set{VariableType} "can
    /// be called for variables with causality = input, causality = parameter and variability = tunable, and
    /// continuous-time states with reinit = false").
    fn check_settable(&self, var: &Variable<M>) -> FmiResult {
        let fmi3_event_mode = self.now.standard == Standard::Fmi3
            && self.now.interface == Interface::ModelExchange
            && self.now.state == State::EventMode;
        if fmi3_event_mode && var.is_state(M::VARIABLES) {
            return if var.reinit {
                Err(Fault::error(format!(
                    "'{}' is a continuous-time state with reinit = true (the FMU resets it at events): FMI 3.0 lets a \
                     master set only the states with reinit = false in Event Mode",
                    var.name
                )))
            } else {
                Ok(())
            };
        }
        var.check_settable(self.now.state, self.now.standard, M::VARIABLES).map_err(Fault::error)
    }
}
