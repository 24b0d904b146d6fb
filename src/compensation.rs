//! Mass-change compensation (method.md §4, paper eq (14)) and the improved
//! modes of this project. The solver calls into here from its density and
//! force passes; the adaptation sets the per-particle mass rates ṁ.

use serde::{Deserialize, Serialize};

/// How the solver compensates for particle masses (and h) changing in time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default, Hash)]
#[serde(rename_all = "snake_case")]
pub enum CompensationMode {
    /// No compensation: the paper's previous method.
    Off,
    /// Eq (14) as literally as the paper allows: a_i += Σ_j −2 (ṁ_j/m_j)(v_i − v_j)
    /// over the neighbours j within h, unweighted; ṁ_j/m_j regularised as
    /// ṁ_j / max(m_j, 0.1·m_j,start) so it stays finite as m_j → 0.
    Paper,
    /// Kernel-weighted eq (14): a_i += −2 Σ_j V_j w_ij (ṁ_j/m_j)(v_i − v_j)
    /// with V_j = m_j/ρ_j, i.e. −2 Σ_j (ṁ_j/ρ_j) w_ij (v_i − v_j): finite as
    /// m_j → 0 with no regularisation, and independent of the neighbour count.
    Kernel,
    /// Density offset: the density change that is not caused by motion,
    /// S_i = Σ_j ṁ_j w_ij + Σ_j m_j (∂w/∂h) ḣ, is integrated into a
    /// per-particle offset δ_i (δ̇_i = S_i − δ_i/τ) and removed from the
    /// density the equation of state sees, P_i = P(ρ_i − δ_i). The mass
    /// re-labelling then makes no pressure; the offset fades with time
    /// constant τ, so the fluid evens out the remaining imbalance slowly.
    #[default]
    Offset,
    /// `offset` and `kernel` together.
    OffsetKernel,
}

impl CompensationMode {
    pub const ALL: [CompensationMode; 5] = [
        CompensationMode::Off,
        CompensationMode::Paper,
        CompensationMode::Kernel,
        CompensationMode::Offset,
        CompensationMode::OffsetKernel,
    ];

    pub fn name(&self) -> &'static str {
        match self {
            CompensationMode::Off => "off",
            CompensationMode::Paper => "paper",
            CompensationMode::Kernel => "kernel",
            CompensationMode::Offset => "offset",
            CompensationMode::OffsetKernel => "offset_kernel",
        }
    }

    pub fn parse(s: &str) -> Option<CompensationMode> {
        CompensationMode::ALL.iter().copied().find(|m| m.name() == s)
    }

    /// Whether the mode adds a velocity term to the force pass.
    pub fn velocity_term(&self) -> VelocityTerm {
        match self {
            CompensationMode::Paper => VelocityTerm::Unweighted,
            CompensationMode::Kernel | CompensationMode::OffsetKernel => VelocityTerm::KernelWeighted,
            _ => VelocityTerm::None,
        }
    }

    /// Whether the mode keeps a density offset.
    pub fn uses_offset(&self) -> bool {
        matches!(self, CompensationMode::Offset | CompensationMode::OffsetKernel)
    }
}

/// The velocity term of eq (14) in one of its readings.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VelocityTerm {
    None,
    Unweighted,
    KernelWeighted,
}

/// Floor of m_j in ṁ_j/m_j for the unweighted (paper) reading, as a fraction
/// of the particle's mass at the start of the transition.
pub const PAPER_MASS_FLOOR: f64 = 0.1;

/// What the solver needs from a running transition, set before each step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TransitionTerms {
    /// A transition is running (mass rates may be non-zero).
    pub active: bool,
    /// Compensation mode.
    pub mode: CompensationMode,
    /// ḣ [m/s].
    pub h_rate: f64,
    /// Relaxation time τ of the density offset [s].
    pub offset_relax_time: f64,
    /// Artificial-viscosity α added while a transition runs [-].
    pub extra_viscosity: f64,
}

impl Default for TransitionTerms {
    fn default() -> Self {
        TransitionTerms {
            active: false,
            mode: CompensationMode::Off,
            h_rate: 0.0,
            offset_relax_time: 1.0,
            extra_viscosity: 0.0,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for m in CompensationMode::ALL {
            assert_eq!(CompensationMode::parse(m.name()), Some(m));
            let y = serde_yaml::to_string(&m).unwrap();
            assert_eq!(y.trim(), m.name());
        }
        assert_eq!(CompensationMode::parse("bogus"), None);
    }
}
