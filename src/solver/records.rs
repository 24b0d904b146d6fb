//! The records the pair loops (`lanes`) read: particles in the kernels'
//! layout, the kernel's and the forces' constants for one h, and the block
//! width the neighbour lists are read in. They depend on nothing else in
//! the solver, so the lists and the loops can both use them.

use super::V3;
use crate::kernel;

/// Lanes of the neighbour loops: lists are read LANES entries at a time,
/// and in a row's last, partial block the extra lanes get zero mass, so
/// their terms are exactly 0 (`pair_list`, `Lanes::load8`).
pub(super) const LANES: usize = 8;

/// Factor on P_i/ρ_i² in the boundary pressure force.
pub const BOUNDARY_PRESSURE_FACTOR: f64 = 1.0;

/// η²/h² of the viscous terms' regulariser: −v·r/(r² + η²) with
/// η² = 0.01 h² stays finite for coincident particles (Monaghan 1992).
pub const VISCOSITY_ETA2_PER_H2: f64 = 0.01;

/// η² of the viscous terms for support radius h [m²].
#[inline]
pub(super) fn viscosity_eta2(h: f64) -> f64 {
    VISCOSITY_ETA2_PER_H2 * h * h
}

/// Coordinate of the phantom neighbour [m].
const PHANTOM_POS: f64 = 1e30;

/// Four f64 on a 32-byte boundary: one particle's record in the kernels.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C, align(32))]
pub(super) struct R4(pub(super) [f64; 4]);

/// Particle data in the layout of the neighbour kernels, with one phantom
/// entry at the end: `a` = (x, y, z, m), `b` = (vx, vy, vz, P/ρ²/K) for
/// fluid, (vx, vy, vz, α_b) for boundary, where m is the mass or Ψ and α_b
/// the particle's friction α (`boundary_friction`, or `floor_friction` on
/// the floor). (The
/// kernels read the fluid's ρ from `FluidParticles::density`. No list
/// entry points at the phantom: the lanes past a row's end read real
/// records with their mass set to 0, `Lanes::load8`.)
#[derive(Debug, Clone, Default)]
pub(super) struct Soa {
    pub(super) a: Vec<R4>,
    pub(super) b: Vec<R4>,
    /// Boundary generation the wall part was copied at.
    pub(super) gen: u64,
    /// The (walls', floor's) friction α the wall part was copied with.
    pub(super) friction: (f64, f64),
}

impl Soa {
    /// Fluid records: `a` and `b`.
    pub(super) fn resize(&mut self, len: usize) {
        self.a.resize(len, R4::default());
        self.b.resize(len, R4::default());
    }
    /// Boundary records: `a`, and `b` only if `with_b` (the kernels read
    /// boundary velocities only for boundary friction).
    pub(super) fn resize_boundary(&mut self, len: usize, with_b: bool) {
        self.a.resize(len, R4::default());
        if with_b {
            self.b.resize(len, R4::default());
        } else {
            self.b = Vec::new();
        }
    }
    /// Records addressable by list indices (`a`; `b` is checked where it
    /// is read).
    pub(super) fn len(&self) -> usize {
        self.a.len()
    }
    pub(super) fn set_phantom(&mut self, k: usize) {
        self.a[k] = R4([PHANTOM_POS, PHANTOM_POS, PHANTOM_POS, 0.0]);
        if let Some(b) = self.b.get_mut(k) {
            *b = R4([0.0; 4]);
        }
    }
}

/// The spiky kernel's constants for one h, in the form the kernels use:
/// q = max(1 − r/h, 0), w = wc·q³, dw/dr = dwc·q².
#[derive(Debug, Clone, Copy)]
pub(super) struct KernelConsts {
    pub(super) inv_h: f64,
    pub(super) wc: f64,
    pub(super) dwc: f64,
}

impl KernelConsts {
    pub(super) fn new(h: f64) -> Self {
        KernelConsts {
            inv_h: 1.0 / h,
            wc: kernel::w_coefficient(h),
            dwc: kernel::dw_coefficient(h),
        }
    }
}

/// The force pass's constants for one sub-step.
#[derive(Debug, Clone, Copy)]
pub(super) struct ForceConsts {
    pub(super) k: KernelConsts,
    pub(super) g: V3,
    pub(super) alpha: f64,
    /// 2αhc.
    pub(super) knu: f64,
    pub(super) eps_xsph: f64,
    /// 2ε (XSPH).
    pub(super) e2: f64,
    /// The largest boundary friction α (the per-particle α_b are in the
    /// boundary records); 0 = no friction term.
    pub(super) alpha_b: f64,
    /// h·c (times each boundary particle's α_b in the kernel).
    pub(super) knu_b: f64,
    pub(super) eta2: f64,
}
