//! The mass-change compensation policy (method.md §4, paper eq (14)): the
//! modes, the paper's and the improved ones of this project, and what each
//! asks of the solver while a transition runs (`TransitionTerms`). The term
//! itself is computed beside the solver's passes (`crate::solver`'s
//! `compensation`); the adaptation sets the mass ramp and picks the mode.

pub use crate::solver::{TransitionTerms, VelocityTerm, PAPER_MASS_FLOOR};
use serde::{Deserialize, Serialize};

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

    /// Whether the mode adds a velocity term to the force pass.
    pub fn velocity_term(&self) -> VelocityTerm {
        match self {
            CompensationMode::Paper | CompensationMode::PaperViscous => {
                VelocityTerm::Unweighted { vanishing: false }
            }
            CompensationMode::PaperAll => VelocityTerm::Unweighted { vanishing: true },
            CompensationMode::Kernel => VelocityTerm::KernelWeighted,
            _ => VelocityTerm::None,
        }
    }
}

/// Extra artificial-viscosity α of `paper_viscous` during a transition.
pub const VISCOUS_ALPHA: f64 = 0.3;

impl CompensationMode {
    /// Artificial-viscosity α this mode adds while a transition runs.
    pub fn extra_viscosity(&self) -> f64 {
        if *self == CompensationMode::PaperViscous {
            VISCOUS_ALPHA
        } else {
            0.0
        }
    }

    /// What the solver adds while a transition runs in this mode, on top
    /// of the adaptation's `transition_viscosity` (α).
    pub fn transition_terms(&self, transition_viscosity: f64) -> TransitionTerms {
        TransitionTerms {
            velocity: self.velocity_term(),
            extra_viscosity: transition_viscosity + self.extra_viscosity(),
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
