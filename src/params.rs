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
            clamp_negative_pressure: true,
            cfl_max: 0.4,
            max_substeps: 16,
            max_tool_speed: 5.0,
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
        Ok(())
    }

    /// Speed of sound of the Tait equation at rest, c = √(βγ/ρ0) [m/s].
    pub fn sound_speed(&self, stiffness: f64) -> f64 {
        (stiffness * self.exponent / self.rest_density).sqrt()
    }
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
    }

    /// β = 50000 Pa, γ = 7, ρ0 = 1000: c = √350 ≈ 18.708 m/s.
    #[test]
    fn sound_speed_of_dam_break() {
        let p = SolverParams::default();
        assert!((p.sound_speed(p.stiffness) - 350f64.sqrt()).abs() < 1e-12);
    }
}
