//! `sph bench`: times the solver on a scene. Each repeat builds a fresh
//! solver, runs untimed warm-up steps, then times `steps` steps; the figures
//! are medians over the repeats (and min/max as the spread), so every repeat
//! measures the same simulated interval.

use crate::scene::{Aabb, Scene};
use crate::solver::{PhaseTimes, Solver};
use serde::Serialize;
use std::time::Instant;

/// What to run.
#[derive(Debug, Clone)]
pub struct BenchOptions {
    /// Timed steps per repeat.
    pub steps: usize,
    /// Untimed steps before each timed run.
    pub warmup: usize,
    /// Timed runs (each from a fresh solver).
    pub repeats: usize,
    /// Worker threads (0 = all cores).
    pub threads: usize,
    /// If set: scale the container and fluid blocks (same spacing and
    /// solver settings) to about this many fluid particles.
    pub particles: Option<usize>,
}

impl Default for BenchOptions {
    fn default() -> Self {
        BenchOptions {
            steps: 300,
            warmup: 20,
            repeats: 5,
            threads: 0,
            particles: None,
        }
    }
}

/// The measured figures (`sph bench --json` prints this on one line).
#[derive(Debug, Clone, Serialize)]
pub struct BenchResult {
    pub scene: String,
    /// Fluid particles (mean over the timed steps).
    pub particles: usize,
    pub threads: usize,
    /// Timed steps per repeat.
    pub steps: usize,
    pub warmup_steps: usize,
    pub repeats: usize,
    /// Median over repeats of the wall time per step [ms].
    pub ms_per_step_median: f64,
    pub ms_per_step_min: f64,
    pub ms_per_step_max: f64,
    /// (max − min) / median [%].
    pub spread_pct: f64,
    /// Fluid particle-steps per second at the median.
    pub particle_steps_per_s: f64,
    /// Median over repeats of each phase's mean time per step [ms].
    pub phases_ms: PhaseTimes,
    /// Mean over the timed steps of the mean compression [% of ρ0].
    pub density_error_mean_pct: f64,
    /// Max over the timed steps of the max compression [% of ρ0].
    pub density_error_max_pct: f64,
    /// Neighbour-list builds per timed step (Verlet reuse: < 1).
    pub rebuilds_per_step: f64,
    /// Peak resident memory of the process (VmHWM) [MiB].
    pub peak_rss_mb: f64,
    /// Peak RSS divided by the particle count [bytes].
    pub peak_rss_bytes_per_particle: f64,
    /// Boundary (wall and tool) particles.
    pub boundary_particles: usize,
    /// Heap the solver holds at the end of the last repeat, by owner,
    /// divided by the fluid particle count [bytes] (`Solver::heap_bytes`).
    pub heap_bytes_per_particle: std::collections::BTreeMap<String, f64>,
}

/// Peak resident set size of this process [bytes], from /proc/self/status
/// (0 where unavailable).
pub fn peak_rss_bytes() -> u64 {
    let Ok(s) = std::fs::read_to_string("/proc/self/status") else {
        return 0;
    };
    s.lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next()?.parse::<u64>().ok())
        .map(|kb| kb * 1024)
        .unwrap_or(0)
}

/// The scene with its container and fluid blocks scaled about the origin
/// by the same factor, so it holds about `n` particles at the same spacing
/// (as `dam_break_27k` is `dam_break` scaled by 1.5).
pub fn scaled_scene(scene: &Scene, n: usize) -> Scene {
    let n0 = scene.particle_count().max(1);
    let f = (n as f64 / n0 as f64).cbrt();
    let scale = |b: &Aabb| Aabb {
        min: b.min.map(|x| x * f),
        max: b.max.map(|x| x * f),
    };
    let mut s = scene.clone();
    s.container = scale(&scene.container);
    // Round each block to whole spacings so the count is as intended.
    let dx = scene.fluid.spacing;
    s.fluid.blocks = scene
        .fluid
        .blocks
        .iter()
        .map(|b| {
            let mut sb = scale(b);
            for a in 0..3 {
                let len = ((sb.max[a] - sb.min[a]) / dx).round().max(1.0) * dx;
                sb.max[a] = (sb.min[a] + len).min(s.container.max[a]);
            }
            sb
        })
        .collect();
    s.name = format!("{}@{}", scene.name, s.particle_count());
    s
}

fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(|a, b| a.total_cmp(b));
    let n = s.len();
    if n == 0 {
        0.0
    } else if n % 2 == 1 {
        s[n / 2]
    } else {
        0.5 * (s[n / 2 - 1] + s[n / 2])
    }
}

/// Runs the benchmark.
pub fn run(scene: &Scene, opt: &BenchOptions) -> anyhow::Result<BenchResult> {
    anyhow::ensure!(opt.steps > 0, "--steps must be at least 1");
    anyhow::ensure!(opt.repeats > 0, "--repeats must be at least 1");
    let mut sc = match opt.particles {
        Some(n) => scaled_scene(scene, n),
        None => scene.clone(),
    };
    sc.solver.threads = opt.threads;
    let mut ms = Vec::new();
    let mut phases: Vec<PhaseTimes> = Vec::new();
    let mut particles = 0.0;
    let mut err_mean = 0.0;
    let mut err_max: f64 = 0.0;
    let mut threads = 0;
    let mut rebuilds = 0;
    let mut heap = Vec::new();
    let mut boundary_particles = 0;
    for _ in 0..opt.repeats {
        let mut s = Solver::new(&sc)?;
        threads = s.threads();
        for _ in 0..opt.warmup {
            s.step()?;
        }
        let mut ph = PhaseTimes::default();
        let mut count = 0usize;
        let mut em = 0.0;
        let b0 = s.neighbour_rebuilds();
        let t0 = Instant::now();
        for _ in 0..opt.steps {
            let r = s.step()?;
            ph.add(&r.phases);
            count += r.particles;
            em += r.density_error_mean_pct;
            err_max = err_max.max(r.density_error_max_pct);
        }
        let wall = t0.elapsed().as_secs_f64() * 1e3;
        rebuilds += s.neighbour_rebuilds() - b0;
        heap = s.heap_bytes();
        boundary_particles = s.boundary_positions().len();
        ph.scale(1.0 / opt.steps as f64);
        ms.push(wall / opt.steps as f64);
        phases.push(ph);
        particles = count as f64 / opt.steps as f64;
        err_mean += em / opt.steps as f64;
    }
    let med = median(&ms);
    let pick = |f: fn(&PhaseTimes) -> f64| median(&phases.iter().map(f).collect::<Vec<_>>());
    let phases_ms = PhaseTimes {
        neighbours: pick(|p| p.neighbours),
        density: pick(|p| p.density),
        forces: pick(|p| p.forces),
        boundaries: pick(|p| p.boundaries),
        integration: pick(|p| p.integration),
        total: pick(|p| p.total),
    };
    let min = ms.iter().copied().fold(f64::INFINITY, f64::min);
    let max = ms.iter().copied().fold(0.0, f64::max);
    let rss = peak_rss_bytes() as f64;
    Ok(BenchResult {
        scene: sc.name.clone(),
        particles: particles.round() as usize,
        threads,
        steps: opt.steps,
        warmup_steps: opt.warmup,
        repeats: opt.repeats,
        ms_per_step_median: med,
        ms_per_step_min: min,
        ms_per_step_max: max,
        spread_pct: 100.0 * (max - min) / med,
        particle_steps_per_s: particles / (med * 1e-3),
        phases_ms,
        density_error_mean_pct: err_mean / opt.repeats as f64,
        density_error_max_pct: err_max,
        rebuilds_per_step: rebuilds as f64 / (opt.steps * opt.repeats) as f64,
        peak_rss_mb: rss / (1024.0 * 1024.0),
        peak_rss_bytes_per_particle: rss / particles.max(1.0),
        boundary_particles,
        heap_bytes_per_particle: heap
            .into_iter()
            .map(|(k, v)| (k.to_string(), v as f64 / particles.max(1.0)))
            .collect(),
    })
}

/// Human-readable report.
pub fn print(r: &BenchResult) {
    println!("scene               {}", r.scene);
    println!("particles           {}", r.particles);
    println!("threads             {}", r.threads);
    println!(
        "steps               {} timed × {} repeats (after {} warm-up)",
        r.steps, r.repeats, r.warmup_steps
    );
    println!(
        "ms per step         median {:.3} (min {:.3}, max {:.3}, spread {:.1} %)",
        r.ms_per_step_median, r.ms_per_step_min, r.ms_per_step_max, r.spread_pct
    );
    println!("particle-steps/s    {:.3e}", r.particle_steps_per_s);
    let p = &r.phases_ms;
    println!(
        "phases [ms/step]    neighbours {:.3}, density {:.3}, forces {:.3}, boundaries {:.3}, integration {:.3}",
        p.neighbours, p.density, p.forces, p.boundaries, p.integration
    );
    println!(
        "density error       mean {:.3} %, max {:.3} %",
        r.density_error_mean_pct, r.density_error_max_pct
    );
    println!("list rebuilds       {:.3} per step", r.rebuilds_per_step);
    println!(
        "peak RSS            {:.1} MiB ({:.0} bytes/particle)",
        r.peak_rss_mb, r.peak_rss_bytes_per_particle
    );
    let heap: Vec<String> = r
        .heap_bytes_per_particle
        .iter()
        .map(|(k, v)| format!("{k} {v:.0}"))
        .collect();
    println!(
        "solver heap         {} [bytes/particle; {} boundary particles]",
        heap.join(", "),
        r.boundary_particles
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scaled_scene_hits_the_count() {
        let s = Scene::builtin("dam_break").unwrap();
        let t = scaled_scene(&s, 27_000);
        assert_eq!(t.particle_count(), 27_000);
        assert!(t.validate().is_ok());
        let u = scaled_scene(&s, 1000);
        assert_eq!(u.particle_count(), 1000);
    }

    #[test]
    fn median_of_even_and_odd() {
        assert_eq!(median(&[3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&[4.0, 1.0, 2.0, 3.0]), 2.5);
    }
}
