//! Cost of a transition against steady steps, on the `default` scene at one
//! thread: the count is set to N (instantly) and settles for 3 s, 500 steady
//! steps are timed, then a decrease by a quarter (the controller's default
//! `max_change`) over T_b is timed step by step, with its phases.
//! The boundary heap before and during the transition shows what the walls'
//! kept classes cost.
//! `cargo run --release --example transition_cost -- [N=2000] [T_b=2] [THREADS=1]`
use adaptive_sph::solver::PhaseTimes;
use adaptive_sph::{Scene, Simulation};
use clap::Parser;

#[derive(Parser)]
struct Args {
    /// Fluid particles before the transition.
    #[arg(default_value_t = 2000)]
    n: usize,
    /// Transition time T_b [s].
    #[arg(default_value_t = 2.0)]
    tb: f64,
    /// Solver threads.
    #[arg(default_value_t = 1)]
    threads: usize,
}

fn main() {
    let Args { n, tb, threads } = Args::parse();
    let mut sc = Scene::load("default").expect("built-in scene");
    sc.solver.threads = threads;
    sc.adaptation.enabled = false;
    sc.adaptation.transition_time = 0.0;
    sc.adaptation.min_particles = 1;
    let mut sim = Simulation::new(&sc).expect("valid scene");
    sim.request_count(n).expect("valid count");
    let settle = (3.0 / sim.solver().params().dt).round() as usize;
    for _ in 0..settle {
        sim.step().expect("stable");
    }
    let mut p = sim.adapt_params().clone();
    p.transition_time = tb;
    sim.set_adapt_params(p).expect("valid T_b");
    let n0 = sim.solver().fluid().len();
    let timed = |sim: &mut Simulation, steps: Option<usize>| {
        let mut ph = PhaseTimes::default();
        let r0 = sim.solver().neighbour_rebuilds();
        let t = std::time::Instant::now();
        let mut k = 0;
        while steps.map_or(sim.transition().is_some(), |s| k < s) {
            ph.add(&sim.step().expect("stable").step.phases);
            k += 1;
        }
        let ms = t.elapsed().as_secs_f64() / k as f64 * 1e3;
        ph.scale(1.0 / k as f64);
        let rebuilds = (sim.solver().neighbour_rebuilds() - r0) as f64 / k as f64;
        (ms, k, rebuilds, ph)
    };
    let show = |what: &str, (ms, k, rebuilds, ph): (f64, usize, f64, PhaseTimes)| {
        println!(
            "{what}: {ms:.3} ms/step over {k} steps, {rebuilds:.3} list builds/step; phases \
             [ms/step]: neighbours {:.3}, density {:.3}, forces {:.3}, boundaries {:.3}, \
             integration {:.3}",
            ph.neighbours, ph.density, ph.forces, ph.boundaries, ph.integration
        );
    };
    println!(
        "{n0} particles, {} wall particles, T_b = {tb} s",
        sim.solver().wall_particle_count()
    );
    let steady = timed(&mut sim, Some(500));
    show("steady", steady);
    let boundary_heap = |sim: &Simulation| {
        let h = sim.solver().heap_bytes();
        h.iter()
            .find(|(k, _)| *k == "boundary")
            .map_or(0, |(_, b)| *b)
    };
    let heap_steady = boundary_heap(&sim);
    sim.request_count(n0 * 3 / 4).expect("valid count");
    // (h first differs from its start value at the second step)
    for _ in 0..3 {
        sim.step().expect("stable");
    }
    let heap_transition = boundary_heap(&sim);
    let tr = timed(&mut sim, None);
    show(&format!("transition {n0} -> {}", n0 * 3 / 4), tr);
    println!("transition / steady: {:.2}", tr.0 / steady.0);
    println!(
        "boundary heap: {:.1} kB steady, {:.1} kB in the transition (the walls' kept classes)",
        heap_steady as f64 / 1024.0,
        heap_transition as f64 / 1024.0
    );
}
