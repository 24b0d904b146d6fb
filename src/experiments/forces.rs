//! The static force on a still tool submerged in a resting column, against
//! Archimedes: F = ρ0·g·V upward and no torque about the centre of
//! buoyancy (issue 16). `examples/buoyancy.rs` sweeps shapes, depths and
//! spacings; `validate` asserts a few of them.

use crate::scene::{Aabb, FluidSpec, Scene, ToolShape, ToolSpec};
use crate::solver::Solver;
use nalgebra::Vector3;
use serde::Serialize;
use std::f64::consts::PI;

/// Volume of a tool shape [m³].
pub fn shape_volume(shape: &ToolShape) -> f64 {
    match *shape {
        ToolShape::Sphere { radius } => 4.0 / 3.0 * PI * radius.powi(3),
        ToolShape::Box { half_extents: e } => 8.0 * e[0] * e[1] * e[2],
        ToolShape::Cylinder {
            radius,
            half_length,
        } => PI * radius * radius * 2.0 * half_length,
        ToolShape::Capsule {
            radius,
            half_length,
        } => PI * radius * radius * 2.0 * half_length + 4.0 / 3.0 * PI * radius.powi(3),
    }
}

/// Smallest half-size of a shape (radius, half extent or half length) [m].
pub fn smallest_half_size(shape: &ToolShape) -> f64 {
    match *shape {
        ToolShape::Sphere { radius } => radius,
        ToolShape::Box { half_extents: e } => e[0].min(e[1]).min(e[2]),
        ToolShape::Cylinder {
            radius,
            half_length,
        } => radius.min(half_length),
        // The caps make a capsule at least `radius` long on every side.
        ToolShape::Capsule { radius, .. } => radius,
    }
}

/// One submerged-tool measurement: a still tool of `shape` with its centre
/// `depth` below the surface of a resting column `column` deep in a box of
/// `width` × `width` (the box `column + headroom` tall), spacing `dx`,
/// the scene's defaults otherwise (β = 50 kPa, γ = 7, h = 2 dx, α = 0.1).
#[derive(Debug, Clone, Serialize)]
pub struct SubmergedCase {
    pub shape: ToolShape,
    /// Orientation of the tool, quaternion [x, y, z, w].
    pub orientation: [f64; 4],
    pub dx: f64,
    /// Depth of the tool centre below the initial surface [m].
    pub depth: f64,
    pub column: f64,
    pub width: f64,
    /// Settling time before the average [s].
    pub settle: f64,
    /// Averaging window [s].
    pub average: f64,
    /// Worker threads (0 = all cores).
    pub threads: usize,
    /// `solver.tool_inset` [spacings].
    pub tool_inset: f64,
    /// `solver.tool_volumes`.
    pub tool_volumes: crate::params::ToolVolumes,
    /// The scene's stiffness β times this [-] (1: the `hydrostatic` scene's).
    pub stiffness_factor: f64,
    /// `experiments::perturb_bits` of the scene (0: the scene's own bits).
    pub perturb: i32,
    /// While settling, the tool moved up and down (a triangle wave):
    /// amplitude [spacings], period [s], start [s], duration [s]; then
    /// back where it was, still. Whether the force the still tool feels
    /// depends on how the packing around it got there.
    pub shake: Option<[f64; 4]>,
}

impl SubmergedCase {
    /// The measurement of issue 16: a 0.4 × 0.4 m box, a 0.6 m column,
    /// 2 s of settling, 1 s of averaging.
    pub fn issue16(shape: ToolShape, dx: f64, depth: f64) -> SubmergedCase {
        SubmergedCase {
            shape,
            orientation: [0.0, 0.0, 0.0, 1.0],
            dx,
            depth,
            column: 0.6,
            width: 0.4,
            settle: 2.0,
            average: 1.0,
            threads: 0,
            tool_inset: crate::params::SolverParams::default().tool_inset,
            tool_volumes: crate::params::SolverParams::default().tool_volumes,
            stiffness_factor: 1.0,
            perturb: 0,
            shake: None,
        }
    }

    /// A tool crossing the surface (`floating_force`): `depth` of its
    /// centre below the initial surface (negative: above), in a 0.6 × 0.6 m
    /// box (wide enough to see the surface beyond the tool) with a 0.3 m
    /// column, 2 s of settling, 1 s of averaging.
    pub fn floating(shape: ToolShape, dx: f64, depth: f64) -> SubmergedCase {
        SubmergedCase {
            column: 0.3,
            width: 0.6,
            ..SubmergedCase::issue16(shape, dx, depth)
        }
    }

    /// The scene: fluid seeded everywhere outside the tool (the solver
    /// leaves out what would start inside it).
    pub fn scene(&self) -> Scene {
        let w = self.width;
        let mut scene = Scene::builtin("hydrostatic").expect("built-in");
        scene.name = "submerged_tool".into();
        scene.description = "a still tool in a resting column".into();
        scene.container = Aabb {
            min: [0.0, 0.0, 0.0],
            max: [w, w, self.column + 0.2],
        };
        scene.fluid = FluidSpec {
            spacing: self.dx,
            blocks: vec![Aabb {
                min: [0.0, 0.0, 0.0],
                max: [w, w, self.column],
            }],
        };
        scene.solver.threads = self.threads;
        scene.solver.tool_inset = self.tool_inset;
        scene.solver.tool_volumes = self.tool_volumes;
        scene.solver.stiffness *= self.stiffness_factor;
        super::perturb_bits(&mut scene, self.perturb);
        let position = [0.5 * w, 0.5 * w, self.column - self.depth];
        let path = self.shake.map(|[a, period, start, duration]| {
            let key = |t: f64, dz: f64| crate::scene::Keyframe {
                t,
                position: [position[0], position[1], position[2] + dz * self.dx],
                orientation: self.orientation,
            };
            // keyframes strictly increasing in t: none twice at 0
            let mut keyframes = vec![key(0.0, 0.0)];
            if start > 0.0 {
                keyframes.push(key(start, 0.0));
            }
            let cycles = (duration / period).round().max(1.0) as usize;
            for c in 0..cycles {
                let t0 = start + c as f64 * period;
                keyframes.push(key(t0 + 0.25 * period, a));
                keyframes.push(key(t0 + 0.75 * period, -a));
                keyframes.push(key(t0 + period, 0.0));
            }
            crate::scene::ToolPath {
                keyframes,
                looped: false,
            }
        });
        scene.tools = vec![ToolSpec {
            name: "probe".into(),
            shape: self.shape,
            position,
            orientation: self.orientation,
            path,
        }];
        scene
    }
}

/// What a submerged-tool run measured: the wrench averaged over the window,
/// in units of the Archimedes force ρ0·g·V (and ρ0·g·V·L for the torque,
/// L = the shape's smallest half-size).
#[derive(Debug, Clone, Serialize)]
pub struct SubmergedForce {
    /// Vertical force / (ρ0·g·V) [-]; Archimedes: 1.
    pub vertical: f64,
    /// |horizontal force| / (ρ0·g·V) [-]; reference 0.
    pub horizontal: f64,
    /// |torque about the centre of buoyancy| / (ρ0·g·V·L) [-]; reference 0.
    pub torque: f64,
    /// Standard deviation of the vertical force over the window's steps /
    /// (ρ0·g·V) [-]: the noise a haptic device rendering every step's
    /// wrench passes on to the hand of a user holding the tool still.
    pub noise: f64,
    /// The same of the force averaged over 10-ms blocks of steps / (ρ0·g·V)
    /// [-]: what is left after a 100 Hz low-pass, as a device's or a
    /// controller's filter would give.
    pub noise_10ms: f64,
    /// Effective radius excess: the R + e·dx whose volume the vertical
    /// force is, (vertical^(1/3) − 1)·R_eq/dx, R_eq = (3V/4π)^(1/3) [-].
    pub excess_spacings: f64,
    /// Fluid particles inside the tool's boundary layer at the end (the
    /// layer holds them in as well as out): their weight / (ρ0·g·V) [-].
    pub inside_weight: f64,
    pub particles: usize,
    /// Wall time of the run [s].
    pub wall_s: f64,
}

/// Runs a submerged-tool case.
pub fn submerged_force(case: &SubmergedCase) -> SubmergedForce {
    submerged_force_in(case, &case.scene())
}

/// Runs a submerged-tool case on `scene`: `case.scene()` with other solver
/// settings (`sph tradeoff` sweeps β and dt).
pub fn submerged_force_in(case: &SubmergedCase, scene: &Scene) -> SubmergedForce {
    let t0 = std::time::Instant::now();
    let mut s = Solver::new(scene).expect("valid scene");
    let dt = s.params().dt;
    for _ in 0..(case.settle / dt).round() as usize {
        // a path (`shake`) gives the target at the step's end
        if let Some(path) = &scene.tools[0].path {
            let target = path.pose_at(s.time() + dt);
            s.set_tool_target(0, target).expect("a finite path");
        }
        s.step().expect("stable");
    }
    let w = average_wrench(case, dt, || {
        s.step().expect("stable");
        let t = &s.tools()[0];
        (t.wrench.force, t.wrench.torque)
    });
    figures(case, &w, &s, case.dx, t0)
}

/// The static force after the adaptive count moved: the case settles at its
/// authored count, then for each of `ratios` in turn a transition (T_b as
/// the scene says) takes the fluid to that ratio times the authored count
/// (h by ratio^(−1/3)) and `settle` more seconds pass; then the wrench is
/// averaged over `average`, as in `submerged_force`. What count changes do
/// to the force a still tool feels.
pub fn submerged_force_after_transition(case: &SubmergedCase, ratios: &[f64]) -> SubmergedForce {
    use crate::adapt::simulation::Simulation;
    let mut scene = case.scene();
    scene.adaptation.enabled = false;
    scene.adaptation.calibrate = false;
    let t0 = std::time::Instant::now();
    let n0 = Solver::new(&scene).expect("valid scene").fluid().len();
    let top = ratios.iter().copied().fold(1.0, f64::max);
    scene.adaptation.max_particles = ((n0 as f64 * top).ceil() as usize).max(n0);
    let mut sim = Simulation::new(&scene).expect("valid scene");
    let dt = sim.solver().params().dt;
    let tb = sim.adapt_params().transition_time;
    for _ in 0..(case.settle / dt).round() as usize {
        sim.step().expect("stable");
    }
    for &ratio in ratios {
        let target = ((n0 as f64) * ratio).round() as usize;
        sim.request_count(target).expect("a count in range");
        for _ in 0..((tb + case.settle) / dt).round() as usize {
            sim.step().expect("stable");
        }
    }
    let w = average_wrench(case, dt, || {
        sim.step().expect("stable");
        let t = &sim.solver().tools()[0];
        (t.wrench.force, t.wrench.torque)
    });
    let s = sim.solver();
    // the spacing now: h / dx is the scene's at every count
    let dx_now = case.dx * (n0 as f64 / s.fluid().len() as f64).cbrt();
    figures(case, &w, s, dx_now, t0)
}

/// Volume of an upright tool (its own axes along the world's, centre at
/// height `centre`) below the horizontal plane z = `level` [m³]: what
/// Archimedes weighs for a tool that crosses the free surface.
pub fn volume_below(shape: &ToolShape, centre: f64, level: f64) -> f64 {
    // a sphere of radius r centred at c, below z: the cap of height r + d
    let sphere = |r: f64, c: f64| {
        let hc = (level - c).clamp(-r, r) + r;
        PI * hc * hc * (3.0 * r - hc) / 3.0
    };
    let slab = |half: f64| (level - (centre - half)).clamp(0.0, 2.0 * half);
    match *shape {
        ToolShape::Sphere { radius } => sphere(radius, centre),
        ToolShape::Box { half_extents: e } => 4.0 * e[0] * e[1] * slab(e[2]),
        ToolShape::Cylinder {
            radius,
            half_length,
        } => PI * radius * radius * slab(half_length),
        ToolShape::Capsule {
            radius,
            half_length,
        } => {
            let half_ball = 2.0 / 3.0 * PI * radius.powi(3);
            let lower = sphere(radius, centre - half_length).min(half_ball);
            let upper = (sphere(radius, centre + half_length) - half_ball).max(0.0);
            lower + PI * radius * radius * slab(half_length) + upper
        }
    }
}

/// Area of an upright tool's section by the plane `d` above its centre
/// [m²] (its waterplane when the surface is there).
pub fn waterplane_area(shape: &ToolShape, d: f64) -> f64 {
    let disc = |r: f64, off: f64| PI * (r * r - off * off).max(0.0);
    match *shape {
        ToolShape::Sphere { radius } => disc(radius, d),
        ToolShape::Box { half_extents: e } if d.abs() < e[2] => 4.0 * e[0] * e[1],
        ToolShape::Box { .. } => 0.0,
        ToolShape::Cylinder {
            radius,
            half_length,
        } if d.abs() < half_length => PI * radius * radius,
        ToolShape::Cylinder { .. } => 0.0,
        ToolShape::Capsule {
            radius,
            half_length,
        } => disc(radius, (d.abs() - half_length).max(0.0)),
    }
}

/// Radius of the smallest vertical cylinder about an upright tool's axis
/// that holds it [m].
fn horizontal_radius(shape: &ToolShape) -> f64 {
    match *shape {
        ToolShape::Box { half_extents: e } => e[0].hypot(e[1]),
        ToolShape::Sphere { radius }
        | ToolShape::Cylinder { radius, .. }
        | ToolShape::Capsule { radius, .. } => radius,
    }
}

/// The free surface of the fluid away from a tool [m]: the mean height of
/// the top layer (particles within half a spacing of the highest) among the
/// particles more than `clear` from the vertical line through `axis`
/// (x, y) and at least h from the side walls, plus half a spacing (a
/// particle stands for a cube of side dx), as `validate`'s free surface.
pub fn surface_away_from(s: &Solver, axis: (f64, f64), clear: f64) -> f64 {
    let (lo, hi) = s.container();
    let (dx, h) = (s.spacing(), s.h());
    let away = |p: &Vector3<f64>| {
        let (x, y) = (p.x - axis.0, p.y - axis.1);
        (x * x + y * y).sqrt() > clear
            && p.x > lo.x + h
            && p.x < hi.x - h
            && p.y > lo.y + h
            && p.y < hi.y - h
    };
    let f = s.fluid();
    let top = f
        .pos
        .iter()
        .filter(|p| away(p))
        .map(|p| p.z)
        .fold(f64::MIN, f64::max);
    let (sum, k) = f
        .pos
        .iter()
        .filter(|p| away(p) && p.z > top - 0.5 * dx)
        .fold((0.0, 0usize), |(a, k), p| (a + p.z, k + 1));
    sum / k.max(1) as f64 + 0.5 * dx
}

/// A floating measurement: an upright tool crossing the free surface.
#[derive(Debug, Clone, Serialize)]
pub struct FloatingForce {
    /// Vertical force / (ρ0·g·V_below) [-]; Archimedes: 1.
    pub vertical: f64,
    /// The free surface away from the tool, averaged over the window,
    /// minus the tool's centre [m].
    pub level_above_centre: f64,
    /// V_below / V at that level [-].
    pub submerged_fraction: f64,
    /// Mean vertical force / (ρ0·g) [m³]: the volume the fluid weighs.
    pub weighed_volume: f64,
    /// (weighed − V_below) / (waterplane area · dx) [-]: how far above the
    /// measured surface (in spacings) the fluid weighs the tool as if the
    /// surface were. An SPH free surface is defined to about half a
    /// spacing, so this, not the force ratio, is the figure that does not
    /// grow as the submerged part shrinks.
    pub surface_offset_spacings: f64,
    /// Standard deviation of the vertical force over the steps /
    /// (ρ0·g·V_below) [-].
    pub noise: f64,
    pub particles: usize,
    pub wall_s: f64,
}

/// Runs `case` with its tool crossing the surface (`case.depth` small or
/// negative) and weighs the force against the volume below the measured
/// free surface (`volume_below`, `surface_away_from` beyond the tool's
/// bounding radius plus h). The tool must be upright.
pub fn floating_force(case: &SubmergedCase) -> FloatingForce {
    assert_eq!(
        case.orientation,
        [0.0, 0.0, 0.0, 1.0],
        "volume_below weighs upright tools"
    );
    let scene = case.scene();
    let t0 = std::time::Instant::now();
    let mut s = Solver::new(&scene).expect("valid scene");
    let dt = s.params().dt;
    for _ in 0..(case.settle / dt).round() as usize {
        s.step().expect("stable");
    }
    let centre = scene.tools[0].position;
    let clear = horizontal_radius(&case.shape) + s.h();
    let mut level = 0.0;
    let w = average_wrench(case, dt, || {
        s.step().expect("stable");
        level += surface_away_from(&s, (centre[0], centre[1]), clear);
        let t = &s.tools()[0];
        (t.wrench.force, t.wrench.torque)
    });
    let level = level / w.fz.len() as f64;
    let below = volume_below(&case.shape, centre[2], level);
    let weight = s.params().rest_density * s.gravity().norm();
    let sd = sample_std(&w.fz, w.force.z);
    FloatingForce {
        vertical: w.force.z / (weight * below),
        level_above_centre: level - centre[2],
        submerged_fraction: below / shape_volume(&case.shape),
        weighed_volume: w.force.z / weight,
        surface_offset_spacings: (w.force.z / weight - below)
            / (waterplane_area(&case.shape, level - centre[2]) * case.dx),
        noise: sd / (weight * below),
        particles: s.fluid().len(),
        wall_s: t0.elapsed().as_secs_f64(),
    }
}

/// Drag on a submerged sphere moved at constant speed (issue 16): a sphere
/// of `radius` at mid-depth of a column `column` deep in a `width` ×
/// `width` box (β = 50 kPa, γ = 7, h = 2 dx, α = `alpha`), settled
/// `settle`, then moved along +x at `speed` over `travel` centred in the
/// box; the force against the motion is averaged over the middle half of
/// the travel.
#[derive(Debug, Clone, Serialize)]
pub struct DragCase {
    pub radius: f64,
    pub dx: f64,
    pub speed: f64,
    pub travel: f64,
    pub column: f64,
    pub width: f64,
    pub settle: f64,
    /// Artificial viscosity α of the fluid [-].
    pub alpha: f64,
    /// `solver.boundary_friction`: α between fluid and boundary particles
    /// [-] (0: the tool slips).
    pub friction: f64,
}

impl DragCase {
    /// R 0.06 m at dx 0.03 m in a 0.6 × 0.6 m box, a 0.4 m column, settled
    /// 1.5 s, 0.3 m of travel, the `hydrostatic` scene's α = 0.1, the
    /// default boundary friction.
    pub fn new(speed: f64) -> DragCase {
        DragCase {
            radius: 0.06,
            dx: 0.03,
            speed,
            travel: 0.3,
            column: 0.4,
            width: 0.6,
            settle: 1.5,
            alpha: 0.1,
            friction: crate::params::SolverParams::default().boundary_friction,
        }
    }
}

/// What a drag run measured, beside the Schiller–Naumann correlation
/// (Schiller & Naumann 1933; Clift, Grace & Weber 1978, valid for
/// Re < 800): C_D = 24/Re·(1 + 0.15·Re^0.687) for a no-slip sphere in
/// unbounded fluid.
#[derive(Debug, Clone, Serialize)]
pub struct DragForce {
    /// Mean force against the motion [N].
    pub force: f64,
    /// C_D = 2F / (ρ0·U²·πR²) [-].
    pub cd: f64,
    /// Re = U·2R/ν with ν = α·h·c/10, the shear viscosity Monaghan's
    /// artificial viscosity stands for in 3-D (Monaghan 2005) [-].
    pub re: f64,
    /// Schiller–Naumann at that Re [-].
    pub cd_reference: f64,
    /// Standard deviation of the force over the window's steps / mean [-].
    pub noise: f64,
    /// Sphere diameter / box width [-]: the walls' blockage.
    pub blockage: f64,
    pub particles: usize,
    pub wall_s: f64,
}

/// Schiller–Naumann drag coefficient of a sphere at Reynolds number `re`.
pub fn schiller_naumann(re: f64) -> f64 {
    24.0 / re * (1.0 + 0.15 * re.powf(0.687))
}

/// Runs a drag case.
pub fn drag_force(case: &DragCase) -> DragForce {
    let shape = ToolShape::Sphere {
        radius: case.radius,
    };
    let mut sub = SubmergedCase::issue16(shape, case.dx, 0.5 * case.column);
    sub.column = case.column;
    sub.width = case.width;
    let mut scene = sub.scene();
    // settled where the travel starts: a first target elsewhere would move
    // the tool there at `max_tool_speed` and stir the fluid it then crosses
    let x0 = 0.5 * case.width - 0.5 * case.travel;
    scene.tools[0].position[0] = x0;
    scene.solver.viscosity = case.alpha;
    scene.solver.boundary_friction = case.friction;
    // the travel's speed, not the node's safety cap
    scene.solver.max_tool_speed = scene.solver.max_tool_speed.max(2.0 * case.speed);
    let t0 = std::time::Instant::now();
    let mut s = Solver::new(&scene).expect("valid scene");
    let dt = s.params().dt;
    for _ in 0..(case.settle / dt).round() as usize {
        s.step().expect("stable");
    }
    let start = s.tools()[0].pose;
    let n = (case.travel / case.speed / dt).round() as usize;
    let mut fx = Vec::new();
    for k in 1..=n {
        let mut pose = start;
        pose.translation.vector.x = x0 + case.speed * dt * k as f64;
        s.set_tool_target(0, pose).expect("finite");
        s.step().expect("stable");
        if k > n / 4 && k <= 3 * n / 4 {
            fx.push(-s.tools()[0].wrench.force.x);
        }
    }
    let mean = fx.iter().sum::<f64>() / fx.len().max(1) as f64;
    let sd = sample_std(&fx, mean);
    let rho0 = s.params().rest_density;
    let area = PI * case.radius * case.radius;
    let nu = case.alpha * s.h() * s.sound_speed() / 10.0;
    let re = case.speed * 2.0 * case.radius / nu;
    DragForce {
        force: mean,
        cd: 2.0 * mean / (rho0 * case.speed * case.speed * area),
        re,
        cd_reference: schiller_naumann(re),
        noise: sd / mean.abs().max(1e-12),
        blockage: 2.0 * case.radius / case.width,
        particles: s.fluid().len(),
        wall_s: t0.elapsed().as_secs_f64(),
    }
}

/// The tool's wrench over the averaging window: mean force and torque, and
/// every step's vertical force.
struct Averaged {
    force: Vector3<f64>,
    torque: Vector3<f64>,
    fz: Vec<f64>,
    dt: f64,
}

/// Steps `case.average` of simulated time; `step` steps once and returns
/// the tool's (force, torque).
fn average_wrench(
    case: &SubmergedCase,
    dt: f64,
    mut step: impl FnMut() -> (Vector3<f64>, Vector3<f64>),
) -> Averaged {
    let n_avg = ((case.average / dt).round() as usize).max(1);
    let (mut f, mut tq) = (Vector3::zeros(), Vector3::zeros());
    let mut fz = Vec::with_capacity(n_avg);
    for _ in 0..n_avg {
        let (force, torque) = step();
        f += force;
        fz.push(force.z);
        // The tool's frame origin is its centre of volume, which is the
        // centre of buoyancy of a fully submerged tool.
        tq += torque;
    }
    Averaged {
        force: f / n_avg as f64,
        torque: tq / n_avg as f64,
        fz,
        dt,
    }
}

/// The figures of an averaged wrench against Archimedes, `dx` the spacing
/// the excess is counted in.
fn figures(
    case: &SubmergedCase,
    w: &Averaged,
    s: &Solver,
    dx: f64,
    t0: std::time::Instant,
) -> SubmergedForce {
    let (f, tq, fz) = (w.force, w.torque, &w.fz);
    let v = shape_volume(&case.shape);
    let arch = s.params().rest_density * s.gravity().norm() * v;
    let l = smallest_half_size(&case.shape);
    let r_eq = (3.0 * v / (4.0 * PI)).cbrt();
    let vertical = f.z / arch;
    let sd = sample_std(fz, f.z);
    SubmergedForce {
        vertical,
        horizontal: (f.x * f.x + f.y * f.y).sqrt() / arch,
        torque: tq.norm() / (arch * l),
        noise: sd / arch,
        noise_10ms: block_std(fz, ((0.01 / w.dt).round() as usize).max(1)) / arch,
        excess_spacings: (vertical.max(0.0).cbrt() - 1.0) * r_eq / dx,
        inside_weight: inside_mass(s) * s.gravity().norm() / arch,
        particles: s.fluid().len(),
        wall_s: t0.elapsed().as_secs_f64(),
    }
}

/// Mass of the fluid inside the first tool's boundary layer (the shape
/// inset by `tool_inset` of the tools' sampling spacing) [kg].
fn inside_mass(s: &Solver) -> f64 {
    let t = &s.tools()[0];
    let layer =
        crate::boundary::inset_shape(&t.spec.shape, s.params().tool_inset * s.tool_spacing());
    let inv = t.pose.inverse();
    let f = s.fluid();
    f.pos
        .iter()
        .zip(&f.mass)
        .filter(|(p, _)| {
            crate::boundary::tool_contains(&layer, &(inv * nalgebra::Point3::from(**p)).coords, 0.0)
        })
        .map(|(_, m)| m)
        .sum::<f64>()
        + 0.0 // an empty sum is −0
}

/// Standard deviation of the means of consecutive blocks of `k` values
/// (the incomplete last block left out); 0 with fewer than two blocks.
fn block_std(x: &[f64], k: usize) -> f64 {
    let means: Vec<f64> = x
        .chunks_exact(k)
        .map(|c| c.iter().sum::<f64>() / k as f64)
        .collect();
    if means.len() < 2 {
        return 0.0;
    }
    let m = means.iter().sum::<f64>() / means.len() as f64;
    sample_std(&means, m)
}

/// Sample standard deviation (n − 1) of `x` about its mean `mean`, in two
/// passes (the spread is a few percent of values of order ρ0·g·V); 0 for
/// fewer than two values.
fn sample_std(x: &[f64], mean: f64) -> f64 {
    (x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (x.len().max(2) - 1) as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::block_std;

    /// Blocks of two of 1, 3, 5, 7 have means 2 and 6: standard deviation
    /// 2·√2 (sample, n − 1); the odd value left over is not a block.
    /// Schiller & Naumann (1933): C_D = 24/Re·(1 + 0.15·Re^0.687), by
    /// hand 24·1.15 = 27.6 at Re = 1 and 0.24·(1 + 0.15·100^0.687) = 1.092
    /// at Re = 100.
    #[test]
    fn schiller_naumann_at_known_points() {
        assert!((super::schiller_naumann(1.0) - 27.6).abs() < 1e-9);
        assert!((super::schiller_naumann(100.0) - 1.09).abs() < 0.01);
    }

    /// The shaken tool's path: still until the start, the amplitude a
    /// quarter period in, minus it at three quarters, back at each period's
    /// end and after the last (a triangle wave: linear in between).
    #[test]
    fn a_shaken_tool_returns_where_it_was() {
        use crate::scene::ToolShape;
        let mut case = super::SubmergedCase::issue16(ToolShape::Sphere { radius: 0.06 }, 0.03, 0.3);
        case.shake = Some([0.5, 0.4, 1.0, 0.8]);
        let scene = case.scene();
        let tool = &scene.tools[0];
        let path = tool.path.as_ref().expect("a path");
        let z = |t: f64| path.pose_at(t).translation.vector.z - tool.position[2];
        for (t, want) in [
            (0.5, 0.0),
            (1.1, 0.015),
            (1.3, -0.015),
            (1.4, 0.0),
            (1.5, 0.015),
            (1.15, 0.0075),
            (9.0, 0.0),
        ] {
            assert!((z(t) - want).abs() < 1e-12, "at {t} s: {}", z(t));
        }
        assert!(
            super::SubmergedCase::issue16(ToolShape::Sphere { radius: 0.06 }, 0.03, 0.3)
                .scene()
                .tools[0]
                .path
                .is_none()
        );
    }

    #[test]
    fn block_std_of_known_blocks() {
        let s = block_std(&[1.0, 3.0, 5.0, 7.0, 100.0], 2);
        assert!((s - 8f64.sqrt()).abs() < 1e-12, "{s}");
        assert_eq!(block_std(&[1.0, 2.0], 2), 0.0);
    }
}
