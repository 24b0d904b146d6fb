//! The "spiky" smoothing kernel of Müller et al. 2003, normalised in 3-D:
//! method.md eq (2). `h` is the support radius: w = 0 from r = h on.

use nalgebra::Vector3;
use std::f64::consts::PI;

/// The normalisation 15/(π h³) of w: w(r, h) = this · (1 − r/h)³. The one
/// home of the kernel's constants: the solver's pair loops take theirs
/// from here and `dw_coefficient`.
#[inline]
pub fn w_coefficient(h: f64) -> f64 {
    15.0 / (PI * h * h * h)
}

/// The coefficient −45/(π h⁴) of dw/dr = this · (1 − r/h)².
#[inline]
pub fn dw_coefficient(h: f64) -> f64 {
    -45.0 / (PI * h * h * h * h)
}

/// Kernel value w(r, h) = 15/(π h³) · (1 − r/h)³ for 0 ≤ r < h, else 0.
#[inline]
pub fn w(r: f64, h: f64) -> f64 {
    if r >= h {
        return 0.0;
    }
    let q = 1.0 - r / h;
    w_coefficient(h) * q * q * q
}

/// Radial derivative dw/dr = −45/(π h⁴) · (1 − r/h)² for 0 ≤ r < h, else 0.
#[inline]
pub fn dw_dr(r: f64, h: f64) -> f64 {
    if r >= h {
        return 0.0;
    }
    let q = 1.0 - r / h;
    dw_coefficient(h) * q * q
}

/// Distance below which the gradient direction is undefined (coincident
/// particles); the gradient is taken as zero there, by symmetry.
pub const R_EPS: f64 = 1e-12;

/// Gradient with respect to x_i of w(|x_i − x_j|, h), given d = x_i − x_j.
/// Points from i towards j (dw/dr < 0). Zero for coincident points.
#[inline]
pub fn grad_w(d: &Vector3<f64>, h: f64) -> Vector3<f64> {
    let r = d.norm();
    if r < R_EPS || r >= h {
        return Vector3::zeros();
    }
    d * (dw_dr(r, h) / r)
}

/// Σ_k f(|k·dx|) over the points k ∈ ℤ³ of a cubic lattice of spacing `dx`
/// within the support h (and a margin), including k = 0.
fn lattice_fold(dx: f64, h: f64, f: impl Fn(f64) -> f64) -> f64 {
    let n = (h / dx).ceil() as i64 + 1;
    let mut s = 0.0;
    for i in -n..=n {
        for j in -n..=n {
            for k in -n..=n {
                s += f(dx * ((i * i + j * j + k * k) as f64).sqrt());
            }
        }
    }
    s
}

/// Σ_k w(|k·dx|, h) over an infinite cubic lattice of spacing `dx` (k ∈ ℤ³,
/// including k = 0). The rest mass of a lattice particle is ρ0 / this sum,
/// so that the summed density of the initial block is ρ0 (method.md §1).
pub fn lattice_sum(dx: f64, h: f64) -> f64 {
    lattice_fold(dx, h, |r| w(r, h))
}

/// Σ_k w over a square 2-D lattice of spacing `dx` in a plane (k ∈ ℤ²).
pub fn plane_lattice_sum(dx: f64, h: f64) -> f64 {
    let n = (h / dx).ceil() as i64 + 1;
    let mut s = 0.0;
    for i in -n..=n {
        for j in -n..=n {
            s += w(dx * ((i * i + j * j) as f64).sqrt(), h);
        }
    }
    s
}

/// Gain of the discrete symmetric pressure gradient on the initial lattice:
/// for a linear pressure field and rest-mass particles (m = ρ0 / lattice_sum),
/// eq (4) returns K·(−∇P/ρ0) with K = −Σ_k r_k w'(r_k) / (3 Σ_k w(r_k)).
/// K ≠ 1 for the spiky kernel at h = 2 dx (about 0.75); the solver divides
/// its pressure forces by K so a resting column carries ρ0·g·depth.
pub fn gradient_gain(dx: f64, h: f64) -> f64 {
    -lattice_fold(dx, h, |r| r * dw_dr(r, h)) / (3.0 * lattice_sum(dx, h))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// ∫ w dV = 1: radial quadrature ∫₀ʰ w(r) 4πr² dr with composite Simpson
    /// on 20 000 intervals; the integrand is a polynomial of degree 5, so the
    /// quadrature error is far below the 1e-4 the method asks for.
    #[test]
    fn kernel_integrates_to_one() {
        for &h in &[0.01, 0.1, 0.15, 1.0, 3.0] {
            let n = 20_000;
            let dr = h / n as f64;
            let f = |r: f64| w(r, h) * 4.0 * PI * r * r;
            let mut s = f(0.0) + f(h);
            for k in 1..n {
                s += f(k as f64 * dr) * if k % 2 == 1 { 4.0 } else { 2.0 };
            }
            let integral = s * dr / 3.0;
            assert!((integral - 1.0).abs() < 1e-4, "h={h}: ∫w = {integral}");
        }
    }

    /// Same identity by a 3-D Cartesian midpoint quadrature (independent of
    /// the radial formula); the cusp at r=0 limits accuracy to about 1e-3 at
    /// 120³ cells, so the bound here is 2e-3.
    #[test]
    fn kernel_integrates_to_one_cartesian() {
        let h = 0.2;
        let n = 120;
        let d = 2.0 * h / n as f64;
        let mut s = 0.0;
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let p = Vector3::new(
                        -h + (i as f64 + 0.5) * d,
                        -h + (j as f64 + 0.5) * d,
                        -h + (k as f64 + 0.5) * d,
                    );
                    s += w(p.norm(), h);
                }
            }
        }
        let integral = s * d * d * d;
        assert!((integral - 1.0).abs() < 2e-3, "∫w = {integral}");
    }

    #[test]
    fn kernel_vanishes_from_h_on() {
        let h = 0.1;
        assert_eq!(w(h, h), 0.0);
        assert_eq!(w(1.5 * h, h), 0.0);
        assert_eq!(dw_dr(h, h), 0.0);
        assert_eq!(grad_w(&Vector3::new(h, 0.0, 0.0), h), Vector3::zeros());
        assert!(w(h * (1.0 - 1e-9), h) >= 0.0);
    }

    /// Lattice sum at h = 2 dx: method.md §1 quotes about 1.236/dx³.
    #[test]
    fn lattice_sum_matches_method_note() {
        let dx = 0.05;
        let s = lattice_sum(dx, 2.0 * dx) * dx.powi(3);
        assert!((s - 1.236).abs() < 0.002, "lattice sum · dx³ = {s}");
    }

    /// K from its definition, against a direct evaluation of the symmetric
    /// pressure sum for P = G·x on the lattice (independent code path).
    #[test]
    fn gradient_gain_matches_direct_sum() {
        let dx = 0.05;
        let h = 0.1;
        let m = 1.0 / lattice_sum(dx, h); // ρ0 = 1
        let g = Vector3::new(0.3, -0.2, 1.0);
        let mut a = Vector3::zeros();
        for i in -3i64..=3 {
            for j in -3i64..=3 {
                for k in -3i64..=3 {
                    let xj = Vector3::new(i as f64, j as f64, k as f64) * dx;
                    // x_i = 0, P_i = 0, P_j = G·x_j
                    a -= grad_w(&(-xj), h) * (m * g.dot(&xj));
                }
            }
        }
        let kk = gradient_gain(dx, h);
        assert!((a + g * kk).norm() < 1e-9 * g.norm(), "a = {a}, K = {kk}");
        assert!(kk > 0.5 && kk < 1.0);
    }

    proptest::proptest! {
        /// ∇w against central finite differences of w in each coordinate.
        /// Step 1e-6·h; the tolerance (1e-5 relative to the gradient scale
        /// 45/(π h⁴)) covers the O(e²) truncation and rounding. Points are
        /// kept 1e-3·h away from r = 0 and r = h, where w is not smooth.
        #[test]
        fn gradient_matches_finite_differences(
            x in -1.0f64..1.0, y in -1.0f64..1.0, z in -1.0f64..1.0, h in 0.01f64..2.0
        ) {
            let d = Vector3::new(x, y, z) * h;
            let r = d.norm();
            proptest::prop_assume!(r > 1e-3 * h && r < h * (1.0 - 1e-3));
            let g = grad_w(&d, h);
            let e = 1e-6 * h;
            let scale = -dw_coefficient(h);
            for a in 0..3 {
                let mut p = d;
                let mut m = d;
                p[a] += e;
                m[a] -= e;
                let fd = (w(p.norm(), h) - w(m.norm(), h)) / (2.0 * e);
                proptest::prop_assert!((fd - g[a]).abs() < 1e-5 * scale,
                    "axis {} fd {} grad {}", a, fd, g[a]);
            }
        }
    }
}
