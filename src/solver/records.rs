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

/// Four f32 on a 16-byte boundary: one fluid particle's record in the
/// pair loops' fluid rows.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
#[repr(C, align(16))]
pub(super) struct R4f(pub(super) [f32; 4]);

/// The fluid in the layout of the pair loops' fluid rows, in f32 (issue
/// 19: twice the lanes of f64 per instruction, and half the bytes), with
/// one phantom entry at the end: `a` = (x, y, z relative to `origin`,
/// m/S_m), `b` = (vx, vy, vz, P/ρ²/K/S_p), `rho` = ρ/S_m. Positions
/// relative to the container's centre round by at most 2⁻²⁴ of the
/// distance to it. The scales S_m (`mass_scale`) and S_p (`pk_scale`) are
/// powers of two, so scaling is exact, chosen to keep the f32 values near 1
/// whatever the scene's units (a rest density of 1e-30 or 1e30 is valid).
/// `pk` is P/ρ²/K in f64 (unscaled), for the boundary rows, which stay in
/// f64 so that the tools' wrench is the exact negative of their force on
/// the fluid. (No list entry points at the phantom: the lanes past a row's
/// end read real records with their mass set to 0, `Lanes::load8`.)
#[derive(Debug, Clone)]
pub(super) struct FluidRecs {
    pub(super) a: Vec<R4f>,
    pub(super) b: Vec<R4f>,
    pub(super) rho: Vec<f32>,
    pub(super) pk: Vec<f64>,
    /// The container's centre [m].
    pub(super) origin: V3,
    /// S_m [kg]: the rest mass's nearest power of two.
    pub(super) mass_scale: f64,
    /// S_p [m⁵/(kg·s²)]: a power of two near β/ρ0²/K, set by each density
    /// pass.
    pub(super) pk_scale: f64,
}

/// The power of two nearest `x` (1 for a non-finite or non-positive `x`).
pub(super) fn power_of_two_near(x: f64) -> f64 {
    if x.is_finite() && x > 0.0 {
        2f64.powi((x.log2().round() as i32).clamp(-1000, 1000))
    } else {
        1.0
    }
}

impl FluidRecs {
    /// Empty records for positions relative to `origin` and masses near
    /// `rest_mass`.
    pub(super) fn new(origin: V3, rest_mass: f64) -> FluidRecs {
        FluidRecs {
            a: Vec::new(),
            b: Vec::new(),
            rho: Vec::new(),
            pk: Vec::new(),
            origin,
            mass_scale: power_of_two_near(rest_mass),
            pk_scale: 1.0,
        }
    }
    /// Records for `n` particles and the phantom.
    pub(super) fn resize(&mut self, n: usize) {
        self.a.resize(n + 1, R4f::default());
        self.b.resize(n + 1, R4f::default());
        self.rho.resize(n + 1, 0.0);
        self.pk.resize(n, 0.0);
        let far = PHANTOM_POS as f32;
        self.a[n] = R4f([far, far, far, 0.0]);
        self.b[n] = R4f::default();
        self.rho[n] = 1.0;
    }
    /// Records addressable by list indices (the particles and the phantom).
    pub(super) fn len(&self) -> usize {
        self.a.len()
    }
    /// Writes every particle's position record; `resize` first.
    pub(super) fn write_positions(&mut self, pos: &[V3], mass: &[f64]) {
        let (o, inv_sm) = (self.origin, 1.0 / self.mass_scale);
        for ((r, p), m) in self.a.iter_mut().zip(pos).zip(mass) {
            *r = R4f::position(o, p, m * inv_sm);
        }
    }
}

impl R4f {
    /// Position `p` relative to `origin`, and the scaled mass `m`, as a
    /// record.
    #[inline(always)]
    pub(super) fn position(origin: V3, p: &V3, m: f64) -> R4f {
        let d = p - origin;
        R4f([d.x as f32, d.y as f32, d.z as f32, m as f32])
    }
}

/// The boundary in the layout of the pair loops' boundary rows (f64), with
/// one phantom entry at the end: `a` = (x, y, z, Ψ), `b` = (vx, vy, vz, α_b),
/// α_b the particle's friction α (`boundary_friction`, or `floor_friction`
/// on the floor).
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
