//! The gradient gain of the settled `hydrostatic` column's packing
//! against the cubic lattice's (docs/forces.md, "Each particle's own
//! gain"): after 2 s, for each fluid particle at least h from the walls and
//! the surface, K_i = Σ_j (m_j/ρ_i)·(−r_ij·w'(r_ij))/3 over its fluid
//! neighbours, averaged in eight depth bands, over the lattice's K; and the
//! lattice's K at spacings compressed by 0.5–3 %, which is what compression
//! alone would do to it.
//!
//! `cargo run --release --example packing_gain`

use adaptive_sph::{kernel, Scene, Solver};

fn main() {
    let scene = Scene::builtin("hydrostatic").expect("built-in");
    let mut s = Solver::new(&scene).expect("valid");
    for _ in 0..(2.0 / s.params().dt).round() as usize {
        s.step().expect("the column settles");
    }
    let (lo, hi) = s.container();
    let (h, k, rho0) = (s.h(), s.gradient_gain(), s.params().rest_density);
    let f = s.fluid();
    let top = f.pos.iter().map(|p| p.z).fold(f64::MIN, f64::max);
    let bands = 8;
    let mut acc = vec![(0.0, 0.0, 0usize); bands];
    for (i, p) in f.pos.iter().enumerate() {
        let inside = (0..2).all(|a| p[a] > lo[a] + h && p[a] < hi[a] - h);
        if !inside || p.z < lo.z + h || p.z > top - h {
            continue;
        }
        // All pairs: 2000 particles, a one-off measurement.
        let g: f64 = (0..f.len())
            .filter(|&j| j != i)
            .map(|j| {
                let r = (p - f.pos[j]).norm();
                if r < h {
                    f.mass[j] * -r * kernel::dw_dr(r, h)
                } else {
                    0.0
                }
            })
            .sum();
        let b = (((top - p.z) / (top - lo.z) * bands as f64) as usize).min(bands - 1);
        acc[b].0 += g / (3.0 * f.density[i]);
        acc[b].1 += f.density[i];
        acc[b].2 += 1;
    }
    println!("settled column, lattice K = {k:.5}");
    println!("{:>5} {:>6} {:>8} {:>9}", "band", "n", "K_i/K", "rho/rho0");
    for (b, &(ki, rho, n)) in acc.iter().enumerate().filter(|(_, a)| a.2 > 0) {
        let n_f = n as f64;
        println!("{b:5} {n:6} {:8.4} {:9.4}", ki / n_f / k, rho / n_f / rho0);
    }
    println!("cubic lattice, compressed by c: K(c)/K(0)");
    let dx = s.spacing();
    for c in [0.005, 0.01, 0.016, 0.02, 0.03] {
        let dxc = dx / (1.0f64 + c).powf(1.0 / 3.0);
        println!(
            "  c = {c:5.3}: {:.4}",
            kernel::gradient_gain(dxc, h) / kernel::gradient_gain(dx, h)
        );
    }
}
