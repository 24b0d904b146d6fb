//! Solver behaviour: determinism, CFL handling, quarantine, tool coupling.

use adaptive_sph::params::SolverParams;
use adaptive_sph::{Scene, Solver, StepError};
use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};

fn scene(extra: &str) -> Scene {
    let text = format!(
        "name: t\ncontainer: {{min: [0,0,0], max: [0.6,0.4,0.6]}}\nfluid:\n  spacing: 0.04\n  blocks:\n    - {{min: [0,0,0], max: [0.32,0.4,0.32]}}\n{extra}"
    );
    Scene::from_yaml(&text, "t").unwrap()
}

fn run(mut s: Solver, steps: usize) -> Solver {
    for _ in 0..steps {
        s.step().unwrap();
    }
    s
}

fn state_bits(s: &Solver) -> Vec<u64> {
    let f = s.fluid();
    let mut v = Vec::new();
    // Compare in id order: particles are re-sorted every step.
    let mut idx: Vec<usize> = (0..f.len()).collect();
    idx.sort_by_key(|&i| f.id[i]);
    for i in idx {
        for a in 0..3 {
            v.push(f.pos[i][a].to_bits());
            v.push(f.vel[i][a].to_bits());
        }
    }
    v
}

/// Two runs with the same thread count give the same bits.
#[test]
fn same_threads_bitwise_identical() {
    let sc = scene("solver: {threads: 2}\n");
    let a = run(Solver::new(&sc).unwrap(), 150);
    let b = run(Solver::new(&sc).unwrap(), 150);
    assert_eq!(state_bits(&a), state_bits(&b));
}

/// Serial and parallel agree; the documented tolerance is zero (every
/// parallel loop is a per-particle gather in a fixed order, reductions are
/// serial), so this asserts bitwise equality.
#[test]
fn serial_and_parallel_identical() {
    let s1 = run(Solver::new(&scene("solver: {threads: 1}\n")).unwrap(), 150);
    let s2 = run(Solver::new(&scene("solver: {threads: 2}\n")).unwrap(), 150);
    assert_eq!(s1.threads(), 1);
    assert_eq!(state_bits(&s1), state_bits(&s2));
}

/// Regression (2026-12-22): `threads` above the cores built a pool of that
/// many polling workers (the fuzz test's `threads` 900 on 2 cores made it
/// run 0.2-120 s); a pool now has at most one worker per available core,
/// at construction, through `set_params` and through `use_threads`.
#[test]
fn more_threads_than_cores_run_one_worker_per_core() {
    let cores = adaptive_sph::solver::available_cores();
    let mut s = Solver::new(&scene(&format!("solver: {{threads: {}}}\n", cores + 7))).unwrap();
    assert_eq!(s.threads(), cores);
    let mut p = s.params().clone();
    p.threads = 900;
    s.set_params(p).unwrap();
    assert_eq!(s.threads(), cores);
    // the parameter keeps what was asked: it is the request, not the pool
    assert_eq!(s.params().threads, 900);
    s.use_threads(cores + 1);
    assert_eq!(s.threads(), cores);
    s.use_threads(1);
    assert_eq!(s.threads(), 1);
    let s = run(s, 5);
    assert!(s
        .fluid()
        .pos
        .iter()
        .all(|p| p.iter().all(|x| x.is_finite())));
}

/// `pressure_gain: packing` sums each particle's K_i in the parallel
/// density pass and their interior mean serially in index order, so one
/// and two threads give the same bits; the block's collapse disorders its
/// lattice and the ratio leaves 1 (it is in use, not a no-op).
#[test]
fn serial_and_parallel_identical_with_the_packing_gain() {
    let s1 = run(
        Solver::new(&scene("solver: {threads: 1, pressure_gain: packing}\n")).unwrap(),
        150,
    );
    let s2 = run(
        Solver::new(&scene("solver: {threads: 2, pressure_gain: packing}\n")).unwrap(),
        150,
    );
    assert_eq!(state_bits(&s1), state_bits(&s2));
    assert_eq!(s1.packing_ratio().to_bits(), s2.packing_ratio().to_bits());
    assert!(s1.packing_ratio() < 1.0, "{}", s1.packing_ratio());
}

/// The portable, AVX2 and AVX-512 builds of the pair loops give the same
/// bits (tolerance zero: they perform the same IEEE operations in the same
/// order, src/solver/lanes.rs), with every force term on: artificial
/// viscosity, XSPH, boundary friction, walls and a moving tool; and so do
/// lists stored as 32-bit indices instead of 16-bit offsets
/// (src/solver/pair_list.rs: same entries, same lanes).
#[test]
fn simd_builds_bitwise_identical() {
    use adaptive_sph::solver::{testing, Isa};
    let variants = [
        "solver: {boundary_friction: 0.2}\ntools:\n  - {name: t, shape: {type: sphere, radius: 0.06}, position: [0.3, 0.2, 0.45]}\n",
        "solver: {viscosity_model: xsph, viscosity: 0.3}\n",
    ];
    for v in variants {
        let sc = scene(v);
        let mut bits = Vec::new();
        let forms = Isa::available()
            .into_iter()
            .flat_map(|i| [(i, false), (i, true)]);
        for (isa, wide) in forms {
            let mut s = Solver::new(&sc).unwrap();
            testing::set_isa(&mut s, isa);
            testing::set_wide_lists(&mut s, wide);
            if s.tools().len() == 1 {
                let target = Isometry3::from_parts(
                    Translation3::new(0.2, 0.2, 0.2),
                    UnitQuaternion::identity(),
                );
                s.set_tool_target(0, target).unwrap();
            }
            let s = run(s, 60);
            bits.push(((isa, wide), state_bits(&s)));
        }
        for (form, b) in &bits[1..] {
            assert!(
                b == &bits[0].1,
                "{form:?} differs from {:?} for {v}",
                bits[0].0
            );
        }
    }
}

/// The same through a transition (the compensation term and the extra
/// viscosity run only then): 640 → 400 particles over T_b = 0.05 s.
#[test]
fn simd_builds_bitwise_identical_through_a_transition() {
    use adaptive_sph::solver::{testing, Isa};
    use adaptive_sph::Simulation;
    let sc = scene("adaptation: {transition_time: 0.05, compensation: paper_viscous}\n");
    let mut bits = Vec::new();
    for isa in Isa::available() {
        let mut sim = Simulation::new(&sc).unwrap();
        testing::set_isa(sim.solver_mut(), isa);
        sim.request_count(400).unwrap();
        for _ in 0..80 {
            sim.step().unwrap();
        }
        assert_eq!(sim.solver().fluid().len(), 400);
        bits.push((isa, state_bits(sim.solver())));
    }
    for (isa, b) in &bits[1..] {
        assert!(b == &bits[0].1, "{isa:?} differs from {:?}", bits[0].0);
    }
}

/// dt over the CFL bound: sub-steps are taken (CFL number per sub-step ≤ cfl_max).
#[test]
fn cfl_violation_substeps() {
    let sc = scene("solver: {dt: 0.004, max_substeps: 16}\n");
    let mut s = Solver::new(&sc).unwrap();
    let r = s.step().unwrap();
    assert!(r.cfl > sc.solver.cfl_max, "cfl {}", r.cfl);
    assert!(r.substeps >= 2);
    assert!(r.cfl / r.substeps as f64 <= sc.solver.cfl_max + 1e-12);
    let s = run(s, 100);
    assert_eq!(s.quarantined_total(), 0);
}

/// dt far beyond the bound with few sub-steps allowed: refused, state kept.
#[test]
fn cfl_violation_refused_when_substeps_exhausted() {
    let sc = scene("solver: {dt: 0.05, max_substeps: 2}\n");
    let mut s = Solver::new(&sc).unwrap();
    let before = state_bits(&s);
    match s.step() {
        Err(StepError::Cfl {
            needed,
            max_substeps,
            ..
        }) => {
            assert!(needed > max_substeps as u64);
        }
        other => panic!("expected a CFL refusal, got {other:?}"),
    }
    assert_eq!(state_bits(&s), before);
    assert_eq!(s.time(), 0.0);
}

/// A non-finite particle is restored and counted, never propagated.
#[test]
fn non_finite_particle_is_quarantined() {
    let sc = scene("");
    let mut s = Solver::new(&sc).unwrap();
    s.step().unwrap();
    let mut p = s.params().clone();
    p.viscosity = 0.01;
    s.set_params(p).unwrap();
    adaptive_sph::solver::testing::poison_velocity(&mut s, 0, f64::INFINITY);
    let r = s.step().unwrap();
    assert_eq!(r.quarantined, 1);
    assert_eq!(s.quarantined_total(), 1);
    let f = s.fluid();
    assert!(f
        .pos
        .iter()
        .chain(f.vel.iter())
        .all(|v| v.iter().all(|x| x.is_finite())));
    let r = s.step().unwrap();
    assert!(r.kinetic_energy.is_finite());
}

/// An invalid parameter set is refused with the field named, and nothing changes.
#[test]
fn bad_parameters_rejected_and_kept() {
    let mut s = Solver::new(&scene("")).unwrap();
    let old = s.params().clone();
    let bad = SolverParams {
        stiffness: -5.0,
        ..old.clone()
    };
    let e = s.set_params(bad).unwrap_err();
    assert_eq!(e.field, "stiffness");
    assert_eq!(s.params(), &old);
    let ro = SolverParams {
        h_factor: 3.0,
        ..old.clone()
    };
    assert!(s.set_params(ro).unwrap_err().reason.contains("read-only"));
}

fn tool_scene() -> Scene {
    let text = "name: tool\ncontainer: {min: [-2,-2,-2], max: [2,2,2]}\nfluid:\n  spacing: 0.04\n  blocks:\n    - {min: [0,0,0], max: [0.4,0.4,0.4]}\nterms: {gravity: false}\ntools:\n  - {name: probe, shape: {type: sphere, radius: 0.08}, position: [0.2, 0.2, 0.55]}\n";
    Scene::from_yaml(text, "tool").unwrap()
}

/// A sphere pushed down into the fluid: fluid near it is displaced
/// downwards, and the fluid's force on the tool points up (opposing the
/// motion). Coupling is momentum consistent: with walls far away and no
/// gravity, the fluid's momentum change equals the impulse of the force the
/// tool exerts, −Σ wrench·dt, to round-off. The fluid–tool terms are f64
/// and the wrench sums the same values; the fluid–fluid terms run in f32,
/// and each particle's sum of them rounds by about 2⁻²⁴ of its terms, so
/// the internal forces cancel only to that: measured 2.7e-9 of the
/// impulse over the 150 steps, tolerance 1e-7. A fluid–tool term the
/// wrench did not mirror would be off by whole terms, above 1e-3.
#[test]
fn tool_pushes_fluid_and_feels_it() {
    let sc = tool_scene();
    let mut s = Solver::new(&sc).unwrap();
    let k = s.tool_index("probe").unwrap();
    let target = Isometry3::from_parts(
        Translation3::new(0.2, 0.2, 0.25),
        UnitQuaternion::identity(),
    );
    s.set_tool_target(k, target).unwrap();
    let p0 = s.momentum();
    let mut impulse = Vector3::zeros();
    let mut max_up: f64 = 0.0;
    let dt = s.params().dt;
    for _ in 0..150 {
        let r = s.step().unwrap();
        // Walls of the far container never touch this small block.
        assert_eq!(r.wall_clamps, 0);
        let w = s.tools()[k].wrench;
        impulse -= w.force * dt;
        max_up = max_up.max(w.force.z);
    }
    assert!(max_up > 1.0, "upward force on the tool: {max_up} N");
    let dp = s.momentum() - p0;
    assert!(dp.z < 0.0, "fluid pushed down: {dp}");
    let scale: f64 = impulse.norm().max(1e-12);
    assert!(
        (dp - impulse).norm() / scale < 1e-7,
        "dp {dp} impulse {impulse}"
    );
}

/// The wrench is summed per list chunk in parallel and the parts added in
/// chunk order, so it is the same bits for any thread count (tolerance
/// zero, as the fluid's state): 1, 2 and 3 threads, a sphere pushed into
/// the fluid for 150 steps, the wrench compared at every step.
#[test]
fn the_wrench_is_bitwise_the_same_for_any_thread_count() {
    let wrenches = |threads: usize| {
        let mut sc = tool_scene();
        sc.solver.threads = threads;
        let mut s = Solver::new(&sc).unwrap();
        let target = Isometry3::from_parts(
            Translation3::new(0.2, 0.2, 0.25),
            UnitQuaternion::identity(),
        );
        s.set_tool_target(0, target).unwrap();
        let (mut bits, mut felt) = (Vec::new(), 0.0f64);
        for _ in 0..150 {
            s.step().unwrap();
            let w = s.tools()[0].wrench;
            felt = felt.max(w.force.norm());
            bits.extend(w.force.iter().chain(w.torque.iter()).map(|x| x.to_bits()));
        }
        assert!(felt > 1.0, "the tool feels the fluid: {felt} N");
        bits
    };
    let one = wrenches(1);
    assert_eq!(one, wrenches(2));
    assert_eq!(one, wrenches(3));
}

/// A non-finite tool pose is refused.
#[test]
fn non_finite_tool_pose_refused() {
    let mut s = Solver::new(&tool_scene()).unwrap();
    let bad = Isometry3::from_parts(
        Translation3::new(f64::NAN, 0.0, 0.0),
        UnitQuaternion::identity(),
    );
    assert!(s.set_tool_target(0, bad).is_err());
}

/// Regression: with CFL sub-steps a tool reached its target in the first
/// sub-step and stood still in the others, so its velocity (and the
/// fluid's push on it) alternated between n·v and 0 within a step. It now
/// moves an equal share in every sub-step: at the end of the step it is at
/// the target and its velocity is the step's displacement over dt.
#[test]
fn tool_moves_evenly_across_substeps() {
    let text = "name: tool\ncontainer: {min: [-2,-2,-2], max: [2,2,2]}\nfluid:\n  spacing: 0.04\n  blocks:\n    - {min: [0,0,0], max: [0.4,0.4,0.4]}\nterms: {gravity: false}\nsolver: {dt: 0.004, max_substeps: 16}\ntools:\n  - {name: probe, shape: {type: sphere, radius: 0.08}, position: [0.2, 0.2, 0.55]}\n";
    let sc = Scene::from_yaml(text, "tool").unwrap();
    let mut s = Solver::new(&sc).unwrap();
    let dt = s.params().dt;
    // 1 mm in one 4-ms step: 0.25 m/s, below max_tool_speed
    let target = Isometry3::from_parts(
        Translation3::new(0.2, 0.2, 0.549),
        UnitQuaternion::from_euler_angles(0.0, 0.0, 0.01),
    );
    s.set_tool_target(0, target).unwrap();
    let r = s.step().unwrap();
    assert!(
        r.substeps >= 2,
        "the scene's dt needs sub-steps: {}",
        r.substeps
    );
    let t = &s.tools()[0];
    // round-off of n shares summing to the whole way
    assert!((t.pose.translation.vector - target.translation.vector).norm() < 1e-12);
    assert!(t.pose.rotation.angle_to(&target.rotation) < 1e-12);
    let want = -0.001 / dt;
    assert!(
        (t.velocity.z - want).abs() < 1e-9 * want.abs(),
        "velocity {} m/s after {} sub-steps, want {want}",
        t.velocity.z,
        r.substeps
    );
    assert!((t.angular_velocity.z - 0.01 / dt).abs() < 1e-6 * (0.01 / dt));
}

/// `floor_friction` acts on the floor's wall particles only. A block
/// sliding under a gravity tilted by atan(3/9.81) ≈ 17° along x:
/// on the floor, the floor's friction slows it; against the ceiling
/// (gravity pointing up), the same floor friction changes no bit, while
/// `boundary_friction`, which acts on every wall, does.
#[test]
fn floor_friction_acts_on_the_floor_only() {
    let slide = |gz: f64, block_z: (f64, f64), extra: &str| {
        let text = format!(
            "name: t\ncontainer: {{min: [0,0,0], max: [0.8,0.2,0.6]}}\ngravity: [3.0, 0.0, {gz}]\nfluid:\n  spacing: 0.04\n  blocks:\n    - {{min: [0,0,{}], max: [0.32,0.2,{}]}}\nsolver: {{{extra}}}\n",
            block_z.0, block_z.1
        );
        let s = run(
            Solver::new(&Scene::from_yaml(&text, "t").unwrap()).unwrap(),
            100,
        );
        let f = s.fluid();
        let vx = f.vel.iter().map(|v| v.x).sum::<f64>() / f.len() as f64;
        (vx, state_bits(&s))
    };
    let floor = (0.0, 0.16);
    let (free, _) = slide(-9.81, floor, "");
    let (rough, _) = slide(-9.81, floor, "floor_friction: 0.5");
    // Free slip: g_x·t = 0.3 m/s after 0.1 s, plus the block's collapse
    // spreading it along x (measured 0.436 m/s).
    assert!(free > 0.3, "free-slip slide {free}");
    // α 0.5 on the floor: measured 0.336, 77 % of free slip; a floor that
    // took under a tenth would not be acting.
    assert!(
        rough < 0.9 * free,
        "floor friction {rough} against free {free}"
    );
    let ceiling = (0.44, 0.6);
    let (_, up_free) = slide(9.81, ceiling, "");
    let (_, up_floor) = slide(9.81, ceiling, "floor_friction: 0.5");
    let (_, up_walls) = slide(9.81, ceiling, "boundary_friction: 0.5, floor_friction: 0.0");
    assert!(
        up_floor == up_free,
        "the floor's friction reached the ceiling"
    );
    assert!(up_walls != up_free, "boundary friction had no effect");
}

/// `tool_volumes` can change between steps: the next step weighs the
/// tools' samples again. A cube of half-size 0.085 m at spacing 0.04 m
/// (inset 0.01 m: faces of 0.15 m in 4 intervals, 0.94 dx, so each
/// sample's area gain is under 1). The volumes with `area` are Akinci's
/// times `boundary::area_gain` of each sample's class, to round-off (one
/// product).
#[test]
fn tool_volumes_switch_at_run_time() {
    use adaptive_sph::boundary::area_gain;
    use adaptive_sph::params::ToolVolumes;
    let text = "name: box\ncontainer: {min: [0,0,0], max: [0.6,0.6,0.6]}\nfluid:\n  spacing: 0.04\n  blocks:\n    - {min: [0,0,0], max: [0.6,0.6,0.3]}\ntools:\n  - {name: probe, shape: {type: box, half_extents: [0.085, 0.085, 0.085]}, position: [0.3, 0.3, 0.2]}\n";
    let sc = Scene::from_yaml(text, "box").unwrap();
    let mut s = Solver::new(&sc).unwrap();
    assert_eq!(s.params().tool_volumes, ToolVolumes::Area);
    s.step().unwrap();
    let area = s.tools()[0].volumes.clone();
    let mut p = s.params().clone();
    p.tool_volumes = ToolVolumes::Akinci;
    s.set_params(p).unwrap();
    s.step().unwrap();
    let t = &s.tools()[0];
    let (dx, h) = (s.tool_spacing(), s.h());
    let mut below = 0;
    for ((a, k), &c) in area.iter().zip(&t.volumes).zip(&t.layer.class) {
        let g = area_gain(t.layer.areas[c as usize], dx, h);
        assert!((a - k * g).abs() <= 1e-12 * a, "{a} {k} {g}");
        if g < 0.99 {
            below += 1;
        }
    }
    // every sample is on a 0.94-dx face lattice (or its edges)
    assert_eq!(below, area.len());
}

/// A tool driven fast into a soft fluid (β/50, no gravity, the block of
/// `tool_scene`) pushes particles through its single layer; each is put
/// back on the layer (`StepReport::tool_clamps`), and the velocity that
/// carried it in goes into the tool's wrench, so the fluid's momentum
/// change is still the wrench's impulse: the same 1e-7 as
/// `tool_pushes_fluid_and_feels_it` (the f32 fluid rows' round-off), where
/// a clamp left out of the wrench is off by whole particle momenta (a
/// particle of 0.064 kg at 1 m/s is 10 % of the impulse here). At the
/// end no fluid is inside the layer.
#[test]
fn fluid_pushed_into_a_tool_is_put_back_and_the_wrench_carries_it() {
    use adaptive_sph::boundary::{inset_shape, tool_contains};
    let mut sc = tool_scene();
    sc.solver.stiffness /= 50.0;
    sc.solver.max_tool_speed = 2.0;
    let mut s = Solver::new(&sc).unwrap();
    let target =
        Isometry3::from_parts(Translation3::new(0.2, 0.2, 0.1), UnitQuaternion::identity());
    s.set_tool_target(0, target).unwrap();
    let (p0, dt) = (s.momentum(), s.params().dt);
    let (mut impulse, mut clamps) = (Vector3::zeros(), 0);
    for _ in 0..300 {
        let r = s.step().unwrap();
        clamps += r.tool_clamps;
        impulse -= s.tools()[0].wrench.force * dt;
    }
    assert!(clamps > 10, "particles put back: {clamps}");
    let dp = s.momentum() - p0;
    let scale: f64 = impulse.norm().max(1e-12);
    assert!(
        (dp - impulse).norm() / scale < 1e-7,
        "dp {dp} impulse {impulse}"
    );
    let t = &s.tools()[0];
    let layer = inset_shape(&t.spec.shape, s.params().tool_inset * s.tool_spacing());
    let inv = t.pose.inverse();
    let inside = s
        .fluid()
        .pos
        .iter()
        .filter(|p| tool_contains(&layer, &(inv * nalgebra::Point3::from(**p)).coords, 0.0))
        .count();
    assert_eq!(inside, 0);
}
