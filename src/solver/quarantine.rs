//! Non-finite state found at the start of a step, restored before the
//! step runs. The same pass writes the kernels' position records and
//! measures the lists' displacement, so the step needs no pass of its own
//! for either.

use super::records::R4f;
use super::{Solver, CHUNK, V3};
use rayon::prelude::*;

impl Solver {
    /// Quarantines non-finite state that entered between steps (through the
    /// public API or the adaptation): a non-finite velocity becomes zero, a
    /// non-finite position coordinate the container's centre on that axis,
    /// a non-finite mass is impossible by construction and is not touched.
    /// The same pass measures the fluid's largest displacement from the
    /// lists' build positions, which the first sub-step's list validity test
    /// then uses instead of a pass of its own (`disp_hint`).
    /// Returns (particles fixed, max fluid speed, max acceleration magnitude
    /// of the last force pass).
    pub(super) fn quarantine_state(&mut self) -> (usize, f64, f64) {
        let mid = (self.lo + self.hi) * 0.5;
        let (origin, inv_sm) = (self.fsoa.origin, 1.0 / self.fsoa.mass_scale);
        let f = &mut self.fluid;
        let (pos, vel, mass) = (&mut f.pos, &mut f.vel, &f.mass);
        let n_all = pos.len();
        let refp = &self.nl.pos32;
        let with_disp = refp.len() == n_all;
        // NaN → infinite: rebuild.
        let nan_inf = |d2: f64| if d2.is_nan() { f64::INFINITY } else { d2 };
        // One chunk: (fixed, max |v|², max displacement²), a count and
        // maxima, so any reduction order gives the same result; and the
        // kernels' position records (x, y, z, m) if `r_c` is given.
        let body = |c: usize, p_c: &mut [V3], v_c: &mut [V3], r_c: Option<&mut [R4f]>| {
            let (mut n, mut v2m, mut d2m) = (0usize, 0.0f64, 0.0f64);
            for (k, (p, v)) in p_c.iter_mut().zip(v_c.iter_mut()).enumerate() {
                let mut bad = false;
                if !v.iter().all(|x| x.is_finite()) {
                    *v = V3::zeros();
                    bad = true;
                }
                for a in 0..3 {
                    if !p[a].is_finite() {
                        p[a] = mid[a];
                        bad = true;
                    }
                }
                n += bad as usize;
                v2m = v2m.max(v.norm_squared());
                if with_disp {
                    let [x, y, z] = refp.get(c * CHUNK + k);
                    let d = *p - V3::new(x as f64, y as f64, z as f64);
                    d2m = d2m.max(nan_inf(d.norm_squared()));
                }
            }
            if let Some(r_c) = r_c {
                let m_c = &mass[c * CHUNK..c * CHUNK + p_c.len()];
                for ((r, p), m) in r_c.iter_mut().zip(p_c.iter()).zip(m_c) {
                    *r = R4f::position(origin, p, m * inv_sm);
                }
            }
            (n, v2m, d2m)
        };
        let max3 =
            |x: (usize, f64, f64), y: (usize, f64, f64)| (x.0 + y.0, x.1.max(y.1), x.2.max(y.2));
        // The records are written here when they are sized for these
        // particles; the density pass then skips its own pass over them.
        let with_recs = n_all > 0 && self.fsoa.len() == n_all + 1;
        let recs = &mut self.fsoa.a;
        let (n, v2, d2) = self.pool.install(|| {
            let pv = pos
                .par_chunks_mut(CHUNK)
                .zip(vel.par_chunks_mut(CHUNK))
                .enumerate();
            if with_recs {
                pv.zip(recs[..n_all].par_chunks_mut(CHUNK))
                    .map(|((c, (p_c, v_c)), r_c)| body(c, p_c, v_c, Some(r_c)))
                    .reduce(|| (0, 0.0, 0.0), max3)
            } else {
                pv.map(|(c, (p_c, v_c))| body(c, p_c, v_c, None))
                    .reduce(|| (0, 0.0, 0.0), max3)
            }
        });
        self.disp_hint = with_disp.then_some(d2);
        self.records_fresh = with_recs;
        (n, v2.sqrt(), self.amax)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    fn solver(extra: &str) -> Solver {
        let text = format!(
            "name: t\ncontainer: {{min: [0,0,0], max: [0.6,0.4,0.6]}}\nfluid:\n  spacing: 0.04\n  blocks:\n    - {{min: [0,0,0], max: [0.32,0.4,0.32]}}\n{extra}"
        );
        Solver::new(&Scene::from_yaml(&text, "t").unwrap()).unwrap()
    }

    /// A step refused by the CFL check has already run the quarantine
    /// pass, which wrote the kernel records and measured displacements for
    /// that step only. Regression: nothing of it may be used later, after
    /// the particles changed (here a mass, as the adaptation changes them
    /// between steps).
    #[test]
    fn refused_step_leaves_no_stale_records_or_displacement() {
        let mut s = solver("solver: {dt: 0.05, max_substeps: 2}\n");
        assert!(s.step().is_err());
        assert!(s.disp_hint.is_none() && !s.records_fresh);
        s.fluid.mass[0] *= 2.0;
        s.density_pass();
        let scaled = s.fluid.mass[0] / s.fsoa.mass_scale;
        assert_eq!(s.fsoa.a[0].0[3], scaled as f32);
    }

    /// The quarantine pass writes the kernel records the density pass would
    /// have written (the same bits), and its displacement equals the list
    /// test's own measurement.
    #[test]
    fn quarantine_pass_records_match_the_density_pass() {
        let mut s = solver("");
        for _ in 0..5 {
            s.step().unwrap();
        }
        s.quarantine_state();
        assert!(s.records_fresh);
        let from_quarantine = s.fsoa.a.clone();
        let hint = s.disp_hint.expect("lists built");
        s.records_fresh = false;
        s.density_pass();
        assert_eq!(s.fsoa.a, from_quarantine);
        // lists_valid with and without the hint agree.
        assert_eq!(s.lists_valid(Some(hint)), s.lists_valid(None));
    }
}
