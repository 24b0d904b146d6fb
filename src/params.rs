//! Solver parameters: one struct per concern, public fields, units and
//! defaults on each line, `validate()` before use.

use serde::{Deserialize, Serialize};
use thiserror::Error;

/// A parameter that failed validation: which one and why.
#[derive(Debug, Clone, Error, PartialEq)]
#[error("{field}: {reason}")]
pub struct ParamError {
    /// Dotted path of the offending field, e.g. `solver.stiffness`.
    pub field: String,
    /// Human-readable reason.
    pub reason: String,
}

impl ParamError {
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        ParamError {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

/// Which viscosity the solver applies between fluid particles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ViscosityModel {
    /// Monaghan (1992) artificial viscosity, Π_ij = −ν (v_ij·x_ij)/(|x_ij|² + 0.01 h²)
    /// for approaching pairs, ν = 2 α h c / (ρ_i + ρ_j); `coefficient` is α.
    #[default]
    Artificial,
    /// XSPH velocity smoothing (Monaghan 1989): v_i += ε Σ_j 2 m_j/(ρ_i+ρ_j) (v_j − v_i) w_ij;
    /// `coefficient` is ε.
    Xsph,
}

/// The gain K the pressure forces are divided by (eq 4 over K: the
/// kernel's gradient summed over a particle's neighbours is K·∇, not ∇).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PressureGain {
    /// One K for every particle, from the cubic lattice of the initial
    /// spacing (`kernel::gradient_gain`).
    Lattice,
    /// Each particle's own K_i = Σ_j (m_j/ρ_i)·(−r_ij·w'(r_ij))/3 over its
    /// fluid and boundary neighbours, summed in the density pass, so a
    /// linear pressure field is balanced whatever the packing (a settled
    /// column's K_i is 1.5 % under the lattice's: docs/forces.md).
    Local,
    /// One K for every particle, the lattice's times the interior's mean
    /// K_i/K (particles with no boundary neighbour whose K_i is within
    /// 10 % of K), followed with a time constant of about 0.5 s: the
    /// packing's gain, uniform, so the pair force stays the gradient of
    /// one energy at any instant.
    #[default]
    Packing,
}

/// Fluid model and integration parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SolverParams {
    /// Rest density ρ0 [kg/m³]. Default 1000.
    pub rest_density: f64,
    /// Stiffness β of the Tait equation of state, eq (5) [Pa]. Default 50000.
    pub stiffness: f64,
    /// Exponent γ of the Tait equation of state [-]. Default 7.
    pub exponent: f64,
    /// Kernel support radius h as a multiple of the particle spacing [-]. Default 2.
    pub h_factor: f64,
    /// Time step dt [s]. Default 0.001.
    pub dt: f64,
    /// Viscosity model. Default `artificial`.
    pub viscosity_model: ViscosityModel,
    /// Viscosity coefficient: α for `artificial`, ε for `xsph` [-]. Default 0.01.
    pub viscosity: f64,
    /// Artificial-viscosity α between fluid and boundary particles (wall and
    /// tool friction) [-]. Default 0 (free slip).
    pub boundary_friction: f64,
    /// α between fluid and the container's floor (its wall particles below
    /// the bottom face), in place of `boundary_friction` there [-]; unset
    /// (`~`) = `boundary_friction`. A slab scene that stands for a 2D flow
    /// wants friction on its floor only: its side walls are not in the
    /// flow it models (docs/forces.md). Default unset.
    pub floor_friction: Option<f64>,
    /// The pressure forces' gain K: `lattice`, `local` or `packing`
    /// (`PressureGain`). Default `packing`.
    pub pressure_gain: PressureGain,
    /// Clamp negative pressure to zero (no tension; avoids tensile clumping
    /// at the free surface). Default true.
    pub clamp_negative_pressure: bool,
    /// Largest allowed CFL number dt·(c + v_max)/h, with c = √(βγ/ρ0) and h
    /// the support radius [-]. Default 0.4.
    pub cfl_max: f64,
    /// A step whose CFL number exceeds `cfl_max` is split into at most this
    /// many equal sub-steps; if that is not enough the step is refused with
    /// an error. Default 16.
    pub max_substeps: u32,
    /// Speed limit for kinematic tools moving to a commanded pose [m/s];
    /// a farther pose is approached at this speed. Default 5.
    pub max_tool_speed: f64,
    /// Depth of a tool's boundary layer below its surface, in spacings, in
    /// [0, 0.5]: the fluid settles about 0.65 spacing from boundary
    /// particles, so a layer on the surface makes the tool displace more
    /// than its volume (docs/forces.md). 0 samples the surface itself (the
    /// behaviour before issue 16). Fixed at construction. Default 0.25.
    pub tool_inset: f64,
    /// How the tools' samples are weighed: `area` or `akinci`
    /// (`ToolVolumes`). Default `area`.
    pub tool_volumes: ToolVolumes,
    /// Worker threads for the parallel loops; 0 = all cores. Default 0.
    pub threads: usize,
}

impl Default for SolverParams {
    fn default() -> Self {
        SolverParams {
            rest_density: 1000.0,
            stiffness: 50_000.0,
            exponent: 7.0,
            h_factor: 2.0,
            dt: 0.001,
            viscosity_model: ViscosityModel::Artificial,
            viscosity: 0.01,
            boundary_friction: 0.0,
            floor_friction: None,
            pressure_gain: PressureGain::Packing,
            clamp_negative_pressure: true,
            cfl_max: 0.4,
            max_substeps: 16,
            max_tool_speed: 5.0,
            tool_inset: 0.25,
            tool_volumes: ToolVolumes::Area,
            threads: 0,
        }
    }
}

fn positive(field: &str, v: f64) -> Result<(), ParamError> {
    if !v.is_finite() || v <= 0.0 {
        return Err(ParamError::new(
            field,
            format!("must be a finite number > 0, got {v}"),
        ));
    }
    Ok(())
}

fn non_negative(field: &str, v: f64) -> Result<(), ParamError> {
    if !v.is_finite() || v < 0.0 {
        return Err(ParamError::new(
            field,
            format!("must be a finite number >= 0, got {v}"),
        ));
    }
    Ok(())
}

impl SolverParams {
    /// α between fluid and the floor's wall particles (`floor_friction`,
    /// or `boundary_friction` when unset).
    pub fn floor_alpha(&self) -> f64 {
        self.floor_friction.unwrap_or(self.boundary_friction)
    }

    /// Checks every field; the first failure names the field and the reason.
    pub fn validate(&self) -> Result<(), ParamError> {
        positive("rest_density", self.rest_density)?;
        positive("stiffness", self.stiffness)?;
        if !self.exponent.is_finite() || !(1.0..=20.0).contains(&self.exponent) {
            return Err(ParamError::new(
                "exponent",
                format!("must be in [1, 20], got {}", self.exponent),
            ));
        }
        if !self.h_factor.is_finite() || !(1.0..=5.0).contains(&self.h_factor) {
            return Err(ParamError::new(
                "h_factor",
                format!("must be in [1, 5] spacings, got {}", self.h_factor),
            ));
        }
        positive("dt", self.dt)?;
        if self.dt > 0.1 {
            return Err(ParamError::new(
                "dt",
                format!("must be <= 0.1 s, got {}", self.dt),
            ));
        }
        non_negative("viscosity", self.viscosity)?;
        if self.viscosity_model == ViscosityModel::Xsph && self.viscosity > 1.0 {
            return Err(ParamError::new(
                "viscosity",
                format!("XSPH ε must be <= 1, got {}", self.viscosity),
            ));
        }
        non_negative("boundary_friction", self.boundary_friction)?;
        if let Some(a) = self.floor_friction {
            non_negative("floor_friction", a)?;
        }
        positive("cfl_max", self.cfl_max)?;
        if self.cfl_max > 2.0 {
            return Err(ParamError::new(
                "cfl_max",
                format!("must be <= 2, got {}", self.cfl_max),
            ));
        }
        if self.max_substeps == 0 || self.max_substeps > 1000 {
            return Err(ParamError::new(
                "max_substeps",
                format!("must be in [1, 1000], got {}", self.max_substeps),
            ));
        }
        positive("max_tool_speed", self.max_tool_speed)?;
        if !self.tool_inset.is_finite() || !(0.0..=0.5).contains(&self.tool_inset) {
            return Err(ParamError::new(
                "tool_inset",
                format!("must be in [0, 0.5] spacings, got {}", self.tool_inset),
            ));
        }
        Ok(())
    }

    /// Speed of sound of the Tait equation at rest, c = √(βγ/ρ0) [m/s].
    pub fn sound_speed(&self, stiffness: f64) -> f64 {
        (stiffness * self.exponent / self.rest_density).sqrt()
    }
}

/// How a tool's boundary samples weigh in the density sum and the
/// pressure force (their pseudo-mass Ψ_b = ρ0·κ·V_b, Akinci et al. 2012).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum ToolVolumes {
    /// Akinci's volume scaled by the sample's own surface area: a layer
    /// sampled denser or sparser than the fluid stands in for the same
    /// fluid per unit area (`boundary::area_gain`; with Akinci's volumes
    /// alone, a cube whose faces rounded to 4 intervals of 0.875 spacings
    /// felt 1.097 ρ0·g·V, and 0.954 with 3 of 1.17: docs/forces.md).
    #[default]
    Area,
    /// Akinci's volume as it is, every layer taken as if sampled at the
    /// fluid's spacing (the behaviour before 2026-12-24).
    Akinci,
}

/// Which terms of a_i are computed. A term that is off costs nothing.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Terms {
    /// Gravity. Default on.
    pub gravity: bool,
    /// Viscosity between fluid particles. Default on.
    pub viscosity: bool,
    /// Container walls and tools as boundary particles. Default on.
    pub boundaries: bool,
}

impl Default for Terms {
    fn default() -> Self {
        Terms {
            gravity: true,
            viscosity: true,
            boundaries: true,
        }
    }
}

// ---- the adaptation's parameters (`adaptation:` in a scene); the
// adaptation itself is `crate::adapt`, which re-exports these ----

/// How the solver compensates for particle masses (and h) changing in time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, Hash)]
#[serde(rename_all = "snake_case")]
pub enum CompensationMode {
    /// No compensation: the paper's previous method.
    Off,
    /// Eq (14) as literally as the paper allows: a_i += Σ_j −2 (ṁ_j/m_j)(v_i − v_j)
    /// over the neighbours j within h, unweighted, ṁ_j and m_j of the
    /// neighbour. The term is only defined while m_j stays away from 0: for a
    /// vanishing neighbour ṁ_j/m_j → −∞ (−1/(T_b − t) on a linear ramp), so
    /// this reading sums over the neighbours whose mass grows or holds
    /// (ṁ_j ≥ 0). `paper_all` keeps the vanishing ones too.
    Paper,
    /// Eq (14) over every neighbour, vanishing ones included, with ṁ_j/m_j
    /// kept finite as ṁ_j / max(m_j, 0.1·m_j,start). For ṁ_j < 0 the term
    /// anti-damps the relative velocity; measured, it diverges (see
    /// docs/reproduction.md). Kept to document that reading.
    PaperAll,
    /// `paper` plus extra artificial viscosity α = `VISCOUS_ALPHA` (on top of
    /// the scene's and of `transition_viscosity`) while the transition runs:
    /// the paper's own suggested next step. The best mode measured (docs/
    /// reproduction.md), and the default.
    #[default]
    PaperViscous,
    /// Kernel-weighted eq (14): a_i += −2 Σ_j V_j w_ij (ṁ_j/m_j)(v_i − v_j)
    /// with V_j = m_j/ρ_j, i.e. −2 Σ_j (ṁ_j/ρ_j) w_ij (v_i − v_j): finite as
    /// m_j → 0 with no regularisation, and independent of the neighbour count.
    Kernel,
}

impl CompensationMode {
    pub const ALL: [CompensationMode; 5] = [
        CompensationMode::Off,
        CompensationMode::Paper,
        CompensationMode::PaperAll,
        CompensationMode::PaperViscous,
        CompensationMode::Kernel,
    ];

    pub fn name(&self) -> &'static str {
        match self {
            CompensationMode::Off => "off",
            CompensationMode::Paper => "paper",
            CompensationMode::PaperAll => "paper_all",
            CompensationMode::PaperViscous => "paper_viscous",
            CompensationMode::Kernel => "kernel",
        }
    }

    pub fn parse(s: &str) -> Option<CompensationMode> {
        CompensationMode::ALL
            .iter()
            .copied()
            .find(|m| m.name() == s)
    }
}

/// Which controller turns the measured compute time into a target count.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, Hash)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// The paper's eq (6), n_new = n·budget·dt/dt_c, on a filtered compute
    /// time with a fixed dead band (`hysteresis`): for the reproduction.
    Paper,
    /// A cost model fitted online (count, sub-steps, a fixed part,
    /// transitions) that plans the count for the motion seen, with a dwell
    /// and a dead band from the measured noise ([`planner`]).
    #[default]
    Model,
}

impl ControllerKind {
    pub const ALL: [ControllerKind; 2] = [ControllerKind::Paper, ControllerKind::Model];

    pub fn name(&self) -> &'static str {
        match self {
            ControllerKind::Paper => "paper",
            ControllerKind::Model => "model",
        }
    }

    /// The controller of this name (`paper`, `model`).
    pub fn parse(s: &str) -> Option<ControllerKind> {
        ControllerKind::ALL.into_iter().find(|c| c.name() == s)
    }
}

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
    /// Mass-change compensation mode. Default `paper_viscous`.
    pub compensation: CompensationMode,
    /// Ramp shape. Default `smoothstep`.
    pub ramp: Ramp,
    /// Which particles vanish. Default `even`.
    pub selection: Selection,
    /// Fraction of dt the compute time per step may use [-]. Default 0.7:
    /// on a shared 2-core machine the step cost wanders by ±25 %, and at 0.8
    /// about 1–2 % of the steps of a 100 Hz tick ran late (docs/realtime.md).
    pub budget: f64,
    /// Time between controller decisions [s of wall-clock compute]. Default 1.
    pub decision_period: f64,
    /// Time constant of the exponential filter on dt_c [s of simulated
    /// time]: the filter averages over the steps of about this much
    /// simulated time, each step weighing the same. Default 0.5.
    pub filter_time: f64,
    /// Dead band of the `paper` controller: no change while |n_n/n − 1| is
    /// below this [-]. Default 0.1. (The `model` controller sizes its band
    /// from the measured noise of the cost, at least 3 %.)
    pub hysteresis: f64,
    /// Largest relative change of the count per transition [-]; the model
    /// controller cuts further when real time is lost. Default 0.5.
    pub max_change: f64,
    /// Artificial-viscosity α added while a transition runs [-]. Default 0.
    pub transition_viscosity: f64,
    /// Which controller decides: `model` (the cost model) or `paper` (eq 6).
    /// Default `model`.
    pub controller: ControllerKind,
    /// Wall time after a transition ends before the model controller
    /// decides again [s] (a cut when real time is lost does not wait, nor
    /// does growth back towards the count before such a cut).
    /// Default 2.
    pub dwell: f64,
    /// Calibrate at start-up: time the scene on this machine and build the
    /// fluid at the count the budget holds (used by the node and `sph
    /// realtime` when `enabled`). Default true.
    pub calibrate: bool,
}

impl Default for AdaptParams {
    fn default() -> Self {
        AdaptParams {
            enabled: false,
            min_particles: 100,
            max_particles: 0,
            transition_time: 2.0,
            compensation: CompensationMode::PaperViscous,
            ramp: Ramp::Smoothstep,
            selection: Selection::Even,
            budget: 0.7,
            decision_period: 1.0,
            filter_time: 0.5,
            hysteresis: 0.1,
            max_change: 0.5,
            transition_viscosity: 0.0,
            controller: ControllerKind::Model,
            dwell: 2.0,
            calibrate: true,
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
                format!(
                    "must be >= min_particles ({}), got {nmax}",
                    self.min_particles
                ),
            ));
        }
        let t = self.transition_time;
        if !t.is_finite() || !(0.0..=600.0).contains(&t) {
            return Err(e(
                "transition_time",
                format!("must be in [0, 600] s, got {t}"),
            ));
        }
        if !self.budget.is_finite() || !(0.05..=1.0).contains(&self.budget) {
            return Err(e(
                "budget",
                format!("must be in [0.05, 1], got {}", self.budget),
            ));
        }
        for (name, v) in [
            ("decision_period", self.decision_period),
            ("filter_time", self.filter_time),
            ("transition_viscosity", self.transition_viscosity),
            ("dwell", self.dwell),
        ] {
            if !v.is_finite() || v < 0.0 {
                return Err(e(name, format!("must be a finite number >= 0, got {v}")));
            }
        }
        if !self.hysteresis.is_finite() || !(0.0..1.0).contains(&self.hysteresis) {
            return Err(e(
                "hysteresis",
                format!("must be in [0, 1), got {}", self.hysteresis),
            ));
        }
        if !self.max_change.is_finite()
            || !(0.0..=0.9).contains(&self.max_change)
            || self.max_change == 0.0
        {
            return Err(e(
                "max_change",
                format!("must be in (0, 0.9], got {}", self.max_change),
            ));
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate() {
        SolverParams::default().validate().unwrap();
    }

    #[test]
    fn invalid_values_name_the_field() {
        let p = SolverParams {
            stiffness: -1.0,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().field, "stiffness");
        let p = SolverParams {
            dt: f64::NAN,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().field, "dt");
        let p = SolverParams {
            exponent: 0.5,
            ..Default::default()
        };
        assert_eq!(p.validate().unwrap_err().field, "exponent");
        for bad in [-0.1, f64::NAN, f64::INFINITY] {
            let p = SolverParams {
                floor_friction: Some(bad),
                ..Default::default()
            };
            assert_eq!(p.validate().unwrap_err().field, "floor_friction");
        }
    }

    /// An unset floor friction is the walls' (`boundary_friction`).
    #[test]
    fn unset_floor_friction_is_the_walls() {
        let mut p = SolverParams {
            boundary_friction: 0.3,
            ..Default::default()
        };
        assert_eq!(p.floor_alpha(), 0.3);
        p.floor_friction = Some(0.0);
        assert_eq!(p.floor_alpha(), 0.0);
    }

    /// β = 50000 Pa, γ = 7, ρ0 = 1000: c = √350 ≈ 18.708 m/s.
    #[test]
    fn sound_speed_of_dam_break() {
        let p = SolverParams::default();
        assert!((p.sound_speed(p.stiffness) - 350f64.sqrt()).abs() < 1e-12);
    }
}
