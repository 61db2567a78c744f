//! Partial derivatives of the unknowns by the knowns (directional and adjoint products, checked against the
//! model structure of the current mode), the dependencies the model structure declares, and the outputs'
//! derivatives by time.

use super::super::model::Model;
use super::super::state::State;
use super::super::status::{Fault, FmiResult};
use super::super::variables::{BaseType, Causality, Variability, Variable};
use super::Instance;

/// Which product of the partial derivatives of the unknowns by the knowns a call asks for.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Product {
    /// `sensitivity` = J·`seed`: one seed per known, one answer per unknown (`fmi2GetDirectionalDerivative`,
    /// `fmi3GetDirectionalDerivative`).
    Directional,
    /// `sensitivity` = Jᵀ·`seed`: one seed per unknown, one answer per known (`fmi3GetAdjointDerivative`).
    Adjoint,
}

/// Derivatives and dependencies.
pub trait Derivatives {
    /// The `product` of the partial derivatives of `unknowns` by `knowns` with `seed`, into `sensitivity`.
    fn partial_derivatives(&mut self, product: Product, unknowns: &[u32], knowns: &[u32], seed: &[f64], sensitivity: &mut [f64]) -> FmiResult;
    /// What the model structure declares of the row `vr` at a communication point (or, with `initial`, in
    /// Initialization Mode): the knowns an unknown depends on, as value references in the order of the table
    /// (`fmi3GetVariableDependencies`); none for a known, a parameter or a constant, which depend on no known;
    /// `None` for a local that is no unknown then, or no row.
    fn dependencies(&self, vr: u32, initial: bool) -> Option<Vec<u32>>;
    /// Every known at a communication point (or, with `initial`, in Initialization Mode), as value references in
    /// the order of the table: what an unknown declared without dependencies may depend on.
    fn knowns(&self, initial: bool) -> Vec<u32>;
    /// The derivatives by time of outputs, of the orders `order` (1 up to the model's maximum).
    fn get_real_output_derivatives(&mut self, vr: &[u32], order: &[i32], values: &mut [f64]) -> FmiResult;
}

impl<M: Model> Instance<M> {
    /// Where the instance is, for the messages on the unknowns and knowns of a partial derivative: Initialization
    /// Mode, Model Exchange's Event or Continuous-Time Mode (both standards' names), or a communication point.
    pub(super) fn mode_name(&self) -> &'static str {
        match self.now.state {
            State::InitializationMode => "in Initialization Mode",
            State::EventMode => "in Event Mode",
            State::ContinuousTimeMode => "in Continuous-Time Mode",
            _ => "at a communication point",
        }
    }

    /// The rows of the unknowns and the knowns of a directional or adjoint derivative, each checked to be one of
    /// the current mode (FMI 2.0, section 2.1.9; FMI 3.0, section 2.2.11): Initialization Mode, or a
    /// communication point / Event or Continuous-Time Mode.
    #[allow(clippy::type_complexity)]
    pub(super) fn jacobian_rows(
        &self,
        unknowns: &[u32],
        knowns: &[u32],
    ) -> FmiResult<(Vec<&'static Variable<M>>, Vec<&'static Variable<M>>)> {
        let table = M::VARIABLES;
        let initializing = self.now.state == State::InitializationMode;
        let mode = self.mode_name();
        let mut unknown_vars = Vec::with_capacity(unknowns.len());
        for &u in unknowns {
            let var = self.variable(u, BaseType::Real)?;
            let is_unknown = if initializing { var.is_initial_unknown(table) } else { var.is_step_unknown() };
            if !is_unknown {
                return Err(Fault::error(format!(
                    "'{}' (value reference {u}) is not an unknown {mode}: the unknowns are {}",
                    var.name,
                    if initializing { "the <InitialUnknowns>" } else { "the outputs and the state derivatives" }
                )));
            }
            unknown_vars.push(var);
        }
        let mut known_vars = Vec::with_capacity(knowns.len());
        for &k in knowns {
            let var = self.variable(k, BaseType::Real)?;
            let is_known = var.is_known(table, initializing);
            if !is_known {
                return Err(Fault::error(format!(
                    "'{}' (value reference {k}) is not a known {mode}: the knowns are {}",
                    var.name,
                    if initializing {
                        "the inputs and the variables with initial = exact"
                    } else {
                        "the inputs and the continuous-time states"
                    }
                )));
            }
            known_vars.push(var);
        }
        Ok((unknown_vars, known_vars))
    }

    /// The directional derivative (`sensitivity` = J·`seed`, one seed per known) or, `adjoint`, its transpose
    /// (`sensitivity` = Jᵀ·`seed`, one seed per unknown), through the same partial derivatives and checks; `call`
    /// names the function in the messages.
    pub(super) fn jacobian_product(
        &mut self,
        call: &str,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
        adjoint: bool,
    ) -> FmiResult {
        Self::require(M::INFO.capabilities.provides_directional_derivative, call)?;
        let (seeded, answered) = if adjoint { (unknowns, knowns) } else { (knowns, unknowns) };
        Self::check_lengths(seeded, seed.len())?;
        Self::check_lengths(answered, sensitivity.len())?;
        let (unknown_vars, known_vars) = self.jacobian_rows(unknowns, knowns)?;
        let seeded_vars = if adjoint { &unknown_vars } else { &known_vars };
        if let Some((d, var)) = seed.iter().zip(seeded_vars).find(|(d, _)| !d.is_finite()) {
            return Err(Fault::error(format!("the seed of '{}' is {d}, not a finite number", var.name)));
        }
        let jacobian = self.jacobian(unknowns, knowns, &unknown_vars, &known_vars)?;
        let partial = |u: usize, k: usize| jacobian[u * knowns.len() + k];
        for (i, out) in sensitivity.iter_mut().enumerate() {
            *out = seed.iter().enumerate().fold(0.0, |sum, (j, d)| {
                sum + if adjoint { d * partial(j, i) } else { partial(i, j) * d }
            });
        }
        Ok(())
    }

    /// The partial derivatives of `unknowns` by `knowns`, row by row (0 where the model structure says an unknown
    /// does not depend on a known, in Initialization Mode by its initial dependencies): what the directional
    /// derivative multiplies by its seed and the adjoint derivative by its transposed one.
    pub(super) fn jacobian(
        &mut self,
        unknowns: &[u32],
        knowns: &[u32],
        unknown_vars: &[&'static Variable<M>],
        known_vars: &[&'static Variable<M>],
    ) -> FmiResult<Vec<f64>> {
        let initializing = self.now.state == State::InitializationMode;
        self.refresh();
        let ctx = self.context();
        let mut jacobian = Vec::with_capacity(unknowns.len() * knowns.len());
        for (&u, var) in unknowns.iter().zip(unknown_vars) {
            let deps = if initializing { var.initial_depends_on } else { var.depends_on };
            for (&k, known) in knowns.iter().zip(known_vars) {
                let depends = Variable::<M>::may_depend_on(deps, known.name);
                jacobian.push(if depends { self.now.model.partial_derivative(&ctx, u, k)? } else { 0.0 });
            }
        }
        Ok(jacobian)
    }
}

impl<M: Model> Derivatives for Instance<M> {
    fn dependencies(&self, vr: u32, initial: bool) -> Option<Vec<u32>> {
        let table = M::VARIABLES;
        let var = table.get(vr as usize)?;
        let (is_unknown, deps) = if initial {
            (var.is_initial_unknown(table), var.initial_depends_on)
        } else {
            (var.is_step_unknown(), var.depends_on)
        };
        if !is_unknown {
            let known = var.is_known(table, initial);
            // A parameter, a calculated parameter past initialization (where it is no unknown) and a constant are
            // fixed: they depend on no known.
            let fixed = matches!(var.causality, Causality::Parameter | Causality::CalculatedParameter)
                || var.variability == Variability::Constant;
            return (known || fixed).then(Vec::new);
        }
        let rows = table.iter().enumerate().filter(|(_, v)| v.is_known(table, initial) && Variable::<M>::may_depend_on(deps, v.name));
        Some(rows.map(|(r, _)| r as u32).collect())
    }

    fn knowns(&self, initial: bool) -> Vec<u32> {
        let table = M::VARIABLES;
        table.iter().enumerate().filter(|(_, v)| v.is_known(table, initial)).map(|(r, _)| r as u32).collect()
    }

    fn partial_derivatives(
        &mut self,
        product: Product,
        unknowns: &[u32],
        knowns: &[u32],
        seed: &[f64],
        sensitivity: &mut [f64],
    ) -> FmiResult {
        // The name a model without the capability is refused under.
        let (call, adjoint) = match product {
            Product::Directional => ("fmi2GetDirectionalDerivative", false),
            Product::Adjoint => ("fmi3GetAdjointDerivative", true),
        };
        self.jacobian_product(call, unknowns, knowns, seed, sensitivity, adjoint)
    }

    fn get_real_output_derivatives(&mut self, vr: &[u32], order: &[i32], values: &mut [f64]) -> FmiResult {
        let max = M::INFO.capabilities.max_output_derivative_order;
        Self::require(max > 0, "output derivatives (fmi2GetRealOutputDerivatives)")?;
        Self::check_lengths(vr, order.len())?;
        Self::check_lengths(vr, values.len())?;
        for (&r, &o) in vr.iter().zip(order) {
            let var = self.variable(r, BaseType::Real)?;
            if var.causality != Causality::Output {
                return Err(Fault::error(format!("'{}' (value reference {r}) is not an output", var.name)));
            }
            if !(1..=max as i32).contains(&o) {
                return Err(Fault::error(format!(
                    "order {o} for '{}': the orders are 1 to maxOutputDerivativeOrder = {max}",
                    var.name
                )));
            }
        }
        self.refresh();
        let ctx = self.context();
        for ((&r, &o), out) in vr.iter().zip(order).zip(values.iter_mut()) {
            *out = self.now.model.output_derivative(&ctx, r, o as u32)?;
        }
        Ok(())
    }
}
