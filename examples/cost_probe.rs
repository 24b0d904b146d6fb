//! Probe: per-step cost through a transition (offline, no pacing).
use adaptive_sph::adapt::calibrate::scene_at_count;
use adaptive_sph::{Scene, Simulation};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).map(|s| s.parse().unwrap()).unwrap_or(1905);
    let to: usize = args.get(2).map(|s| s.parse().unwrap()).unwrap_or(2012);
    let mut sc = scene_at_count(&Scene::default_scene(), n);
    sc.adaptation.enabled = false;
    sc.adaptation.min_particles = 1;
    sc.adaptation.max_particles = 8000;
    let mut sim = Simulation::new(&sc).unwrap();
    for _ in 0..3000 { sim.step().unwrap(); }
    let mut steady = Vec::new();
    let mut ph = adaptive_sph::solver::PhaseTimes::default();
    for _ in 0..500 { let r = sim.step().unwrap(); ph.add(&r.step.phases); steady.push(r.step_compute_s); }
    ph.scale(1.0/500.0); println!("steady phases {ph:?}");
    let mut pht = adaptive_sph::solver::PhaseTimes::default();
    steady.sort_by(f64::total_cmp);
    let t0 = std::time::Instant::now();
    sim.request_count(to).unwrap();
    println!("request took {:.3} ms; steady median {:.3} ms", t0.elapsed().as_secs_f64()*1e3, steady[250]*1e3);
    let mut k = 0;
    let mut tr = Vec::new();
    while sim.transition().is_some() {
        let t0 = std::time::Instant::now();
        let r = sim.step().unwrap();
        let c = t0.elapsed().as_secs_f64() * 1e3;
        tr.push(c); pht.add(&r.step.phases);
        if k < 5 || k % 250 == 0 { println!("step {k}: {c:.3} ms (solver {:.3}) n={} s={} ", r.step_compute_s*1e3, r.step.particles, r.step.substeps); }
        k += 1;
    }
    pht.scale(1.0/tr.len() as f64); println!("transition phases {pht:?}");
    let mut s = tr.clone(); s.sort_by(f64::total_cmp);
    println!("transition {} steps: median {:.3} max {:.3} sum {:.1} ms", tr.len(), s[s.len()/2], s[s.len()-1], tr.iter().sum::<f64>());
    for _ in 0..5 { let t0 = std::time::Instant::now(); sim.step().unwrap(); println!("after: {:.3} ms", t0.elapsed().as_secs_f64()*1e3); }
}
