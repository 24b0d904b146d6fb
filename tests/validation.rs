//! The validation cases of `sph validate`, asserted. References and
//! tolerances are in src/validate.rs beside each case.

use adaptive_sph::experiments::validate;
use adaptive_sph::params::PressureGain;
use adaptive_sph::Scene;
use std::sync::OnceLock;

/// The `hydrostatic` scene's column as shipped (`pressure_gain: packing`),
/// run once for the tests that read it (`validate::hydrostatic_column`:
/// the probes and the planes from one trajectory).
fn column() -> &'static validate::HydrostaticColumn {
    static COLUMN: OnceLock<validate::HydrostaticColumn> = OnceLock::new();
    COLUMN.get_or_init(|| validate::hydrostatic_column(&Scene::builtin("hydrostatic").unwrap()))
}

/// The column of the hydrostatic checks (`validate::check_column`: the
/// same scene at half its spacing, settled 4 s), run once.
fn check_column() -> &'static validate::HydrostaticColumn {
    static COLUMN: OnceLock<validate::HydrostaticColumn> = OnceLock::new();
    COLUMN.get_or_init(validate::check_column)
}

/// The same column with `pressure_gain: lattice`, the gain the other two
/// are measured against.
fn lattice_column() -> &'static validate::HydrostaticColumn {
    static COLUMN: OnceLock<validate::HydrostaticColumn> = OnceLock::new();
    COLUMN.get_or_init(|| {
        let mut scene = Scene::builtin("hydrostatic").unwrap();
        scene.solver.pressure_gain = PressureGain::Lattice;
        validate::hydrostatic_column(&scene)
    })
}

fn assert_pass(c: &validate::Check) {
    assert!(
        c.pass,
        "{}: measured {} {} vs reference {} ± {} ({})",
        c.name, c.measured, c.unit, c.reference, c.tolerance, c.note
    );
}

#[test]
fn kernel_cases() {
    assert_pass(&validate::kernel_integral());
    assert_pass(&validate::kernel_gradient());
    assert_pass(&validate::kernel_support());
}

/// Interior density within 1 % of ρ0 after 0.5 s (issue 2).
#[test]
fn resting_lattice_density() {
    assert_pass(&validate::resting_lattice());
}

/// Pressure against ρ0·g·depth at 10 probes within 5 % (issue 2), on the
/// checks' column (`validate::check_column`).
#[test]
fn hydrostatic_pressure() {
    let r = &check_column().probes;
    assert_eq!(r.probes.len(), 10);
    assert_pass(&validate::hydrostatic_check(r));
    for (depth, m, refp) in &r.probes {
        assert!(
            (m - refp).abs() / refp <= 0.05,
            "depth {depth}: {m} Pa vs {refp} Pa"
        );
    }
}

/// Pressure against ρ0·g·depth on 12 planes from 0.15 of the depth to one
/// kernel radius above the floor, each the mean of 3 × 3 points (issue
/// 16), on the checks' column; tolerance
/// `HYDROSTATIC_PROFILE_TOLERANCE_PCT`, why beside it.
#[test]
fn hydrostatic_profile_to_the_floor() {
    let c = validate::hydrostatic_profile_check(&check_column().profile);
    assert!(c.note.starts_with("12 planes"), "{}", c.note);
    assert_pass(&c);
}

/// `pressure_gain: local` balances the settled column's weight: the
/// profile's fitted dp/dz over ρ0·g, local and lattice, 1.0019 and 1.0183
/// with `powf` in the Tait equation, 1.0049 and 1.0238 with the product
/// chain (docs/forces.md, "Each particle's own gain"); a few ulp in every
/// pressure moved both slopes the same way by 0.3–0.55 points. So: local
/// within 1 % (0.5 points of margin), the lattice's at least 1.2 points
/// steeper (gaps 1.64 and 1.89). On this coarse column (the scene's own
/// spacing) the worst plane is the top one, 1.4 h below the surface, at
/// 3.3–6.1 % for every gain however long it settles (docs/forces.md, "How
/// long the column has settled"); local read 2.53 % and 3.80 % in the two
/// runs above, so it must stay under 5 % (the tolerance the checks had on
/// this column).
#[test]
fn the_local_gain_balances_the_settled_column() {
    let mut scene = Scene::builtin("hydrostatic").unwrap();
    let lattice = &lattice_column().profile;
    scene.solver.pressure_gain = PressureGain::Local;
    let local = validate::hydrostatic_profile_scene(&scene);
    // The scene's ρ0·g: 1000 kg/m³, 9.81 m/s².
    let rho_g = 1000.0 * 9.81;
    let (gl, gk) = (
        local.fitted_gradient() / rho_g,
        lattice.fitted_gradient() / rho_g,
    );
    assert!((gl - 1.0).abs() <= 0.01, "local gain: dp/dz = {gl} rho0 g");
    assert!(
        gk - gl >= 0.012,
        "lattice gain: dp/dz = {gk} rho0 g against local's {gl}"
    );
    assert!(
        local.worst_rel * 100.0 < 5.0,
        "local gain: worst plane {}",
        local.worst_rel
    );
}

/// Still tools of every shape submerged in a resting column: vertical force
/// against Archimedes ρ0·g·V and torque about the centre of buoyancy against
/// 0 (issue 16), tolerances in `validate::submerged_force_tolerance` and
/// `SUBMERGED_TORQUE_TOLERANCE` with the reasons beside them.
#[test]
fn submerged_tools_feel_archimedes() {
    let checks = validate::submerged_tools();
    assert_eq!(checks.len(), 10);
    for c in &checks {
        assert_pass(c);
    }
}

/// Front against Koshizuka & Oka 1996 / Martin & Moyce 1952 within 10 %
/// (`validate::dam_break`, the reason beside its limit).
#[test]
fn dam_break_front() {
    let (c, curve) = validate::dam_break();
    assert!(curve.len() > 10);
    assert_pass(&c);
}

/// Momentum to 1e-8 relative (the f32 fluid rows' round-off, reasoned in
/// `validate::conservation`), mass exact, with no walls and no gravity.
#[test]
fn conservation() {
    for c in validate::conservation() {
        assert_pass(&c);
    }
}

/// Every shipped scene runs 5 s simulated with no NaN, no escape and exact mass.
#[test]
fn every_scene_runs_five_seconds() {
    for (name, _) in adaptive_sph::scene::BUILTIN_SCENES {
        assert_pass(&validate::scene_survives(name, 5.0));
    }
}

/// Tools half-submerged at the free surface (sphere, box): the fluid weighs
/// the volume below the measured surface, to within
/// `validate::HALF_SUBMERGED_OFFSET_TOLERANCE` spacings of waterline
/// (the reason beside it).
#[test]
fn half_submerged_tools_weigh_the_volume_below_the_surface() {
    for c in validate::half_submerged_tools() {
        assert_pass(&c);
    }
}

/// Regression (2026-12-22): a growth transition's new particles start at
/// mass 0, and the fluid around pushed them through a tool's boundary
/// layer: after a cut to 0.7 of the count and the growth back, 9 of them
/// stayed inside a submerged sphere (R = 2 dx) and its force fell to 0.84
/// of Archimedes; after a growth to 1.5× (a fluid finer than the tool's
/// sampling), 15 and 0.77. New particles now start at least h from a tool,
/// and a fluid refined past the tools' sampling has them sampled afresh.
/// Tolerance 10 %: issue 16's for shapes of half-size 2 dx, which the
/// sphere meets before the count moves (1.05, `submerged_tools_feel_archimedes`).
#[test]
fn a_tool_keeps_its_buoyancy_when_the_count_moves() {
    use adaptive_sph::experiments::forces::{submerged_force_after_transition, SubmergedCase};
    use adaptive_sph::scene::ToolShape;
    let mut case = SubmergedCase::issue16(ToolShape::Sphere { radius: 0.06 }, 0.03, 0.3);
    case.settle = 2.0;
    case.average = 0.5;
    for ratios in [&[0.7, 1.0][..], &[1.5][..]] {
        let r = submerged_force_after_transition(&case, ratios);
        assert!(
            (r.vertical - 1.0).abs() <= 0.1,
            "after {ratios:?}: vertical force {} of rho0 g V",
            r.vertical
        );
    }
}

/// Regression (2026-12-24): a cube's faces are sampled in whole intervals,
/// and Akinci's volumes weigh a sparser layer less per area, so a cube of
/// half-size 0.0595 m (its inset faces 3.47 spacings: 3 intervals of
/// 1.16 dx) felt 1.017 ρ0·g·V and one of 0.0605 m (3.53: 4 intervals of
/// 0.88 dx) 1.098, 8 points apart for a millimetre. With the samples
/// weighed by their area, and fluid kept out of the tools (the sparser
/// layer had leaked, which had held its force down), 1.104 and 1.056:
/// a gap of 0.047, where Akinci's volumes with the same clamp give 0.081
/// (1.040 and 1.120). Limit 0.06: 0.013 above the gap, 0.021 under
/// Akinci's. The run is deterministic; the margin is for changes that
/// move the packing, which shifts a reading by a few points
/// (docs/forces.md, "Samples weighed by their area").
#[test]
fn a_cube_a_millimetre_larger_feels_the_same_force() {
    use adaptive_sph::experiments::forces::{submerged_force, SubmergedCase};
    use adaptive_sph::scene::ToolShape;
    let force = |half: f64| {
        let shape = ToolShape::Box {
            half_extents: [half; 3],
        };
        let mut case = SubmergedCase::issue16(shape, 0.03, 0.3);
        case.average = 0.5;
        submerged_force(&case).vertical
    };
    let (small, large) = (force(0.0595), force(0.0605));
    assert!(
        (small - large).abs() < 0.06,
        "3 intervals: {small}, 4 intervals: {large}"
    );
}

/// Regression (2026-12-24): under the column's pressure, while the seeded
/// fluid first compressed, particles went through a tool's single layer
/// and then weighed on it from within: a sphere of radius 0.12 m (4 dx)
/// read 0.897 ρ0·g·V with β and 0.795 with β/4 (0.018 and 0.145 of it
/// inside), 2 s settled, mean over 0.5 s. Fluid that crosses the layer is
/// now put back on it: 0.918 and 0.932, nothing inside. Limit 0.05 on the
/// two's difference: half the gap of before, 3.6 points of margin now.
#[test]
fn a_softer_fluid_stays_out_of_a_tool() {
    use adaptive_sph::experiments::forces::{submerged_force, SubmergedCase};
    use adaptive_sph::scene::ToolShape;
    let force = |stiffness_factor: f64| {
        let mut case = SubmergedCase::issue16(ToolShape::Sphere { radius: 0.12 }, 0.03, 0.3);
        case.average = 0.5;
        case.stiffness_factor = stiffness_factor;
        let r = submerged_force(&case);
        assert_eq!(
            r.inside_weight, 0.0,
            "fluid inside at beta x {stiffness_factor}"
        );
        r.vertical
    };
    let (stiff, soft) = (force(1.0), force(0.25));
    assert!((stiff - soft).abs() < 0.05, "beta: {stiff}, beta/4: {soft}");
}

/// Regression (2026-12-22): the drag measurement settled its sphere at the
/// box's centre and sent it to the travel's start at the first step, at
/// `max_tool_speed` (0.15 m in a few steps); it then crossed its own wake,
/// and at 0.2 m/s the force's standard deviation over the window was 0.56
/// of its mean. Settled where its travel starts, 0.18 (docs/forces.md,
/// "Drag on a moving sphere"); 0.3 separates the two. The drag itself is
/// reported, not checked: it does not follow the published curve.
#[test]
fn the_drag_sphere_settles_where_its_travel_starts() {
    use adaptive_sph::experiments::forces::{drag_force, DragCase};
    let r = drag_force(&DragCase::new(0.2));
    assert!(r.force > 0.0, "the fluid resists the motion: {}", r.force);
    assert!(r.noise < 0.3, "force noise {} of the mean", r.noise);
}

/// `pressure_gain: packing` (the default: one K for all, the lattice's
/// times the interior's mean K_i/K) balances the settled column's weight
/// in the bulk better than the lattice gain. The fitted dp/dz over ρ0·g,
/// packing and lattice: 1.0051 and 1.0183 with `powf` in the Tait
/// equation, 1.0089 and 1.0238 with the product chain that replaced it
/// (docs/forces.md, "One gain from the packing"). A few ulp in every
/// pressure moved each slope by 0.38–0.55 points, both the same way, and
/// their gap by 0.17 (1.32, 1.49 points). So: packing within 1.5 % (0.6
/// points of margin at the worse run), and the lattice's slope at least
/// 0.8 points steeper (0.5 of margin). The 10 probes' worst error is not
/// compared: it moved by 0.9–1.0 points under the same change (packing
/// 2.82 → 3.68 %, lattice 4.99 → 3.98 %), as much as the gains differ.
#[test]
fn the_packing_gain_balances_the_column_with_margin() {
    let scene = Scene::builtin("hydrostatic").unwrap();
    assert_eq!(scene.solver.pressure_gain, PressureGain::Packing);
    let (packing, lattice) = (column(), lattice_column());
    let rho_g = 1000.0 * 9.81;
    let (gp, gl) = (
        packing.profile.fitted_gradient() / rho_g,
        lattice.profile.fitted_gradient() / rho_g,
    );
    assert!(
        (gp - 1.0).abs() <= 0.015,
        "packing gain: dp/dz = {gp} rho0 g"
    );
    assert!(
        gl - gp >= 0.008,
        "lattice gain: dp/dz = {gl} rho0 g against packing's {gp}"
    );
}
