//! Cost of a transition against steady steps: the `default` scene at one
//! thread, 200 steady steps timed, then a 4000 → 3000 transition timed step
//! by step, with its phases. `cargo run --release --example transition_cost`
use adaptive_sph::solver::PhaseTimes;
use adaptive_sph::{Scene, Simulation};

fn main() {
    let mut sc = Scene::load("default").expect("built-in scene");
    sc.solver.threads = 1;
    sc.adaptation.enabled = false;
    let mut sim = Simulation::new(&sc).expect("valid scene");
    for _ in 0..200 {
        sim.step().expect("stable");
    }
    let n0 = sim.solver().fluid().len();
    let t = std::time::Instant::now();
    for _ in 0..200 {
        sim.step().expect("stable");
    }
    let steady = t.elapsed().as_secs_f64() / 200.0 * 1e3;
    sim.request_count(n0 * 3 / 4).expect("valid count");
    let mut ph = PhaseTimes::default();
    let r0 = sim.solver().neighbour_rebuilds();
    let t = std::time::Instant::now();
    let mut k = 0;
    while sim.transition().is_some() && k < 400 {
        ph.add(&sim.step().expect("stable").step.phases);
        k += 1;
    }
    let tr = t.elapsed().as_secs_f64() / k as f64 * 1e3;
    ph.scale(1.0 / k as f64);
    println!(
        "{n0} particles, {} wall particles: steady {steady:.3} ms/step; transition {tr:.3} ms/step \
         over {k} steps, {:.2} list rebuilds/step; transition phases [ms/step]: neighbours {:.3}, \
         density {:.3}, forces {:.3}, boundaries {:.3}, integration {:.3}",
        sim.solver().wall_particle_count(),
        (sim.solver().neighbour_rebuilds() - r0) as f64 / k as f64,
        ph.neighbours,
        ph.density,
        ph.forces,
        ph.boundaries,
        ph.integration
    );
}
