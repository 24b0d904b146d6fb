//! The mass-change compensation policy (method.md §4, paper eq (14)): the
//! modes, the paper's and the improved ones of this project, and what each
//! asks of the solver while a transition runs (`TransitionTerms`). The term
//! itself is computed beside the solver's passes (`crate::solver`'s
//! `compensation`); the adaptation sets the mass ramp and picks the mode.

pub use crate::params::CompensationMode;
pub use crate::solver::{TransitionTerms, VelocityTerm, PAPER_MASS_FLOOR};

impl CompensationMode {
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
