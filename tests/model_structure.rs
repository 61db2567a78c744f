//! The model structure tells the truth, in every mode, for every FMU: each dependency the description declares
//! is answered by `fmi2GetDirectionalDerivative` with the derivative that central differences of the FMU's own
//! values give, and each Real known it does not declare is answered with 0, which central differences confirm.
//! The knowns of each mode are read from the parsed description by the rules of FMI 2.0, section 2.2.8
//! (Initialization Mode: inputs and variables with initial = "exact", which includes the parameters; at a
//! communication point: inputs and continuous-time states), not from the generator's table.

mod common;

use common::*;
use fmi::fmi2::schema::{Causality, Fmi2ModelDescription, Fmi2VariableDependency, Initial, ScalarVariableElement};
use segway_fmu::fmi2::exports::*;
use segway_fmu::core::State;

/// What the description says about one mode: (unknown, the knowns it depends on) and the knowns, as 0-based
/// indices of the model variables.
struct Mode {
    unknowns: Vec<(usize, Vec<usize>)>,
    knowns: Vec<usize>,
}

fn unknowns(list: &[Fmi2VariableDependency]) -> Vec<(usize, Vec<usize>)> {
    list.iter().map(|u| (u.index as usize - 1, u.dependencies.iter().map(|&d| d as usize - 1).collect())).collect()
}

fn initialization_mode(md: &Fmi2ModelDescription) -> Mode {
    let knowns = md.model_variables.variables.iter().enumerate().filter(|(_, v)| {
        // A parameter's initial defaults to "exact" (section 2.2.7).
        let initial = v.initial.clone().or((v.causality == Causality::Parameter).then_some(Initial::Exact));
        v.causality == Causality::Input || initial == Some(Initial::Exact)
    });
    Mode { unknowns: unknowns(&md.model_structure.initial_unknowns.unknowns), knowns: knowns.map(|(i, _)| i).collect() }
}

fn communication_point(md: &Fmi2ModelDescription) -> Mode {
    let variables = &md.model_variables.variables;
    let states: Vec<usize> = variables
        .iter()
        .filter_map(|v| match &v.elem {
            ScalarVariableElement::Real(r) => r.derivative.map(|d| d as usize - 1),
            _ => None,
        })
        .collect();
    let knowns = (0..variables.len()).filter(|&i| variables[i].causality == Causality::Input || states.contains(&i));
    let mut all = unknowns(&md.model_structure.outputs.unknowns);
    all.extend(unknowns(&md.model_structure.derivatives.unknowns));
    Mode { unknowns: all, knowns: knowns.collect() }
}

fn directional(slave: &Slave, unknown: &str, known: &str) -> (fmi2Status, f64) {
    let (u, k, seed) = (slave.vr(unknown), slave.vr(known), 1.0);
    let mut out = f64::NAN;
    let status = unsafe { fmi2GetDirectionalDerivative(slave.c, &u, 1, &k, 1, &seed, &mut out) };
    (status, out)
}

/// A central difference of `unknown` with respect to `known` in the instance `perturbed` (which may be `slave`
/// itself where the known can be set in the current mode), restoring the known after.
/// The `min` attribute of the Real variable `name` in the generated description (the `fmi` crate does not
/// parse it).
fn declared_min(identifier: &str, name: &str) -> Option<f64> {
    let xml = (segway_fmu::registry::entry(identifier).expect("a model").description)();
    let variable = &xml[xml.find(&format!("name=\"{name}\""))?..];
    let real = &variable[variable.find("<Real")?..];
    let real = &real[..real.find("/>")?];
    let min = &real[real.find("min=\"")? + 5..];
    min[..min.find('"')?].parse().ok()
}

/// Where the known sits at its declared minimum, the difference is one-sided (forward). Returns the difference
/// and the rounding noise it may carry: a few units in the 11th digit of the unknown, over the step.
fn central_difference(perturbed: &Slave, unknown: &str, known: &str) -> (f64, f64) {
    let value = perturbed.get_real(known);
    let h = 1e-6 * if value != 0.0 { value.abs() } else { 1.0 };
    let at = |x: f64| {
        perturbed.ok(perturbed.set_real(known, x), &format!("fmi2SetReal({known})"));
        perturbed.get_real(unknown)
    };
    let min = declared_min(perturbed.identifier, known);
    let difference = if min.is_some_and(|min| value - h < min) {
        (at(value + h) - at(value)) / h
    } else {
        (at(value + h) - at(value - h)) / (2.0 * h)
    };
    perturbed.ok(perturbed.set_real(known, value), &format!("fmi2SetReal({known}) back"));
    (difference, 1e-11 * (1.0 + perturbed.get_real(unknown).abs()) / h)
}

/// Values set before the check (parameters, inputs, start values), and the derivatives that must be refused there.
type Scenario<'a> = (&'a [(&'a str, f64)], &'a [NoDerivative]);

/// Where a declared derivative does not exist and the FMU must say so: (unknown, known, words of the message).
type NoDerivative = (&'static str, &'static str, &'static [&'static str]);

/// Checks every (Real unknown, Real known) pair of `mode` in `slave`; the known is varied in `slave` itself, or
/// in `twin` (in Initialization Mode at the same point) for the states a master cannot set at a communication
/// point. The pairs of `missing` are refused, each in a `fresh` instance (a refusal is an fmi2Error, after which
/// the instance can no longer be set). Returns the worst relative disagreement of a declared derivative with its
/// central difference.
fn check_mode(
    slave: &Slave,
    twin: Option<&Slave>,
    fresh: &dyn Fn() -> Slave,
    md: &Fmi2ModelDescription,
    mode: &Mode,
    missing: &[NoDerivative],
    what: &str,
) -> f64 {
    let variables = &md.model_variables.variables;
    let name = |i: usize| variables[i].name.as_str();
    let mut worst = 0.0f64;
    let mut checked = 0;
    for (u, deps) in &mode.unknowns {
        if !slave.is_real(name(*u)) {
            continue;
        }
        for &k in mode.knowns.iter().filter(|&&k| slave.is_real(name(k))) {
            let (unknown, known) = (name(*u), name(k));
            if let Some((_, _, words)) = missing.iter().find(|(mu, mk, _)| *mu == unknown && *mk == known) {
                let fresh = fresh();
                let (status, _) = directional(&fresh, unknown, known);
                fresh.refused_status(status, ERROR, words);
                continue;
            }
            let (status, got) = directional(slave, unknown, known);
            let settable_here = variables[k].causality == Causality::Input || twin.is_none();
            let perturbed = if settable_here { slave } else { twin.expect("a twin for the states") };
            slave.ok(status, &format!("{what}: d {unknown} / d {known}"));
            let (fd, noise) = central_difference(perturbed, unknown, known);
            if deps.contains(&k) {
                // The bar: 1e-6 of the derivative (the differences' truncation is about 1e-12 of it) plus the
                // differences' rounding noise. `worst` is the disagreement in units of that bar.
                let bar = 1e-6 * fd.abs() + noise;
                assert!((got - fd).abs() <= bar, "{what}: d {unknown} / d {known} = {got}, central difference {fd}");
                worst = worst.max((got - fd).abs() / bar);
            } else {
                // Undeclared: the structure says independent, so the answer is 0, and the FMU's values agree.
                assert_eq!(got, 0.0, "{what}: d {unknown} / d {known} is undeclared but answered {got}");
                assert!(fd.abs() <= noise, "{what}: {unknown} is declared independent of {known}, but moves: {fd}");
            }
            checked += 1;
        }
    }
    assert!(checked > 0, "{what}: no pair checked");
    println!("{what}: {checked} pairs, worst disagreement of a declared derivative {worst:.1e} of the bar");
    worst
}

fn in_initialization(identifier: &'static str, values: &[(&str, f64)]) -> Slave {
    let slave = Slave::in_state(identifier, State::InitializationMode);
    slave.ok(slave.set_reals(values), "fmi2SetReal(scenario)");
    slave
}

const NO_LIMIT: NoDerivative = ("torque", "torque_limit", &["torque_limit = 0", "no derivative"]);
const RELEASED_AT_START: NoDerivative = ("torque", "t_hold", &["t_hold = 0", "no derivative", "mode 2"]);
// The Segway's accelerations at the start go through its torque: the same two points have no derivative.
const NO_LIMIT_DER_V: NoDerivative = ("der(v)", "torque_limit", &["torque_limit = 0", "no derivative"]);
const RELEASED_AT_START_DER_V: NoDerivative = ("der(v)", "t_hold", &["t_hold = 0", "no derivative", "mode 2"]);
const RELEASED_AT_START_DER_OMEGA: NoDerivative = ("der(omega)", "t_hold", &["t_hold = 0", "no derivative", "mode 2"]);

#[test]
fn the_plants_structure_holds_in_initialization_mode_and_at_communication_points() {
    let md = description("SegwayPlant");
    let moving = [("v", 0.5), ("theta", 0.4), ("omega", 1.3), ("torque", 0.7), ("rod_mass", 2.5), ("gravity", 9.7)];
    for dynamics in [1, 2, 3] {
        for hold in [false, true] {
            for values in [&[][..], &moving[..]] {
                let slave = in_initialization("SegwayPlant", values);
                slave.ok(slave.set_integer("dynamics", dynamics), "fmi2SetInteger(dynamics)");
                slave.ok(slave.set_boolean("hold", hold), "fmi2SetBoolean(hold)");
                let what = format!("SegwayPlant initializing, dynamics {dynamics}, hold {hold}, {values:?}");
                check_mode(&slave, None, &|| unreachable!(), &md, &initialization_mode(&md), &[], &what);
            }
        }
    }
    // At a communication point the states are knowns a master cannot set: they are varied in a twin held in
    // Initialization Mode at the same state, inputs and parameters.
    for hold in [false, true] {
        let slave = in_initialization("SegwayPlant", &moving);
        slave.ok(slave.set_boolean("hold", hold), "fmi2SetBoolean(hold)");
        slave.exit_initialization();
        let t = slave.step_to(0.0, 0.3, 0.1);
        let twin = in_initialization("SegwayPlant", &moving);
        twin.ok(twin.set_boolean("hold", hold), "fmi2SetBoolean(hold)");
        let now: Vec<(&str, f64)> = ["x", "v", "theta", "omega"].iter().map(|&n| (n, slave.get_real(n))).collect();
        twin.ok(twin.set_reals(&now), "fmi2SetReal(state at the communication point)");
        let what = format!("SegwayPlant at t = {t}, hold {hold}");
        check_mode(&slave, Some(&twin), &|| unreachable!(), &md, &communication_point(&md), &[], &what);
    }
}

#[test]
fn the_controllers_structure_holds_in_initialization_mode_and_at_communication_points() {
    let md = description("SegwayController");
    let measured = [("x", 1.0), ("v", 2.0), ("theta", 0.1), ("omega", 0.3)];
    let scenarios: [Scenario; 5] = [
        (&[], &[NO_LIMIT]),
        (&measured, &[NO_LIMIT]),
        // Mode 2 from the start: the torque acts through the stop target, x + stop_factor·v.
        (&[("t_hold", 0.0), ("x", 1.0), ("v", 2.0), ("theta", 0.1), ("omega", 0.3)], &[NO_LIMIT, RELEASED_AT_START]),
        // A limit that saturates the torque (2.16 N.m at the start), and one that does not.
        (&[("torque_limit", 1.0)], &[]),
        (&[("torque_limit", 50.0), ("canon_mode1_2", 20.0), ("rod_inertia", 0.03)], &[]),
    ];
    for (values, missing) in scenarios {
        let slave = in_initialization("SegwayController", values);
        let fresh = || in_initialization("SegwayController", values);
        let what = format!("SegwayController initializing, {values:?}");
        check_mode(&slave, None, &fresh, &md, &initialization_mode(&md), missing, &what);
    }
    // Mode 1, mode 2 at the release point before the latch (the target still follows the inputs), after it.
    for t_end in [1.0, 3.0, 3.5] {
        let slave = in_initialization("SegwayController", &[]);
        slave.exit_initialization();
        let t = slave.step_to(0.0, t_end, 0.1);
        slave.ok(slave.set_reals(&measured), "fmi2SetReal(measured)");
        check_mode(&slave, None, &|| unreachable!(), &md, &communication_point(&md), &[], &format!("SegwayController at t = {t}"));
    }
}

#[test]
fn the_segways_structure_holds_in_initialization_mode() {
    let md = description("Segway");
    let scenarios: [Scenario; 4] = [
        (&[], &[NO_LIMIT, NO_LIMIT_DER_V]),
        (&[("v_gain", 7.0), ("v_slope", 2.5), ("theta_i", 0.2), ("wheel_mass", 4.0)], &[NO_LIMIT, NO_LIMIT_DER_V]),
        (&[("torque_limit", 1.0)], &[]),
        (&[("t_hold", 0.0), ("torque_limit", 50.0)], &[RELEASED_AT_START, RELEASED_AT_START_DER_V, RELEASED_AT_START_DER_OMEGA]),
    ];
    for (values, missing) in scenarios {
        let slave = in_initialization("Segway", values);
        let fresh = || in_initialization("Segway", values);
        check_mode(&slave, None, &fresh, &md, &initialization_mode(&md), missing, &format!("Segway initializing, {values:?}"));
    }
    // A controller designed for another plant: the gains follow the design_ parameters, the motion the plant's.
    let designed = || {
        let slave = in_initialization("Segway", &[("design_rod_mass", 2.5), ("design_rod_length", 1.8)]);
        slave.ok(slave.set_boolean("design_for_plant", false), "fmi2SetBoolean(design_for_plant)");
        slave
    };
    let what = "Segway initializing, designed for another plant";
    check_mode(&designed(), None, &designed, &md, &initialization_mode(&md), &[NO_LIMIT, NO_LIMIT_DER_V], what);
}

#[test]
fn the_segways_knowns_at_a_communication_point_are_its_states() {
    // No input; its continuous-time states x, v, theta, omega are the knowns (their partials against central
    // differences through fmi2SetContinuousStates: tests/model_exchange.rs). A parameter is not a known there.
    let md = description("Segway");
    let mode = communication_point(&md);
    let names: Vec<&str> = mode.knowns.iter().map(|&k| md.model_variables.variables[k].name.as_str()).collect();
    assert_eq!(names, ["x", "v", "theta", "omega"]);
    let slave = Slave::initialized("Segway");
    slave.ok(slave.step(0.0, 0.5), "fmi2DoStep");
    let (status, _) = directional(&slave, "torque", "theta_i");
    slave.refused_status(status, ERROR, &["theta_i", "not a known"]);
}

/// The pairs the issue measured through fmpy (then answered fmi2OK with 0), against their central differences.
#[test]
fn the_derivatives_once_answered_zero_are_the_central_differences_and_the_figures_measured_before() {
    let pairs = [
        ("Segway", "v_ref", "theta_i", 9.7449),
        ("SegwayController", "v_ref", "theta_i", 9.7449),
        ("SegwayController", "K2_x", "rod_mass", 8.03e-4),
        ("Segway", "theta", "theta_i", 1.0),
        ("SegwayPlant", "der(v)", "gravity", -0.092),
        ("SegwayController", "torque", "canon_mode1_2", 0.144),
    ];
    for (identifier, unknown, known, measured) in pairs {
        let slave = Slave::in_state(identifier, State::InitializationMode);
        let (status, got) = directional(&slave, unknown, known);
        slave.ok(status, &format!("{identifier}: d {unknown} / d {known}"));
        let (fd, noise) = central_difference(&slave, unknown, known);
        println!("{identifier}: d {unknown} / d {known} = {got:.6e} (central difference {fd:.6e}, measured before {measured})");
        assert!((got - fd).abs() <= 1e-6 * fd.abs() + noise, "{identifier}: {got} vs {fd}");
        // The figures measured before through fmpy, rounded to the digits shown: a regression check, not a
        // reference (the central difference above is the reference).
        assert!((got - measured).abs() <= 0.01 * measured.abs(), "{identifier}: {got} vs {measured}");
    }
}
