//! Adaptive particle count (method.md §2): a controller that turns measured
//! compute time into a target count (eq 6), and transitions that move mass,
//! h and β over T_b (eqs 7–9, 12) while particles vanish or appear.

use crate::compensation::CompensationMode;
use crate::params::ParamError;
use serde::{Deserialize, Serialize};

/// Shape of the ramp s ↦ r(s) that moves masses, h and β from their old
/// (r = 0) to their new (r = 1) values over s = t/T_b ∈ [0, 1].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, Hash)]
#[serde(rename_all = "snake_case")]
pub enum Ramp {
    /// r = s (the paper).
    Linear,
    /// r = 3s² − 2s³: zero rate at both ends.
    #[default]
    Smoothstep,
    /// r = 6s⁵ − 15s⁴ + 10s³: zero rate and zero second derivative at both ends.
    Smootherstep,
}

/// Which particles vanish when the count decreases.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, Hash)]
#[serde(rename_all = "snake_case")]
pub enum Selection {
    /// Uniformly at random (the paper), from the seeded generator.
    Random,
    /// Spatially even: error diffusion along a Morton (Z-order) curve of the
    /// positions, with a seeded phase, so every neighbourhood loses about the
    /// same fraction.
    #[default]
    Even,
}

/// Adaptation parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AdaptParams {
    /// Let the controller change the particle count. Default false.
    pub enabled: bool,
    /// Smallest particle count n_min. Default 100.
    pub min_particles: usize,
    /// Largest particle count n_max; 0 = the scene's initial count. Default 0.
    pub max_particles: usize,
    /// Transition time T_b [s]. Default 2.
    pub transition_time: f64,
    /// Mass-change compensation mode. Default `offset`.
    pub compensation: CompensationMode,
    /// Ramp shape. Default `smoothstep`.
    pub ramp: Ramp,
    /// Which particles vanish. Default `even`.
    pub selection: Selection,
    /// Fraction of dt the compute time per step may use [-]. Default 0.8.
    pub budget: f64,
    /// Time between controller decisions [s of wall-clock compute]. Default 1.
    pub decision_period: f64,
    /// Time constant of the exponential filter on dt_c [s]. Default 0.5.
    pub filter_time: f64,
    /// Dead band: no change while |n_n/n − 1| is below this [-]. Default 0.1.
    pub hysteresis: f64,
    /// Largest relative change of the count per transition [-]. Default 0.25.
    pub max_change: f64,
    /// Relaxation time τ of the `offset` compensation [s]; 0 = T_b. Default 0.
    pub offset_relax_time: f64,
    /// Artificial-viscosity α added while a transition runs [-]. Default 0.
    pub transition_viscosity: f64,
}

impl Default for AdaptParams {
    fn default() -> Self {
        AdaptParams {
            enabled: false,
            min_particles: 100,
            max_particles: 0,
            transition_time: 2.0,
            compensation: CompensationMode::Offset,
            ramp: Ramp::Smoothstep,
            selection: Selection::Even,
            budget: 0.8,
            decision_period: 1.0,
            filter_time: 0.5,
            hysteresis: 0.1,
            max_change: 0.25,
            offset_relax_time: 0.0,
            transition_viscosity: 0.0,
        }
    }
}

impl AdaptParams {
    /// Checks every field against the scene's initial count `n0`.
    pub fn validate(&self, n0: usize) -> Result<(), ParamError> {
        let e = |f: &str, r: String| ParamError::new(f, r);
        if self.min_particles == 0 {
            return Err(e("min_particles", "must be >= 1".into()));
        }
        let nmax = self.max_particles_for(n0);
        if nmax < self.min_particles {
            return Err(e(
                "max_particles",
                format!("must be >= min_particles ({}), got {nmax}", self.min_particles),
            ));
        }
        let t = self.transition_time;
        if !t.is_finite() || !(0.0..=600.0).contains(&t) {
            return Err(e("transition_time", format!("must be in [0, 600] s, got {t}")));
        }
        if !self.budget.is_finite() || !(0.05..=1.0).contains(&self.budget) {
            return Err(e("budget", format!("must be in [0.05, 1], got {}", self.budget)));
        }
        for (name, v) in [
            ("decision_period", self.decision_period),
            ("filter_time", self.filter_time),
            ("offset_relax_time", self.offset_relax_time),
            ("transition_viscosity", self.transition_viscosity),
        ] {
            if !v.is_finite() || v < 0.0 {
                return Err(e(name, format!("must be a finite number >= 0, got {v}")));
            }
        }
        if !self.hysteresis.is_finite() || !(0.0..1.0).contains(&self.hysteresis) {
            return Err(e("hysteresis", format!("must be in [0, 1), got {}", self.hysteresis)));
        }
        if !self.max_change.is_finite() || !(0.0..=0.9).contains(&self.max_change) || self.max_change == 0.0 {
            return Err(e("max_change", format!("must be in (0, 0.9], got {}", self.max_change)));
        }
        Ok(())
    }

    /// n_max for a scene that starts with `n0` particles.
    pub fn max_particles_for(&self, n0: usize) -> usize {
        if self.max_particles == 0 {
            n0
        } else {
            self.max_particles
        }
    }
}
