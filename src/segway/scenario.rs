//! The paper's closed-loop scenario as one continuous system: the rider holds the rod until t_hold (mode 1), then
//! lets go and the controller brings the Segway to rest at the stop target (mode 2). The switch happens exactly at
//! t_hold, whatever the steps.

use std::fmt;

use crate::integrate::{GaveUp, Stepper};

use super::control::{
    self, design_gains, stop_target, v_ref, ControllerParams, DesignError, Gains, Mode,
};
use super::dynamics::{Dynamics, RateMemo, State};
use super::params::{Coefficients, ParamError, Params};

/// Why a closed loop could not be built or advanced.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum ScenarioError {
    Params(ParamError),
    /// A parameter of the plant the controller is designed for (see [`ClosedLoop::new`]) is refused; its FMI
    /// name is the plant's with the prefix `design_`.
    DesignParams(ParamError),
    Design(DesignError),
    /// The state became non-finite while advancing from `t`; the loop was left as it was before the step.
    NonFinite {
        t: f64,
    },
    /// The stepper gave up inside the step (see [`GaveUp`]); the loop was left as it was before the step.
    StepperGaveUp(GaveUp),
    /// The step is negative or not finite.
    InvalidStep {
        h: f64,
    },
}

impl fmt::Display for ScenarioError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            ScenarioError::Params(e) => e.fmt(f),
            ScenarioError::DesignParams(e) => write!(f, "design_{e}"),
            ScenarioError::Design(e) => e.fmt(f),
            ScenarioError::NonFinite { t } => {
                write!(f, "the state became non-finite in the step from t = {t}")
            }
            ScenarioError::StepperGaveUp(reason) => reason.fmt(f),
            ScenarioError::InvalidStep { h } => write!(
                f,
                "step size {h} is not allowed: it must be >= 0 and finite"
            ),
        }
    }
}

impl std::error::Error for ScenarioError {}

impl From<ParamError> for ScenarioError {
    fn from(e: ParamError) -> Self {
        ScenarioError::Params(e)
    }
}

impl From<DesignError> for ScenarioError {
    fn from(e: DesignError) -> Self {
        ScenarioError::Design(e)
    }
}

/// Communication points within this (relative) distance of t_hold count as t_hold: masters accumulate time by
/// float addition (2.9999999999999996).
const SWITCH_TIME_TOLERANCE: f64 = 1e-12;

/// Whether `t` (time since the start of the scenario) has reached the switch at `t_hold`, within the tolerance.
pub fn switch_reached(t_hold: f64, t: f64) -> bool {
    t >= t_hold - SWITCH_TIME_TOLERANCE * t_hold.max(1.0)
}

/// The closed loop: plant, controller and the switch between the modes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ClosedLoop {
    pub params: Params,
    pub coefficients: Coefficients,
    pub dynamics: Dynamics,
    pub cp: ControllerParams,
    pub gains: Gains,
    pub v_ref: f64,
    pub mode: Mode,
    /// In mode 1, the stop target a release now would give (x + stop_factor·v); from t_hold on, the latched x_f.
    pub x_target: f64,
    /// The plant state.
    pub s: State,
    /// The time since the start of the scenario, s.
    pub t: f64,
}

impl ClosedLoop {
    /// A closed loop at t = 0 from `s0` (the paper: `[0, 0, θ_i, 0]`), the plant having the parameters `params`
    /// and the controller's gains designed for a plant with the parameters `design` (`&params` for the paper's
    /// loop; another value models a controller designed for a plant that differs from the real one: the gains
    /// are the only thing the controller derives from the plant). With t_hold > 0 it starts in mode 1, where the
    /// rider holds the rod: ω is set to 0 and θ stays at s0's θ. With t_hold = 0 it starts in mode 2 with the
    /// target latched from s0.
    pub fn new(
        params: Params,
        design: &Params,
        dynamics: Dynamics,
        cp: ControllerParams,
        s0: State,
    ) -> Result<Self, ScenarioError> {
        params.validate()?;
        design.validate().map_err(ScenarioError::DesignParams)?;
        cp.validate()?;
        if !s0.iter().all(|v| v.is_finite()) {
            return Err(ScenarioError::NonFinite { t: 0.0 });
        }
        let coefficients = params.coefficients();
        let gains = design_gains(&design.coefficients(), &cp)?;
        let mut closed_loop = ClosedLoop {
            params,
            coefficients,
            dynamics,
            cp,
            gains,
            v_ref: v_ref(&cp),
            mode: Mode::Hold,
            x_target: stop_target(&s0, &cp),
            s: s0,
            t: 0.0,
        };
        if cp.t_hold > 0.0 {
            closed_loop.s[3] = 0.0;
        } else {
            closed_loop.mode = Mode::Balance;
        }
        Ok(closed_loop)
    }

    /// The paper's scenario: from rest at `[0, 0, θ_i, 0]`, the controller designed for the plant.
    pub fn from_rest(
        params: Params,
        dynamics: Dynamics,
        cp: ControllerParams,
    ) -> Result<Self, ScenarioError> {
        ClosedLoop::from_rest_designed_for(params, &params, dynamics, cp)
    }

    /// The paper's scenario from rest with the controller designed for a plant with the parameters `design`.
    pub fn from_rest_designed_for(
        params: Params,
        design: &Params,
        dynamics: Dynamics,
        cp: ControllerParams,
    ) -> Result<Self, ScenarioError> {
        ClosedLoop::new(params, design, dynamics, cp, State::new(0.0, 0.0, cp.theta_i, 0.0))
    }

    /// The torque the controller commands now.
    pub fn torque(&self) -> f64 {
        control::torque(
            self.mode,
            &self.gains,
            &self.cp,
            &self.s,
            self.v_ref,
            self.x_target,
        )
    }

    /// The state derivative of the closed loop now (rider hold in mode 1).
    pub fn derivative(&self) -> State {
        self.rhs(self.mode, self.x_target, &self.s)
    }

    fn rhs(&self, mode: Mode, x_target: f64, s: &State) -> State {
        self.rhs_with(&mut RateMemo::default(), mode, x_target, s)
    }

    /// The closed loop's derivative through `memo`: the law is cheap, the plant's split derivative is not.
    #[inline]
    fn rhs_with(&self, memo: &mut RateMemo, mode: Mode, x_target: f64, s: &State) -> State {
        let torque = control::torque(mode, &self.gains, &self.cp, s, self.v_ref, x_target);
        memo.rate(&self.coefficients, self.dynamics, mode == Mode::Hold, s).at(torque)
    }

    /// Put the plant in state `s` (a Model Exchange solver's state), keeping what follows from it as
    /// [`ClosedLoop::advance`] keeps it: until the release the stop target is the one a release now would give.
    pub fn set_state(&mut self, s: State) {
        self.s = s;
        if self.mode == Mode::Hold {
            self.x_target = stop_target(&self.s, &self.cp);
        }
    }

    /// Release the rod if the loop is in mode 1 at (or, within the tolerance for a master's clock, just before)
    /// t_hold: mode 2, with the stop target latched from the state now. Returns whether it released. (Model
    /// Exchange calls it at the time event; [`ClosedLoop::advance`] switches inside its step.)
    pub fn release_if_due(&mut self) -> bool {
        let t_hold = self.cp.t_hold;
        if self.mode == Mode::Hold && self.t >= t_hold - SWITCH_TIME_TOLERANCE * t_hold.max(1.0) {
            self.mode = Mode::Balance;
            self.x_target = stop_target(&self.s, &self.cp);
            true
        } else {
            false
        }
    }

    /// Integrates the continuous closed loop over `h` (≥ 0), splitting the step at t_hold to switch modes there.
    /// Returns the right-hand-side calls made. On error the loop is unchanged.
    pub fn advance(&mut self, h: f64, stepper: &Stepper) -> Result<u32, ScenarioError> {
        self.advance_with(h, stepper, &mut RateMemo::default())
    }

    /// [`ClosedLoop::advance`], keeping the last plant derivative evaluated in `memo` from one call to the next:
    /// a step that starts where the last one ended then saves its first evaluation (the results are the same bits).
    /// The memo must belong to this loop's coefficients (cleared when they change).
    pub fn advance_with(&mut self, h: f64, stepper: &Stepper, memo: &mut RateMemo) -> Result<u32, ScenarioError> {
        if !(h >= 0.0 && h.is_finite()) {
            return Err(ScenarioError::InvalidStep { h });
        }
        let mut next = *self;
        let t_end = self.t + h;
        let mut evaluations = 0;
        if next.mode == Mode::Hold {
            let t_hold = next.cp.t_hold;
            let reaches_switch = switch_reached(t_hold, t_end);
            let hold_until = if reaches_switch { t_hold } else { t_end };
            evaluations += next.integrate(hold_until - next.t, stepper, memo)?;
            next.x_target = stop_target(&next.s, &next.cp);
            if reaches_switch {
                next.t = t_hold;
                next.mode = Mode::Balance;
            }
        }
        if next.mode == Mode::Balance && t_end > next.t {
            evaluations += next.integrate(t_end - next.t, stepper, memo)?;
        }
        next.t = t_end;
        *self = next;
        Ok(evaluations)
    }

    /// Integrates the current mode over `h` (nothing for h <= 0), advancing `t` by h.
    fn integrate(&mut self, h: f64, stepper: &Stepper, memo: &mut RateMemo) -> Result<u32, ScenarioError> {
        if h <= 0.0 {
            return Ok(0);
        }
        let (mode, x_target) = (self.mode, self.x_target);
        // A failed step leaves the memo as it was (it is keyed by state, so what it kept would still be true); a
        // local copy also runs faster than one behind the caller's reference.
        let mut kept = *memo;
        kept.start();
        let out = stepper.advance(
            |_, s: &State| self.rhs_with(&mut kept, mode, x_target, s),
            self.t,
            &self.s,
            h,
        );
        if let Some(reason) = out.gave_up {
            return Err(ScenarioError::StepperGaveUp(reason));
        }
        if !out.y.iter().all(|v| v.is_finite()) {
            return Err(ScenarioError::NonFinite { t: self.t });
        }
        *memo = kept;
        self.s = out.y;
        self.t += h;
        Ok(out.evaluations)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn paper_loop() -> ClosedLoop {
        ClosedLoop::from_rest(
            Params::default(),
            Dynamics::Nonlinear,
            ControllerParams::default(),
        )
        .unwrap()
    }

    #[test]
    fn switch_happens_exactly_at_t_hold() {
        let mut one_step = paper_loop();
        one_step.advance(3.0, &Stepper::default()).unwrap();
        assert_eq!(
            one_step.mode,
            Mode::Balance,
            "at t = t_hold the mode is already 2"
        );
        assert_eq!(one_step.x_target, stop_target(&one_step.s, &one_step.cp));
        let mut straddling = paper_loop();
        straddling.advance(2.5, &Stepper::default()).unwrap();
        assert_eq!(straddling.mode, Mode::Hold);
        straddling.advance(1.0, &Stepper::default()).unwrap();
        let mut exact = one_step;
        exact.advance(0.5, &Stepper::default()).unwrap();
        assert!(
            (straddling.s - exact.s).amax() < 1e-9,
            "{} vs {}",
            straddling.s,
            exact.s
        );
        assert!((straddling.x_target - exact.x_target).abs() < 1e-9);
    }

    #[test]
    fn drifted_communication_point_switches() {
        let mut drifted = paper_loop();
        drifted
            .advance(2.9999999999999996, &Stepper::default())
            .unwrap();
        assert_eq!(drifted.mode, Mode::Balance);
    }

    #[test]
    fn bad_inputs_are_errors() {
        let cp = ControllerParams::default();
        let bad = Params {
            rod_length: 0.0,
            ..Params::default()
        };
        assert!(matches!(
            ClosedLoop::new(bad, &bad, Dynamics::Nonlinear, cp, State::zeros()),
            Err(ScenarioError::Params(ParamError {
                name: "rod_length",
                ..
            }))
        ));
        let refused = ClosedLoop::new(Params::default(), &bad, Dynamics::Nonlinear, cp, State::zeros());
        assert!(matches!(
            refused,
            Err(ScenarioError::DesignParams(ParamError {
                name: "rod_length",
                ..
            }))
        ));
        assert!(refused.unwrap_err().to_string().starts_with("design_rod_length = 0 is not allowed"));
        let mut ok = paper_loop();
        assert!(ok.advance(-1.0, &Stepper::default()).is_err());
        assert!(ok.advance(f64::NAN, &Stepper::default()).is_err());
        assert_eq!(ok, paper_loop());
        assert_eq!(ok.advance(0.0, &Stepper::default()), Ok(0));
    }

    #[test]
    fn zero_hold_starts_balancing() {
        let cp = ControllerParams {
            t_hold: 0.0,
            ..ControllerParams::default()
        };
        let s0 = State::new(1.0, 2.0, 0.1, 0.0);
        let closed_loop = ClosedLoop::new(Params::default(), &Params::default(), Dynamics::Nonlinear, cp, s0).unwrap();
        assert_eq!(closed_loop.mode, Mode::Balance);
        assert_eq!(closed_loop.x_target, 1.0 + 3.2 * 2.0);
    }
}
