//! One point of `sph capacity`, phase by phase: `dam_break` scaled to about
//! `n` particles at stiffness `beta` [Pa], dt at its bound, on `threads`
//! threads, for 1 simulated second. Every 0.1 s it prints the cost, the
//! list rebuilds per sub-step and each phase's ms per sub-step; at the end,
//! the time of one grid sort (`CellGrid::build`) of the final positions at
//! the lists' cell size, the median of 200.
//! `cargo run --release --example capacity_point -- [n=6859] [beta=40000] [threads=2]`
use adaptive_sph::experiments::capacity;
use adaptive_sph::grid::CellGrid;
use adaptive_sph::{Scene, Solver};
use clap::Parser;
use std::time::Instant;

#[derive(Parser)]
struct Args {
    /// Fluid particles.
    #[arg(default_value_t = 6859)]
    n: usize,
    /// Stiffness β [Pa].
    #[arg(default_value_t = 40000.0)]
    beta: f64,
    /// Solver threads.
    #[arg(default_value_t = 2)]
    threads: usize,
}

fn main() {
    let Args { n, beta, threads } = Args::parse();
    let base = Scene::builtin("dam_break").expect("built-in scene");
    let sc = capacity::variant(&base, n, beta, 1.0, threads);
    let mut s = Solver::new(&sc).expect("valid scene");
    println!(
        "{} particles, dt {:.4} ms",
        s.fluid().len(),
        sc.solver.dt * 1e3
    );
    // [neighbours, density, forces, integration, total] in ms, summed.
    let mut ph = [0.0f64; 5];
    let (mut wall, mut subs) = (0.0, 0u64);
    let mut rebuilds = s.neighbour_rebuilds();
    let mut next = 0.1;
    while s.time() < 1.0 - 1e-9 {
        let t0 = Instant::now();
        let r = s.step().expect("within the CFL bound");
        wall += t0.elapsed().as_secs_f64();
        let p = &r.phases;
        for (acc, v) in
            ph.iter_mut()
                .zip([p.neighbours, p.density, p.forces, p.integration, p.total])
        {
            *acc += v;
        }
        subs += u64::from(r.substeps);
        if s.time() >= next - 1e-9 {
            let per = |x: f64| x / subs as f64;
            println!(
                "t {:.1} s: cost {:.3} s/s, {:.2} rebuilds per sub-step; ms per sub-step: neighbours {:.3}, density {:.3}, forces {:.3}, integration {:.3}, total {:.3}",
                s.time(),
                wall / 0.1,
                (s.neighbour_rebuilds() - rebuilds) as f64 / subs as f64,
                per(ph[0]),
                per(ph[1]),
                per(ph[2]),
                per(ph[3]),
                per(ph[4]),
            );
            (ph, wall, subs, rebuilds) = ([0.0; 5], 0.0, 0, s.neighbour_rebuilds());
            next += 0.1;
        }
    }
    // The solver's list grid: cells of h·(1 + 0.2), over the container with
    // a margin (as `Solver::rebuild_lists` shapes it; same cell count).
    let h = sc.solver.h_factor * sc.fluid.spacing;
    let rad = h * 1.2;
    let margin = nalgebra::Vector3::repeat(2.0 * rad + sc.fluid.spacing);
    let (lo, hi) = (
        nalgebra::Vector3::from(sc.container.min) - margin,
        nalgebra::Vector3::from(sc.container.max) + margin,
    );
    let mut g = CellGrid::default();
    g.reshape_for_radius(lo, hi, rad, 1);
    let pos = &s.fluid().pos;
    let mut t = Vec::new();
    for _ in 0..200 {
        let t0 = Instant::now();
        g.build(pos);
        t.push(t0.elapsed().as_secs_f64() * 1e3);
    }
    t.sort_by(f64::total_cmp);
    println!(
        "grid sort of {} particles: {:.3} ms (median of 200)",
        pos.len(),
        t[100]
    );
}
