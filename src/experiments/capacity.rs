//! `sph capacity`: the largest particle count that holds real time on a
//! scene at a given accuracy, measured (not extrapolated).
//!
//! The scene's geometry stays fixed and its resolution varies: spacing
//! dx = dx₀·(N₀/N)^(1/3), h = h_factor·dx. For each stiffness β the time
//! step is the stability bound of method.md §1's CFL criterion,
//! dt = k·cfl_max·h/(c + v_ref) with c = √(βγ/ρ₀) and v_ref = 2√(g·H) (the
//! front speed of an ideal dam break of height H, which bounds the flow's
//! speed). A step that exceeds a stability criterion (CFL, force) is split
//! into sub-steps, so the k in {1, 0.85, 0.7} that takes the fewest
//! sub-steps per simulated second at the scene's own resolution is used for
//! that β (a count, not a timing, so the choice is not noisy).
//! A point holds real time when the compute time per simulated second
//! (wall time in `Solver::step` over simulated time) is at most 1 over the
//! whole run. For each β the count is bisected (geometrically, to within
//! 10 %) between a count that holds and one that does not; the capacity is
//! the largest count that holds among the β whose mean density error at
//! that count is within the bound.

use super::progress::Progress;
use super::validate::RunStats;
use crate::scene::Scene;
use crate::solver::Solver;
use serde::Serialize;
use std::fmt::Write as _;

/// One measured point.
#[derive(Debug, Clone, Serialize)]
pub struct Point {
    pub threads: usize,
    pub stiffness_pa: f64,
    pub dt_s: f64,
    pub particles: usize,
    pub spacing_m: f64,
    /// Compute seconds per simulated second (≤ 1: real time).
    pub cost_s_per_s: f64,
    pub density_error_mean_pct: f64,
    pub substeps_max: u32,
    /// Sub-steps per simulated second.
    pub substeps_per_s: f64,
    /// The run was stopped early: its cost had passed 1.5.
    pub cut_short: bool,
}

/// The capacity for one thread count.
#[derive(Debug, Clone, Serialize)]
pub struct Capacity {
    pub threads: usize,
    /// Largest count that held real time within the error bound (0: none).
    pub particles: usize,
    pub stiffness_pa: f64,
    pub dt_s: f64,
    pub cost_s_per_s: f64,
    pub density_error_mean_pct: f64,
}

/// What `sph capacity` measures.
#[derive(Debug, Clone)]
pub struct Options {
    /// Simulated seconds per run [s].
    pub duration: f64,
    /// Bound on the mean density error [%].
    pub max_error_pct: f64,
    /// Factors on the scene's β to try.
    pub stiffness_factors: Vec<f64>,
    /// Thread counts to measure.
    pub threads: Vec<usize>,
    /// Repeats of each run; the median cost counts.
    pub repeats: usize,
}

/// Factors k on the CFL time step tried for each β.
const DT_FACTORS: [f64; 3] = [1.0, 0.85, 0.7];

/// The scene at `n` particles (about) and stiffness β, dt = k × its bound.
pub fn variant(base: &Scene, n: usize, beta: f64, k: f64, threads: usize) -> Scene {
    let mut s = base.clone();
    let n0 = base.particle_count().max(1) as f64;
    s.fluid.spacing = base.fluid.spacing * (n0 / n.max(1) as f64).cbrt();
    s.solver.stiffness = beta;
    s.solver.threads = threads;
    let h = s.solver.h_factor * s.fluid.spacing;
    let c = (beta * s.solver.exponent / s.solver.rest_density).sqrt();
    let g = nalgebra::Vector3::from(s.gravity).norm();
    let height = s
        .fluid
        .blocks
        .iter()
        .map(|b| b.max[2] - b.min[2])
        .fold(0.0, f64::max);
    let v_ref = 2.0 * (g * height).sqrt();
    s.solver.dt = k * s.solver.cfl_max * h / (c + v_ref);
    s
}

/// Runs one point: `repeats` runs of `duration`, the median cost.
fn measure(sc: &Scene, opt: &Options, may_cut: bool) -> anyhow::Result<Point> {
    let mut costs = Vec::new();
    let mut last = None;
    for _ in 0..opt.repeats.max(1) {
        let mut s = Solver::new(sc)?;
        let mut st = RunStats::start(&s);
        let mut cut = false;
        while s.time() < opt.duration - 1e-9 {
            st.step(&mut s);
            // A run already 1.5× slower than real time after 10 % of the
            // duration will not come back under 1: stop it.
            if may_cut && s.time() > 0.1 * opt.duration && st.wall_s > 1.5 * s.time() {
                cut = true;
                break;
            }
        }
        costs.push(st.wall_s / st.sim_s.max(1e-12));
        last = Some((st, cut));
        if cut {
            break;
        }
    }
    costs.sort_by(f64::total_cmp);
    let (st, cut) = last.expect("one run");
    Ok(Point {
        threads: sc.solver.threads,
        stiffness_pa: sc.solver.stiffness,
        dt_s: sc.solver.dt,
        particles: sc.particle_count(),
        spacing_m: sc.fluid.spacing,
        cost_s_per_s: costs[costs.len() / 2],
        density_error_mean_pct: st.density_error_mean_pct,
        substeps_max: st.substeps_max,
        substeps_per_s: st.substeps_total as f64 / st.sim_s.max(1e-12),
        cut_short: cut,
    })
}

/// Measures the capacity for each thread count; returns every point run
/// and the capacities. `progress` sees two stages: the dt factor of each β
/// ("calibrate", a known count of runs), then the bisection of every thread
/// count ("bisect", probes not known in advance), each probe noted with its
/// result.
pub fn run(
    base: &Scene,
    opt: &Options,
    progress: &dyn Progress,
) -> anyhow::Result<(Vec<Point>, Vec<Capacity>)> {
    let mut pts = Vec::new();
    let mut caps = Vec::new();
    let n0 = base.particle_count();
    // The dt factor of each β: fewest sub-steps per simulated second over a
    // whole run at the scene's resolution (counts do not depend on threads).
    let mut ks = Vec::new();
    progress.stage(
        "calibrate",
        (opt.stiffness_factors.len() * DT_FACTORS.len()) as u64,
        "runs",
    );
    for &f in &opt.stiffness_factors {
        let beta = base.solver.stiffness * f;
        let mut k = DT_FACTORS[0];
        let mut fewest = f64::INFINITY;
        for kk in DT_FACTORS {
            progress.note(&format!("β ×{f}, dt ×{kk}"));
            let p = measure(&variant(base, n0, beta, kk, 0), opt, false)?;
            progress.advance(1);
            if p.substeps_per_s < fewest {
                (fewest, k) = (p.substeps_per_s, kk);
            }
        }
        ks.push(k);
    }
    progress.stage("bisect", 0, "probes");
    for &threads in &opt.threads {
        let mut best: Option<Point> = None;
        for (&f, &k) in opt.stiffness_factors.iter().zip(&ks) {
            let beta = base.solver.stiffness * f;
            let (mut lo, mut hi) = (None::<Point>, None::<usize>);
            let mut n = n0;
            loop {
                let sc = variant(base, n, beta, k, threads);
                let p = measure(&sc, opt, true)?;
                progress.advance(1);
                progress.note(&format!(
                    "{threads} threads, β ×{f}: {} particles cost {:.2} s/s",
                    p.particles, p.cost_s_per_s
                ));
                let holds = p.cost_s_per_s <= 1.0;
                let within = p.density_error_mean_pct <= opt.max_error_pct;
                pts.push(p.clone());
                if !within {
                    // Finer resolution does not lower this β's error much:
                    // a point beyond the bound ends this β.
                    break;
                }
                if holds {
                    lo = Some(p);
                } else {
                    hi = Some(p.particles);
                }
                let lo_n = lo.as_ref().map_or(0, |p| p.particles);
                let next = match (lo_n, hi) {
                    (0, Some(h)) => h / 2,
                    (l, None) => l * 2,
                    (l, Some(h)) if (h as f64) / (l as f64) > 1.1 => {
                        ((l as f64) * (h as f64)).sqrt() as usize
                    }
                    _ => break,
                };
                // The lattice rounds counts: stop when the next request
                // lands on a count already measured.
                let got = variant(base, next, beta, k, threads).particle_count();
                if got < 8 || got == lo_n || Some(got) == hi || got == sc.particle_count() {
                    break;
                }
                n = next;
            }
            if let Some(p) = lo {
                if best.as_ref().is_none_or(|b| p.particles > b.particles) {
                    best = Some(p);
                }
            }
        }
        caps.push(match best {
            Some(p) => Capacity {
                threads,
                particles: p.particles,
                stiffness_pa: p.stiffness_pa,
                dt_s: p.dt_s,
                cost_s_per_s: p.cost_s_per_s,
                density_error_mean_pct: p.density_error_mean_pct,
            },
            None => Capacity {
                threads,
                particles: 0,
                stiffness_pa: 0.0,
                dt_s: 0.0,
                cost_s_per_s: 0.0,
                density_error_mean_pct: 0.0,
            },
        });
    }
    Ok((pts, caps))
}

/// Markdown tables: every point, then the capacities.
pub fn table(pts: &[Point], caps: &[Capacity]) -> String {
    let mut s = String::new();
    s.push_str("| threads | β [Pa] | dt [ms] | particles | cost [s/s] | mean density error [%] | max sub-steps | sub-steps per s | cut short |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|\n");
    for p in pts {
        let _ = writeln!(
            s,
            "| {} | {:.0} | {:.3} | {} | {:.3} | {:.3} | {} | {:.0} | {} |",
            p.threads,
            p.stiffness_pa,
            p.dt_s * 1e3,
            p.particles,
            p.cost_s_per_s,
            p.density_error_mean_pct,
            p.substeps_max,
            p.substeps_per_s,
            if p.cut_short { "yes" } else { "" }
        );
    }
    s.push('\n');
    s.push_str("| threads | real-time capacity [particles] | β [Pa] | dt [ms] | cost [s/s] | mean density error [%] |\n");
    s.push_str("|---|---|---|---|---|---|\n");
    for c in caps {
        let _ = writeln!(
            s,
            "| {} | {} | {:.0} | {:.3} | {:.3} | {:.3} |",
            c.threads,
            c.particles,
            c.stiffness_pa,
            c.dt_s * 1e3,
            c.cost_s_per_s,
            c.density_error_mean_pct
        );
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The variant keeps the geometry, scales the count by the requested
    /// factor (to lattice rounding: within 15 % for the 8000-particle
    /// dam break) and puts dt at the CFL bound: dt·(c + v_ref)/h = cfl_max.
    #[test]
    fn variant_scales_count_and_sets_dt_at_the_bound() {
        let base = Scene::builtin("dam_break").unwrap();
        let v = variant(&base, 4000, 30000.0, 1.0, 1);
        let n = v.particle_count() as f64;
        assert!((n / 4000.0 - 1.0).abs() < 0.15, "{n}");
        assert_eq!(v.container.max, base.container.max);
        let h = v.solver.h_factor * v.fluid.spacing;
        let c = (30000.0f64 * 7.0 / 1000.0).sqrt();
        let v_ref = 2.0 * (9.81f64 * 1.0).sqrt();
        let cfl = v.solver.dt * (c + v_ref) / h;
        assert!(
            (cfl - v.solver.cfl_max).abs() < 1e-3 * v.solver.cfl_max,
            "{cfl}"
        );
    }
}
