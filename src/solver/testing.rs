//! Hooks for tests that must put the solver in states no valid input
//! produces (a non-finite velocity, to exercise the quarantine).

use super::{Isa, Solver};

/// Runs the pair loops on build `isa` from now on (it must be one of
/// `Isa::available()`).
pub fn set_isa(s: &mut Solver, isa: Isa) {
    assert!(Isa::available().contains(&isa), "{isa:?} not on this CPU");
    s.isa = isa;
}

/// Stores the neighbour lists as 32-bit indices from the next build on
/// (`wide`), instead of 16-bit offsets where a chunk's span allows.
pub fn set_wide_lists(s: &mut Solver, wide: bool) {
    s.wide_lists = wide;
    s.nl.valid = false;
}

/// Sets every component of particle `i`'s velocity to `v`.
pub fn poison_velocity(s: &mut Solver, i: usize, v: f64) {
    s.fluid.vel[i] = nalgebra::Vector3::repeat(v);
}

/// Moves every fluid particle to `place(id)` (any point, even on top of
/// another particle), at rest, and recomputes density and pressure.
pub fn place_particles(s: &mut Solver, place: impl Fn(u32) -> nalgebra::Vector3<f64>) {
    let f = &mut s.fluid;
    for i in 0..f.len() {
        f.pos[i] = place(f.id[i]);
        f.vel[i] = nalgebra::Vector3::zeros();
    }
    s.nl.valid = false;
    s.compute_density_only();
}
