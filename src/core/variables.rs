//! The variable table: each FMU declares its variables once, as rows of [`Variable`]. The value reference of a
//! variable is its row's position. Accessors, start values and the model description all come from the table.

use super::state::{Standard, State};

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Causality {
    Parameter,
    CalculatedParameter,
    Input,
    Output,
    Local,
}

impl Causality {
    pub fn name(self) -> &'static str {
        match self {
            Causality::Parameter => "parameter",
            Causality::CalculatedParameter => "calculatedParameter",
            Causality::Input => "input",
            Causality::Output => "output",
            Causality::Local => "local",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variability {
    Constant,
    Fixed,
    Tunable,
    Discrete,
    Continuous,
}

impl Variability {
    pub fn name(self) -> &'static str {
        match self {
            Variability::Constant => "constant",
            Variability::Fixed => "fixed",
            Variability::Tunable => "tunable",
            Variability::Discrete => "discrete",
            Variability::Continuous => "continuous",
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Initial {
    Exact,
    Approx,
    Calculated,
}

impl Initial {
    pub fn name(self) -> &'static str {
        match self {
            Initial::Exact => "exact",
            Initial::Approx => "approx",
            Initial::Calculated => "calculated",
        }
    }
}

/// The type of a variable with its type-specific attributes and its accessors into the model `M`.
/// A variable without a setter is never written by the master (calculated parameters, calculated outputs).
pub enum Value<M> {
    Real {
        unit: Option<&'static str>,
        start: Option<f64>,
        min: Option<f64>,
        max: Option<f64>,
        get: fn(&M) -> f64,
        set: Option<fn(&mut M, f64)>,
    },
    Integer {
        start: Option<i32>,
        min: Option<i32>,
        max: Option<i32>,
        get: fn(&M) -> i32,
        set: Option<fn(&mut M, i32)>,
    },
    /// An enumeration (an `Integer` at the C interface) of the named type of [`super::model::ModelInfo::types`].
    Enumeration {
        type_name: &'static str,
        start: Option<i32>,
        get: fn(&M) -> i32,
        set: Option<fn(&mut M, i32)>,
    },
    Boolean {
        start: Option<bool>,
        get: fn(&M) -> bool,
        set: Option<fn(&mut M, bool)>,
    },
}

/// The C-level type a value reference is accessed with.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BaseType {
    Real,
    Integer,
    Boolean,
    String,
}

impl BaseType {
    pub fn name(self) -> &'static str {
        match self {
            BaseType::Real => "Real",
            BaseType::Integer => "Integer",
            BaseType::Boolean => "Boolean",
            BaseType::String => "String",
        }
    }
}

/// One row of a model's variable table.
pub struct Variable<M> {
    pub name: &'static str,
    pub description: &'static str,
    pub causality: Causality,
    pub variability: Variability,
    /// `None` where the standard forbids the attribute (inputs).
    pub initial: Option<Initial>,
    pub value: Value<M>,
    /// For outputs and state derivatives: the knowns at a communication point (inputs and continuous-time
    /// states) this unknown depends on, by name. `None` means "all of them" (the attribute is left out of the
    /// description); an empty list means "none".
    pub depends_on: Option<&'static [&'static str]>,
    /// For the unknowns of Initialization Mode: the knowns there (inputs and variables with `initial = exact`)
    /// this one depends on, by name; `None` means all of them.
    pub initial_depends_on: Option<&'static [&'static str]>,
    /// For a state derivative: the name of the continuous-time state it is the derivative of (the description's
    /// `derivative` attribute; every such variable is listed under `<Derivatives>`).
    pub derivative_of: Option<&'static str>,
    /// For a Real variable the model keeps in one of its arrays ([`Variable::input`], [`Variable::output`]):
    /// which, and its index there.
    pub kept_in: Option<(Kept, usize)>,
    /// For a continuous-time state: whether the model may reset it at an event (the description's `reinit`;
    /// FMI 2.0, 2.2.7: "If false, state will not be reinitialized at an event by the FMU"). In FMI 3.0 a master
    /// may set a state with `reinit = false` in Event Mode, not one the model resets itself.
    pub reinit: bool,
}

impl<M> Variable<M> {
    const fn new(name: &'static str, description: &'static str, causality: Causality, value: Value<M>) -> Self {
        let (variability, initial) = match causality {
            Causality::Parameter => (Variability::Fixed, Some(Initial::Exact)),
            Causality::CalculatedParameter => (Variability::Fixed, Some(Initial::Calculated)),
            Causality::Input => (Variability::Continuous, None),
            Causality::Output | Causality::Local => (Variability::Continuous, Some(Initial::Calculated)),
        };
        Variable {
            name,
            description,
            causality,
            variability,
            initial,
            value,
            depends_on: None,
            initial_depends_on: None,
            derivative_of: None,
            kept_in: None,
            reinit: false,
        }
    }

    /// A Real variable; the causality picks the standard's default variability and initial.
    pub const fn real(name: &'static str, description: &'static str, causality: Causality, get: fn(&M) -> f64) -> Self {
        let value = Value::Real { unit: None, start: None, min: None, max: None, get, set: None };
        Self::new(name, description, causality, value)
    }

    /// Integers, enumerations and booleans that change in time are discrete. FMI 2.0, 2.2.7: "Only a variable of
    /// type = "Real" can be "continuous"". Parameters keep their fixed variability.
    const fn discrete(mut self) -> Self {
        if matches!(self.variability, Variability::Continuous) {
            self.variability = Variability::Discrete;
        }
        self
    }

    pub const fn integer(name: &'static str, description: &'static str, causality: Causality, get: fn(&M) -> i32) -> Self {
        let value = Value::Integer { start: None, min: None, max: None, get, set: None };
        Self::new(name, description, causality, value).discrete()
    }

    pub const fn enumeration(
        name: &'static str,
        description: &'static str,
        causality: Causality,
        type_name: &'static str,
        get: fn(&M) -> i32,
    ) -> Self {
        Self::new(name, description, causality, Value::Enumeration { type_name, start: None, get, set: None }).discrete()
    }

    pub const fn boolean(name: &'static str, description: &'static str, causality: Causality, get: fn(&M) -> bool) -> Self {
        Self::new(name, description, causality, Value::Boolean { start: None, get, set: None }).discrete()
    }

    pub const fn variability(mut self, variability: Variability) -> Self {
        self.variability = variability;
        self
    }

    pub const fn initial(mut self, initial: Initial) -> Self {
        self.initial = Some(initial);
        self
    }

    pub const fn depends_on(mut self, inputs: &'static [&'static str]) -> Self {
        self.depends_on = Some(inputs);
        self
    }

    pub const fn initial_depends_on(mut self, knowns: &'static [&'static str]) -> Self {
        self.initial_depends_on = Some(knowns);
        self
    }

    /// Declare this (Real, calculated) variable the time derivative of the state `state`.
    pub const fn derivative_of(mut self, state: &'static str) -> Self {
        self.derivative_of = Some(state);
        self
    }

    /// Declare this continuous-time state one the model resets at an event (`reinit = true`).
    pub const fn reinit(mut self) -> Self {
        self.reinit = true;
        self
    }

    pub const fn unit(mut self, unit: &'static str) -> Self {
        if let Value::Real { unit: u, .. } = &mut self.value {
            *u = Some(unit);
        }
        self
    }

    pub const fn min(mut self, min: f64) -> Self {
        if let Value::Real { min: m, .. } = &mut self.value {
            *m = Some(min);
        }
        self
    }

    pub const fn max(mut self, max: f64) -> Self {
        if let Value::Real { max: m, .. } = &mut self.value {
            *m = Some(max);
        }
        self
    }

    pub const fn int_range(mut self, min: i32, max: i32) -> Self {
        if let Value::Integer { min: lo, max: hi, .. } = &mut self.value {
            *lo = Some(min);
            *hi = Some(max);
        }
        self
    }

    /// A Real start value with its setter.
    pub const fn start_real(mut self, start: f64, set: fn(&mut M, f64)) -> Self {
        if let Value::Real { start: s, set: w, .. } = &mut self.value {
            *s = Some(start);
            *w = Some(set);
        }
        self
    }

    /// An Integer or Enumeration start value with its setter.
    pub const fn start_int(mut self, start: i32, set: fn(&mut M, i32)) -> Self {
        match &mut self.value {
            Value::Integer { start: s, set: w, .. } | Value::Enumeration { start: s, set: w, .. } => {
                *s = Some(start);
                *w = Some(set);
            }
            _ => {}
        }
        self
    }

    pub const fn start_bool(mut self, start: bool, set: fn(&mut M, bool)) -> Self {
        if let Value::Boolean { start: s, set: w, .. } = &mut self.value {
            *s = Some(start);
            *w = Some(set);
        }
        self
    }

    /// Whether the dependency list `deps` (one of the two above) lets this variable depend on `known`.
    pub fn may_depend_on(deps: Option<&[&str]>, known: &str) -> bool {
        deps.is_none_or(|names| names.contains(&known))
    }

    pub fn base_type(&self) -> BaseType {
        match self.value {
            Value::Real { .. } => BaseType::Real,
            Value::Integer { .. } | Value::Enumeration { .. } => BaseType::Integer,
            Value::Boolean { .. } => BaseType::Boolean,
        }
    }

    pub fn has_start(&self) -> bool {
        match self.value {
            Value::Real { start, .. } => start.is_some(),
            Value::Integer { start, .. } | Value::Enumeration { start, .. } => start.is_some(),
            Value::Boolean { start, .. } => start.is_some(),
        }
    }

    /// Whether the standard lets a master set this variable in `state` (FMI 2.0, section 4.2.4 and the table of
    /// section 2.2.7): `Err` says why not.
    #[inline]
    pub fn check_settable(&self, state: State, standard: Standard, table: &[Variable<M>]) -> Result<(), String> {
        if self.settable_in(state, table) {
            Ok(())
        } else {
            Err(self.not_settable(state, standard))
        }
    }

    #[inline]
    pub(crate) fn settable_in(&self, state: State, table: &[Variable<M>]) -> bool {
        let writable_now = match state {
            State::Instantiated => {
                self.variability != Variability::Constant
                    && (self.causality == Causality::Input
                        || matches!(self.initial, Some(Initial::Exact) | Some(Initial::Approx)))
            }
            State::InitializationMode => {
                self.variability != Variability::Constant
                    && (self.causality == Causality::Input || self.initial == Some(Initial::Exact))
            }
            // Co-Simulation between steps, and Model Exchange's Event Mode (condition 4 of its table).
            State::StepComplete | State::EventMode => {
                self.causality == Causality::Input
                    || (self.causality == Causality::Parameter && self.variability == Variability::Tunable)
            }
            // Model Exchange's Continuous-Time Mode (condition 5): continuous-time inputs and states.
            State::ContinuousTimeMode => {
                (self.causality == Causality::Input && self.variability == Variability::Continuous)
                    || self.is_state(table)
            }
            _ => false,
        };
        writable_now && self.has_start()
    }

    #[cold]
    #[inline(never)]
    fn not_settable(&self, state: State, standard: Standard) -> String {
        format!(
            "variable '{}' (causality {}, variability {}) cannot be set in {}",
            self.name,
            self.causality.name(),
            self.variability.name(),
            match standard {
                Standard::Fmi2 => format!("state {}", state.name()),
                Standard::Fmi3 => state.name_in(standard).to_string(),
            }
        )
    }
}

/// The roles a variable plays in the model structure (FMI 2.0, section 2.2.8), which `fmi2GetDirectionalDerivative`
/// and the description's `<ModelStructure>` both follow.
impl<M> Variable<M> {
    /// A continuous-time state: some variable of `table` is declared its derivative.
    pub fn is_state(&self, table: &[Variable<M>]) -> bool {
        table.iter().any(|v| v.derivative_of == Some(self.name))
    }

    fn is_calculated(&self) -> bool {
        matches!(self.initial, Some(Initial::Approx) | Some(Initial::Calculated))
    }

    /// Listed under `<InitialUnknowns>`: outputs, states and state derivatives with `initial` approx or
    /// calculated, and every calculated parameter.
    pub fn is_initial_unknown(&self, table: &[Variable<M>]) -> bool {
        self.causality == Causality::CalculatedParameter
            || (self.is_calculated()
                && (self.causality == Causality::Output || self.derivative_of.is_some() || self.is_state(table)))
    }

    /// An unknown at a communication point: an output or a state derivative.
    pub fn is_step_unknown(&self) -> bool {
        self.causality == Causality::Output || self.derivative_of.is_some()
    }

    /// A known in Initialization Mode: an input or a variable with `initial = exact`.
    pub fn is_initial_known(&self) -> bool {
        self.causality == Causality::Input || self.initial == Some(Initial::Exact)
    }

    /// A known at a communication point: an input or a continuous-time state.
    pub fn is_step_known(&self, table: &[Variable<M>]) -> bool {
        self.causality == Causality::Input || self.is_state(table)
    }

    /// A known in Initialization Mode (`initial`) or else at a communication point.
    pub fn is_known(&self, table: &[Variable<M>], initial: bool) -> bool {
        if initial { self.is_initial_known() } else { self.is_step_known(table) }
    }
}

/// The arrays a model may keep Real variables in, side by side in the order of their rows, so that the hot
/// calls reach them without a call through the table per value.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kept {
    /// [`Model::inputs`](crate::core::Model::inputs): the hot set call writes them there in one pass.
    Inputs,
    /// [`Model::outputs`](crate::core::Model::outputs): the hot get call reads them there in one pass.
    Outputs,
}

/// The value reference of the variable `name` in `table`, for constants: `const TORQUE: u32 =
/// value_reference(Plant::VARIABLES, "torque")` fails the build if the table has no such variable.
pub const fn value_reference<M>(table: &[Variable<M>], name: &str) -> u32 {
    let mut i = 0;
    while i < table.len() {
        if same(table[i].name.as_bytes(), name.as_bytes()) {
            return i as u32;
        }
        i += 1;
    }
    panic!("no variable of that name in the table");
}

/// [`value_reference`] of each of `names`.
pub const fn value_references<M, const N: usize>(table: &[Variable<M>], names: [&str; N]) -> [u32; N] {
    let mut vrs = [0; N];
    let mut i = 0;
    while i < N {
        vrs[i] = value_reference(table, names[i]);
        i += 1;
    }
    vrs
}

const fn same(a: &[u8], b: &[u8]) -> bool {
    if a.len() != b.len() {
        return false;
    }
    let mut i = 0;
    while i < a.len() {
        if a[i] != b[i] {
            return false;
        }
        i += 1;
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_reals_change_continuously_and_parameters_stay_fixed() {
        // FMI 2.0, 2.2.7: "Only a variable of type = "Real" can be "continuous"".
        let get = |_: &()| 0;
        let enumeration = Variable::<()>::enumeration("e", "", Causality::Output, "T", get);
        let integer = Variable::<()>::integer("i", "", Causality::Local, get);
        let boolean = Variable::<()>::boolean("b", "", Causality::Input, |_: &()| false);
        for v in [&enumeration, &integer, &boolean] {
            assert_eq!(v.variability, Variability::Discrete, "{}", v.name);
        }
        let parameter = Variable::<()>::integer("p", "", Causality::Parameter, get);
        assert_eq!(parameter.variability, Variability::Fixed);
        let real = Variable::<()>::real("r", "", Causality::Output, |_: &()| 0.0);
        assert_eq!(real.variability, Variability::Continuous);
    }
}
