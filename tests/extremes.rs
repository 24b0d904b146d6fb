//! Numerical extremes (issue 6): tiny and large counts, transitions at
//! their limits, parameters at their limits, violent tools and degenerate
//! geometry. Every case asserts, after every step: nothing non-finite (and
//! nothing quarantined), total mass conserved (per particle bit for bit
//! outside transitions, 1e-12 relative through them), every particle inside
//! the container, and kinetic energy under a bound whose reason is written
//! beside it. docs/reliability.md lists the cases and their results.

use adaptive_sph::solver::{testing, StepReport};
use adaptive_sph::{Scene, Simulation, Solver, StepError};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

type V3 = Vector3<f64>;

/// A scene in the paper's box (0.5 × 0.5 × 0.6 m, spacing 0.05 m, h = 0.1 m)
/// with one fluid block and extra YAML lines.
fn scene(block_min: [f64; 3], block_max: [f64; 3], extra: &str) -> Scene {
    scene_in([0.5, 0.5, 0.6], 0.05, block_min, block_max, extra)
}

fn scene_in(
    container: [f64; 3],
    spacing: f64,
    block_min: [f64; 3],
    block_max: [f64; 3],
    extra: &str,
) -> Scene {
    let adapt = if extra.contains("adaptation") {
        ""
    } else {
        "adaptation: {min_particles: 1}\n"
    };
    let text = format!(
        "name: extremes\ncontainer: {{min: [0,0,0], max: {container:?}}}\nfluid:\n  spacing: {spacing}\n  blocks:\n    - {{min: {block_min:?}, max: {block_max:?}}}\nseed: 3\n{adapt}{extra}"
    );
    Scene::from_yaml(&text, "extremes").unwrap_or_else(|e| panic!("{e}"))
}

/// The paper's 800-particle box, with T_b and n_min set.
fn paper_box(tb: f64, n_min: usize) -> Scene {
    let mut s = Scene::builtin("paper_box").unwrap();
    s.adaptation.transition_time = tb;
    s.adaptation.min_particles = n_min;
    s
}

/// How total mass is checked.
enum Mass {
    /// No transition runs: every particle keeps its mass, bit for bit (id → bits).
    Exact(Vec<(u32, u64)>),
    /// Through transitions: Σ m = m_max within this relative tolerance
    /// (round-off of a sum of ~10³ terms is ~1e-13).
    Rel(f64, f64),
}

fn masses_by_id(s: &Solver) -> Vec<(u32, u64)> {
    let f = s.fluid();
    let mut v: Vec<(u32, u64)> = (0..f.len())
        .map(|i| (f.id[i], f.mass[i].to_bits()))
        .collect();
    v.sort_unstable();
    v
}

fn exact(s: &Solver) -> Mass {
    Mass::Exact(masses_by_id(s))
}

/// Energy available to the fluid's motion from the state `s` is in: its
/// kinetic energy, its elastic energy Σ m e(ρ) with e = ∫ P/ρ² dρ for the
/// Tait law (clamped at P ≥ 0, effective stiffness β/K as the pressure
/// forces use it) at the current density, and the potential energy of a fall
/// across the whole container diagonal, M·|g|·|hi − lo|. Without tools or
/// mass changes, energy conservation bounds the kinetic energy by this sum
/// (viscosity and the wall clamp only remove energy), to round-off.
fn energy_budget(s: &Solver) -> f64 {
    let f = s.fluid();
    let p = s.params();
    let (rho0, gamma) = (p.rest_density, p.exponent);
    let beta = s.stiffness() / s.gradient_gain();
    let mut e = 0.0;
    for i in 0..f.len() {
        let x = f.density[i] / rho0;
        if x > 1.0 {
            let a = if gamma == 1.0 {
                x.ln()
            } else {
                (x.powf(gamma - 1.0) - 1.0) / (gamma - 1.0)
            };
            e += f.mass[i] * beta / rho0 * (a - (1.0 - 1.0 / x));
        }
        e += 0.5 * f.mass[i] * f.vel[i].norm_squared();
    }
    let (lo, hi) = s.container();
    let g = if s.terms().gravity {
        s.gravity().norm()
    } else {
        0.0
    };
    // Plus round-off: 1e-12 of M·c² (a lattice at rest has a budget of 0).
    let c = s.sound_speed();
    e + s.total_mass() * g * (hi - lo).norm() + 1e-12 * s.total_mass() * c * c
}

/// Largest values seen over a run.
#[derive(Debug, Default, Clone, Copy)]
struct Seen {
    ke: f64,
    substeps: u32,
    speed: f64,
}

/// Asserts the four invariants on the solver's current state.
fn check(s: &Solver, r: &StepReport, mass: &Mass, ke_max: f64, ctx: &str, seen: &mut Seen) {
    let f = s.fluid();
    let all_finite = f
        .pos
        .iter()
        .chain(&f.vel)
        .all(|v| v.iter().all(|x| x.is_finite()))
        && s.max_acceleration().is_finite()
        && f.mass.iter().all(|m| m.is_finite() && *m >= 0.0)
        && f.density.iter().chain(&f.pressure).all(|x| x.is_finite());
    assert!(all_finite, "{ctx}: non-finite state");
    assert_eq!(
        s.quarantined_total(),
        0,
        "{ctx}: a particle went non-finite"
    );
    let (lo, hi) = s.container();
    for p in &f.pos {
        assert!(
            (0..3).all(|a| p[a] >= lo[a] && p[a] <= hi[a]),
            "{ctx}: particle at {p} outside the container"
        );
    }
    match mass {
        Mass::Exact(m0) => assert!(masses_by_id(s) == *m0, "{ctx}: a mass changed"),
        Mass::Rel(m0, tol) => {
            let rel = (s.total_mass() - m0).abs() / m0;
            assert!(rel <= *tol, "{ctx}: mass drift {rel:e}");
        }
    }
    assert!(r.kinetic_energy.is_finite());
    assert!(
        r.kinetic_energy <= ke_max,
        "{ctx}: kinetic energy {} J over the bound {ke_max} J",
        r.kinetic_energy
    );
    seen.ke = seen.ke.max(r.kinetic_energy);
    seen.substeps = seen.substeps.max(r.substeps);
    seen.speed = seen.speed.max(r.max_speed);
}

/// Steps the solver `steps` times, checking after every step.
fn run(s: &mut Solver, steps: usize, mass: &Mass, ke_max: f64, ctx: &str) -> Seen {
    let mut seen = Seen::default();
    for k in 0..steps {
        let r = s
            .step()
            .unwrap_or_else(|e| panic!("{ctx}: step {k} refused: {e}"));
        check(s, &r, mass, ke_max, &format!("{ctx}, step {k}"), &mut seen);
    }
    eprintln!("{ctx}: {seen:?}, bound {ke_max:e}");
    seen
}

/// Steps the simulation `steps` times (or until no transition runs or is
/// queued, if `until_idle`), checking after every step. Returns the steps.
fn run_sim(
    sim: &mut Simulation,
    steps: usize,
    until_idle: bool,
    ke_max: f64,
    ctx: &str,
    seen: &mut Seen,
) -> usize {
    let mass = Mass::Rel(sim.total_mass_target(), 1e-12);
    for k in 0..steps {
        let r = sim
            .step()
            .unwrap_or_else(|e| panic!("{ctx}: step {k} refused: {e}"));
        check(
            sim.solver(),
            &r.step,
            &mass,
            ke_max,
            &format!("{ctx}, step {k}"),
            seen,
        );
        if until_idle && sim.transition().is_none() && sim.queued().is_none() {
            return k + 1;
        }
    }
    assert!(
        !until_idle,
        "{ctx}: transition did not end in {steps} steps"
    );
    steps
}

// ----- particle counts ------------------------------------------------------

fn few(block_max: [f64; 3], n: usize) {
    let sc = scene([0.2, 0.2, 0.3], block_max, "");
    let mut s = Solver::new(&sc).unwrap();
    assert_eq!(s.fluid().len(), n);
    // Bound: energy conservation (see energy_budget): a lone particle can
    // at most fall the container's height.
    let bound = energy_budget(&s);
    let m = exact(&s);
    let seen = run(&mut s, 600, &m, bound, &format!("{n} particles"));
    assert!(seen.ke > 0.0, "the particles fell");
}

#[test]
fn one_particle() {
    few([0.25, 0.25, 0.35], 1);
}

#[test]
fn two_particles() {
    few([0.3, 0.25, 0.35], 2);
}

#[test]
fn eight_particles() {
    few([0.3, 0.3, 0.4], 8);
}

/// 100k particles (47 × 47 × 46 = 101 614), a few steps: the large-count
/// paths (many chunks, large grids) stay finite and conservative.
#[test]
fn hundred_thousand_particles() {
    let sc = scene_in(
        [1.2, 1.2, 1.2],
        0.02,
        [0.0, 0.0, 0.0],
        [0.94, 0.94, 0.92],
        "",
    );
    let mut s = Solver::new(&sc).unwrap();
    assert!(s.fluid().len() >= 100_000, "{}", s.fluid().len());
    // Bound: energy conservation (energy_budget).
    let bound = energy_budget(&s);
    let m = exact(&s);
    run(&mut s, 5, &m, bound, "100k particles");
}

// ----- transitions ----------------------------------------------------------

/// Bound through transitions: energy conservation (energy_budget at the
/// start) plus the work of the mass-change compensation, which is not
/// conservative; we allow it as much again. Measured: far below.
fn transition_bound(sim: &Simulation) -> f64 {
    2.0 * energy_budget(sim.solver())
}

#[test]
fn transition_800_to_100_over_0_1_s() {
    let mut sim = Simulation::new(&paper_box(0.1, 100)).unwrap();
    let b = transition_bound(&sim);
    let mut seen = Seen::default();
    sim.request_count(100).unwrap();
    let k = run_sim(&mut sim, 1000, true, b, "800→100", &mut seen);
    assert!((99..=102).contains(&k), "{k} steps for T_b = 0.1 s");
    assert_eq!(sim.solver().fluid().len(), 100);
    run_sim(&mut sim, 300, false, b, "after 800→100", &mut seen);
    eprintln!("800→100: {seen:?}, bound {b:e}");
}

#[test]
fn transition_instant() {
    // Bound: an instant change is a jump of mass and h, after which the
    // fluid evolves conservatively: energy_budget of the state right after
    // the jump (its new elastic energy included).
    let mut sim = Simulation::new(&paper_box(0.0, 100)).unwrap();
    let mut seen = Seen::default();
    sim.request_count(100).unwrap();
    assert!(sim.transition().is_none());
    assert_eq!(sim.solver().fluid().len(), 100);
    let b = energy_budget(sim.solver());
    run_sim(&mut sim, 200, false, b, "800→100 instant", &mut seen);
    sim.request_count(800).unwrap();
    let n = sim.solver().fluid().len();
    assert_eq!(n, 800, "placed only {} of 700", n - 100);
    let b = energy_budget(sim.solver());
    run_sim(&mut sim, 200, false, b, "100→800 instant", &mut seen);
    eprintln!("instant: {seen:?}, bound {b:e}");
}

#[test]
fn transition_100_to_800() {
    let mut sim = Simulation::new(&paper_box(0.0, 100)).unwrap();
    sim.request_count(100).unwrap();
    let mut sc = paper_box(0.1, 100);
    sc.adaptation.max_particles = 800;
    sim.set_adapt_params(sc.adaptation).unwrap();
    let b = transition_bound(&sim);
    let mut seen = Seen::default();
    run_sim(&mut sim, 100, false, b, "settle at 100", &mut seen);
    sim.request_count(800).unwrap();
    let n_to = sim.target_count();
    // Regression: insertion used to place only 429 of the 700 from a fluid
    // of 100 (one try per host at 0.35 of the old spacing); the second pass
    // at the target spacing places them all.
    assert_eq!(n_to, 800, "placed only {} of 700", n_to - 100);
    run_sim(&mut sim, 1000, true, b, "100→800", &mut seen);
    assert_eq!(sim.solver().fluid().len(), n_to);
    run_sim(&mut sim, 200, false, b, "after 100→800", &mut seen);
    eprintln!("100→800: {seen:?}, bound {b:e}");
}

/// New targets during a transition (down, then up, then down again): the
/// newest waits and runs after the running one.
#[test]
fn new_target_during_transition() {
    let mut sim = Simulation::new(&paper_box(0.1, 100)).unwrap();
    let b = transition_bound(&sim);
    let mut seen = Seen::default();
    sim.request_count(300).unwrap();
    run_sim(&mut sim, 40, false, b, "800→300 part", &mut seen);
    sim.request_count(700).unwrap();
    sim.request_count(150).unwrap();
    assert_eq!(sim.queued(), Some(150));
    run_sim(&mut sim, 1000, true, b, "→300 then 150", &mut seen);
    assert_eq!(sim.solver().fluid().len(), 150);
    sim.request_count(600).unwrap();
    run_sim(&mut sim, 30, false, b, "150→600 part", &mut seen);
    sim.request_count(200).unwrap();
    run_sim(&mut sim, 1000, true, b, "→600 then 200", &mut seen);
    assert_eq!(sim.solver().fluid().len(), 200);
    eprintln!("retarget: {seen:?}, bound {b:e}");
}

/// 100 cycles down to n_min (20) and back up (to what insertion reaches,
/// ~140 of 216), T_b = 5 ms, in a small box: the 5-step transitions keep the
/// fluid sloshing, but nothing accumulates.
#[test]
fn down_to_n_min_and_up_100_times() {
    let mut sc = scene_in(
        [0.3, 0.3, 0.4],
        0.05,
        [0.0, 0.0, 0.0],
        [0.3, 0.3, 0.3],
        "adaptation: {min_particles: 20, transition_time: 0.005}\n",
    );
    sc.solver.viscosity = 0.05;
    let mut sim = Simulation::new(&sc).unwrap();
    let n0 = sim.solver().fluid().len();
    assert_eq!(n0, 216);
    // Bound: 10× the energy budget at the start (~125 J here). Each 5 ms
    // transition injects energy that viscosity removes: mass and h jump in 5
    // steps, and going up, 196 particles are inserted among 20 at 0.35 of the
    // target spacing. Measured, the kinetic energy stays stationary (peak
    // 616 J in the first ten cycles, 844 J in the last ten); a blow-up or an accumulation would
    // grow without bound, which the first-vs-last check below also catches.
    let b = 10.0 * energy_budget(sim.solver());
    let mut per_cycle = Vec::new();
    for c in 0..100 {
        let mut seen = Seen::default();
        sim.request_count(20).unwrap();
        run_sim(
            &mut sim,
            100,
            true,
            b,
            &format!("cycle {c} down"),
            &mut seen,
        );
        assert_eq!(sim.solver().fluid().len(), 20);
        sim.request_count(n0).unwrap();
        run_sim(&mut sim, 100, true, b, &format!("cycle {c} up"), &mut seen);
        let n = sim.solver().fluid().len();
        assert_eq!(n, n0, "cycle {c}: back up to only {n}");
        per_cycle.push(seen.ke);
    }
    // No accumulation: the last ten cycles peak no higher than twice the first ten.
    let peak = |v: &[f64]| v.iter().cloned().fold(0.0, f64::max);
    let (first, last) = (peak(&per_cycle[..10]), peak(&per_cycle[90..]));
    eprintln!("100 cycles: peak KE first 10 {first:.1} J, last 10 {last:.1} J, bound {b:.1} J");
    assert!(last <= 2.0 * first, "energy grows: {first} → {last}");
}

// ----- parameters at their limits -------------------------------------------

/// The paper box at rest with one solver parameter changed, 300 steps.
fn limit_case(extra: &str, ctx: &str) -> Seen {
    let sc = scene([0.0, 0.0, 0.0], [0.5, 0.5, 0.4], extra);
    let mut s = Solver::new(&sc).unwrap();
    // Bound: energy conservation (energy_budget).
    let bound = energy_budget(&s);
    let m = exact(&s);
    run(&mut s, 300, &m, bound, ctx)
}

#[test]
fn stiffness_times_100() {
    // c grows 10×: the CFL check must split every step.
    let seen = limit_case("solver: {stiffness: 5.0e6, max_substeps: 32}\n", "β×100");
    assert!(seen.substeps >= 2);
}

#[test]
fn stiffness_over_100() {
    limit_case("solver: {stiffness: 500.0}\n", "β÷100");
}

#[test]
fn exponent_1() {
    limit_case("solver: {exponent: 1.0}\n", "γ=1");
}

#[test]
fn exponent_7() {
    limit_case("solver: {exponent: 7.0}\n", "γ=7");
}

#[test]
fn viscosity_zero() {
    limit_case("solver: {viscosity: 0.0}\n", "α=0");
    limit_case("solver: {viscosity: 0.0, viscosity_model: xsph}\n", "ε=0");
}

#[test]
fn viscosity_very_large() {
    limit_case(
        "solver: {viscosity: 1000.0, max_substeps: 1000}\n",
        "α=1000",
    );
    limit_case("solver: {viscosity: 1.0, viscosity_model: xsph}\n", "ε=1");
}

#[test]
fn gravity_zero() {
    let seen = limit_case("gravity: [0, 0, 0]\n", "g=0");
    eprintln!("g=0: {seen:?}");
}

#[test]
fn gravity_10g() {
    limit_case("gravity: [0, 0, -98.1]\n", "g=10g");
}

/// dt at the CFL bound (one step, no split), beyond it (split into
/// sub-steps, each within the bound), and far beyond it with few sub-steps
/// allowed (refused, state unchanged); never a blow-up.
#[test]
fn dt_at_and_beyond_cfl() {
    let base = scene([0.0, 0.0, 0.0], [0.5, 0.5, 0.4], "");
    let s = Solver::new(&base).unwrap();
    // CFL = dt·(c + v)/h with v = 0 at rest.
    let dt_cfl = base.solver.cfl_max * s.h() / s.sound_speed();
    for (dt, max_sub, ctx) in [
        (dt_cfl * 0.999, 16, "dt at the CFL bound"),
        (dt_cfl * 3.5, 16, "dt 3.5× the CFL bound"),
        (0.02, 1000, "dt 20 ms"),
    ] {
        let mut sc = base.clone();
        sc.solver.dt = dt;
        sc.solver.max_substeps = max_sub;
        let mut s = Solver::new(&sc).unwrap();
        let bound = energy_budget(&s);
        let m = exact(&s);
        let mut seen = Seen::default();
        let steps = (0.3 / dt) as usize;
        for k in 0..steps {
            let r = s.step().unwrap_or_else(|e| panic!("{ctx}: step {k}: {e}"));
            if k == 0 && dt < dt_cfl {
                assert_eq!(r.substeps, 1, "{ctx}");
            }
            assert!(
                r.cfl / r.substeps as f64 <= sc.solver.cfl_max * (1.0 + 1e-12),
                "{ctx}: sub-step CFL {}",
                r.cfl / r.substeps as f64
            );
            check(&s, &r, &m, bound, ctx, &mut seen);
        }
        if dt < dt_cfl {
            // At rest the first step fits; once the fluid moves, v > 0 pushes
            // the CFL number just over the bound: two sub-steps at most.
            assert!(seen.substeps <= 2, "{ctx}: {seen:?}");
        } else {
            assert!(seen.substeps >= 4, "{ctx}: {seen:?}");
        }
        eprintln!("{ctx}: {seen:?}");
    }
    // Far beyond with at most 2 sub-steps: refused, nothing changes.
    let mut sc = base.clone();
    sc.solver.dt = 0.02;
    sc.solver.max_substeps = 2;
    let mut s = Solver::new(&sc).unwrap();
    let before = masses_by_id(&s);
    let pos0 = s.fluid().pos.clone();
    for _ in 0..3 {
        assert!(matches!(s.step(), Err(StepError::Cfl { .. })));
    }
    assert_eq!(s.time(), 0.0);
    assert_eq!(masses_by_id(&s), before);
    assert_eq!(s.fluid().pos, pos0);
}

// ----- tools ------------------------------------------------------------------

fn pose(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::from_parts(Translation3::new(x, y, z), UnitQuaternion::identity())
}

/// Bound with a tool: energy conservation plus the energy a rigid body
/// moving at most at v_max can give: each particle at most 2·v_max (elastic
/// bounce off a moving wall), ½·M·(2·v_max)² in all.
fn tool_bound(s: &Solver) -> f64 {
    let v = s.params().max_tool_speed;
    energy_budget(s) + 0.5 * s.total_mass() * (2.0 * v).powi(2)
}

fn tool_scene(tool: &str, extra: &str) -> Scene {
    scene(
        [0.0, 0.0, 0.0],
        [0.5, 0.5, 0.3],
        &format!("tools:\n  - {tool}\n{extra}"),
    )
}

fn tool_speed(s: &Solver) -> f64 {
    s.tools()[0].velocity.norm()
}

/// Commanded to the far corner in one go: the tool travels at the speed
/// cap, never jumps.
#[test]
fn tool_teleport_across_the_box() {
    let sc = tool_scene(
        "{name: p, shape: {type: sphere, radius: 0.06}, position: [0.1, 0.1, 0.15]}",
        "",
    );
    let mut s = Solver::new(&sc).unwrap();
    let bound = tool_bound(&s);
    let m = exact(&s);
    let vmax = s.params().max_tool_speed;
    let mut seen = Seen::default();
    for k in 0..400 {
        let target = if (k / 100) % 2 == 0 {
            pose(0.4, 0.4, 0.15)
        } else {
            pose(0.1, 0.1, 0.15)
        };
        s.set_tool_target(0, target).unwrap();
        let before = s.tools()[0].pose.translation.vector;
        let r = s.step().unwrap();
        let moved = (s.tools()[0].pose.translation.vector - before).norm();
        assert!(
            moved <= vmax * s.params().dt * (1.0 + 1e-9),
            "jumped {moved} m"
        );
        assert!(tool_speed(&s) <= vmax * (1.0 + 1e-9));
        check(&s, &r, &m, bound, &format!("teleport, step {k}"), &mut seen);
    }
    eprintln!("teleport: {seen:?}, bound {bound:e}");
}

/// A target sweeping at 20 m/s: with the default cap (5 m/s) the tool
/// follows at 5 m/s; with the cap raised to 20 m/s it moves at 20 m/s.
#[test]
fn tool_at_20_m_per_s() {
    for cap in [5.0, 20.0] {
        let sc = tool_scene(
            "{name: p, shape: {type: sphere, radius: 0.06}, position: [0.08, 0.25, 0.15]}",
            &format!("solver: {{max_tool_speed: {cap}, max_substeps: 64}}\n"),
        );
        let mut s = Solver::new(&sc).unwrap();
        let bound = tool_bound(&s);
        let m = exact(&s);
        let dt = s.params().dt;
        let mut seen = Seen::default();
        let mut top: f64 = 0.0;
        for k in 0..300 {
            // Back and forth between x = 0.08 and 0.42 at 20 m/s.
            let t = (k + 1) as f64 * dt * 20.0;
            let ph = t % 0.68;
            let x = 0.08 + if ph < 0.34 { ph } else { 0.68 - ph };
            s.set_tool_target(0, pose(x, 0.25, 0.15)).unwrap();
            let r = s.step().unwrap();
            top = top.max(tool_speed(&s));
            check(
                &s,
                &r,
                &m,
                bound,
                &format!("cap {cap}, step {k}"),
                &mut seen,
            );
        }
        assert!(
            top <= cap * (1.0 + 1e-9),
            "tool at {top} m/s over cap {cap}"
        );
        assert!(top >= 0.99 * cap.min(20.0), "tool only reached {top} m/s");
        eprintln!("20 m/s, cap {cap}: {seen:?}, bound {bound:e}");
    }
}

/// A tool placed in the fluid at start, and one driven into it: fluid is
/// not created inside, is pushed out, and stays finite.
#[test]
fn tool_overlapping_the_fluid() {
    let sc = tool_scene(
        "{name: p, shape: {type: box, half_extents: [0.1, 0.1, 0.1]}, position: [0.25, 0.25, 0.15]}",
        "",
    );
    let mut s = Solver::new(&sc).unwrap();
    assert!(
        s.fluid().len() < 600,
        "fluid inside the tool is not created"
    );
    let bound = tool_bound(&s);
    let m = exact(&s);
    let mut seen = Seen::default();
    for k in 0..300 {
        if k == 100 {
            // Then moved sideways through the fluid.
            s.set_tool_target(0, pose(0.15, 0.25, 0.15)).unwrap();
        }
        let r = s.step().unwrap();
        check(&s, &r, &m, bound, &format!("overlap, step {k}"), &mut seen);
    }
    eprintln!("overlap: {seen:?}, bound {bound:e}");
}

/// A box lowered onto the fluid until it fills the container above the
/// fluid surface (z = 0.3 m) but for 1 cm gaps at the side walls: 4 % of
/// the container stays free.
#[test]
fn tool_leaving_almost_no_free_space() {
    let sc = tool_scene(
        "{name: lid, shape: {type: box, half_extents: [0.24, 0.24, 0.15]}, position: [0.25, 0.25, 0.5]}",
        "solver: {max_substeps: 200}\n",
    );
    let mut s = Solver::new(&sc).unwrap();
    let bound = tool_bound(&s);
    let m = exact(&s);
    let mut seen = Seen::default();
    // Bottom face from z = 0.35 to z = 0.30, the fluid surface.
    s.set_tool_target(0, pose(0.25, 0.25, 0.45)).unwrap();
    for k in 0..400 {
        let r = s.step().unwrap();
        check(&s, &r, &m, bound, &format!("lid, step {k}"), &mut seen);
    }
    eprintln!("lid: {seen:?}, bound {bound:e}");
}

// ----- degenerate geometry --------------------------------------------------

/// Pairs of particles at identical positions (r = 0 in ∇w): no NaN, and
/// the pairs are not torn apart (∇w(0) is taken as 0).
#[test]
fn particles_at_identical_positions() {
    let sc = scene([0.1, 0.1, 0.1], [0.3, 0.3, 0.3], "");
    let mut s = Solver::new(&sc).unwrap();
    let p0 = s.fluid().pos.clone();
    let ids = s.fluid().id.clone();
    let at = |id: u32| {
        // Particle 2k+1 sits on particle 2k.
        let k = ids.iter().position(|&j| j == (id & !1)).unwrap();
        p0[k]
    };
    testing::place_particles(&mut s, at);
    let bound = energy_budget(&s);
    let m = exact(&s);
    run(&mut s, 300, &m, bound, "identical positions");
}

/// Particles placed on a cube lattice of `side` around (0.2, 0.2, 0.2),
/// `m` per axis, at rest.
fn cluster(s: &mut Solver, m: u32, side: f64) {
    let c = V3::new(0.2, 0.2, 0.2);
    let d = side / (m as f64 - 1.0);
    testing::place_particles(s, |id| {
        let (i, j, k) = (
            (id % m) as f64,
            ((id / m) % m) as f64,
            (id / (m * m)) as f64,
        );
        c + V3::new(i, j, k) * d
    });
}

/// All particles in one grid cell (cells are R = 1.2 h = 0.12 m): 64 in a
/// cube of 0.1 m and 27 in one of 0.06 m (2.4× and 4.6× compressed). The
/// first step sees the huge pressure forces and splits (≥ 4
/// sub-steps, measured 7 and 9), and the cluster expands without a blow-up.
///
/// Regression for the stale force criterion: the criterion read the
/// previous step's accelerations, which were zero after construction or
/// `compute_density_only`, so the first step ran unsplit and threw the
/// cluster against the walls (hidden by the wall clamp).
#[test]
fn all_particles_in_one_grid_cell() {
    for (block_max, m, side, min_sub) in [(0.3, 4, 0.1, 4), (0.25, 3, 0.06, 4)] {
        let ctx = format!("{} in {side} m", m * m * m);
        let sc = scene(
            [0.1, 0.1, 0.1],
            [block_max; 3],
            "solver: {max_substeps: 1000}\n",
        );
        let mut s = Solver::new(&sc).unwrap();
        assert_eq!(s.fluid().len() as u32, m * m * m);
        cluster(&mut s, m, side);
        // Bound: energy conservation from the compressed state (energy_budget)
        // up to the error of symplectic Euler at sub-steps of 0.25·√(h/a_max)
        // (the force criterion) in an explosion: 50 % allowed, 15 % measured.
        let bound = 1.5 * energy_budget(&s);
        let mass = exact(&s);
        let r = s.step().unwrap();
        assert!(
            r.substeps >= min_sub,
            "{ctx}: first step {} sub-steps",
            r.substeps
        );
        let mut seen = Seen::default();
        check(&s, &r, &mass, bound, &ctx, &mut seen);
        run(&mut s, 150, &mass, bound, &ctx);
    }
}

/// 64 particles within 1e-6 m (density ~38 ρ0, P ~ 6e15 Pa): the step
/// would need ~2·10⁴ sub-steps, more than max_substeps = 1000, so it is
/// refused with the state unchanged, every time (regression for the stale
/// force criterion, see above: it used to integrate this in one step).
#[test]
fn collapsed_cluster_is_refused() {
    let sc = scene(
        [0.1, 0.1, 0.1],
        [0.3, 0.3, 0.3],
        "solver: {max_substeps: 1000}\n",
    );
    let mut s = Solver::new(&sc).unwrap();
    cluster(&mut s, 4, 1e-6);
    let (pos, vel) = (s.fluid().pos.clone(), s.fluid().vel.clone());
    for _ in 0..3 {
        match s.step() {
            Err(StepError::Cfl {
                needed,
                max_substeps,
                ..
            }) => assert!(needed > max_substeps as u64),
            other => panic!("expected a refusal, got {other:?}"),
        }
    }
    assert_eq!(s.time(), 0.0);
    assert_eq!((&s.fluid().pos, &s.fluid().vel), (&pos, &vel));
}

/// The exploding cluster (the step-criterion path with many sub-steps) gives
/// the same bits on 1 and 2 threads.
#[test]
fn cluster_threads_bitwise_identical() {
    let bits = |threads: usize| {
        let sc = scene(
            [0.1, 0.1, 0.1],
            [0.3, 0.3, 0.3],
            &format!("solver: {{max_substeps: 1000, threads: {threads}}}\n"),
        );
        let mut s = Solver::new(&sc).unwrap();
        cluster(&mut s, 4, 0.1);
        for _ in 0..50 {
            s.step().unwrap();
        }
        let f = s.fluid();
        let mut v: Vec<(u32, [u64; 6])> = (0..f.len())
            .map(|i| {
                let (p, w) = (f.pos[i], f.vel[i]);
                (f.id[i], [p.x, p.y, p.z, w.x, w.y, w.z].map(f64::to_bits))
            })
            .collect();
        v.sort_unstable();
        v
    };
    assert_eq!(bits(1), bits(2));
}
