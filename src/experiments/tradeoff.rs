//! `sph tradeoff`: what accuracy a given cost buys. Sweeps resolution,
//! stiffness and dt on `hydrostatic` and `dam_break_tall` and measures, for
//! each point, the cost (compute seconds per simulated second, and the
//! real-time capacity it implies) and the accuracy (density error,
//! hydrostatic pressure error or dam-break front error, mechanical energy
//! change; on `hydrostatic` also the pressure near the floor and the force
//! on a submerged sphere, with the tools' boundary handling as a variant).

use super::progress::Progress;
use super::validate::{self, RunStats};
use crate::scene::Scene;
use anyhow::Context;
use plotters::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

/// One point of the sweep.
#[derive(Debug, Clone, Serialize)]
pub struct Point {
    pub scene: String,
    /// What differs from the shipped scene.
    pub variant: String,
    pub particles: usize,
    pub spacing_m: f64,
    pub stiffness_pa: f64,
    pub dt_s: f64,
    /// Most sub-steps the CFL check split a step into (a dt beyond the
    /// bound costs as much as the dt it is split into).
    pub substeps_max: u32,
    /// Compute seconds per simulated second (wall time in the solver / simulated time).
    pub cost_s_per_s: f64,
    /// Particles that would hold real time at this setting, particles / cost
    /// (cost taken as linear in the count, docs/performance.md).
    pub realtime_capacity: f64,
    pub density_error_mean_pct: f64,
    pub density_error_max_pct: f64,
    /// Worst hydrostatic probe error [%] (hydrostatic only).
    pub hydrostatic_error_pct: Option<f64>,
    /// Worst dam-break front error against the reference data [%] (dam_break_tall only).
    pub front_error_pct: Option<f64>,
    /// Pressure one kernel radius above the floor (the deepest plane of
    /// `validate::hydrostatic_profile_scene`, 3 × 3 points) against
    /// ρ0·g·depth, signed [%] (hydrostatic only): what the walls' boundary
    /// handling gives the fluid beside them.
    pub wall_pressure_error_pct: Option<f64>,
    /// Vertical force on a still sphere (radius 0.08 m) at mid-depth of the
    /// column against ρ0·g·V, signed [%] (hydrostatic only; settled 1.5 s,
    /// mean over 0.5 s): what the tools' boundary handling gives a haptic
    /// user.
    pub buoyancy_error_pct: Option<f64>,
    /// (E_end − E_start) / (M·g·H) with E = kinetic + gravitational energy,
    /// H the container height: the energy viscosity and the scheme removed.
    pub energy_change_rel: f64,
    /// Not dominated in (cost, mean density error, |buoyancy error| where
    /// measured) within its scene.
    pub pareto: bool,
}

/// The variants of a scene: the shipped one, two coarser resolutions, β/4
/// (then also at 2·dt) and 2·dt.
fn variants(base: &Scene, coarse: [f64; 2]) -> Vec<(String, Scene)> {
    let mut out = vec![("shipped".to_string(), base.clone())];
    for f in coarse {
        let mut s = base.clone();
        s.fluid.spacing *= f;
        out.push((format!("spacing x{f:.2}"), s));
    }
    let mut s = base.clone();
    s.solver.stiffness /= 4.0;
    out.push(("stiffness /4".into(), s.clone()));
    s.solver.dt *= 2.0;
    out.push(("stiffness /4 + dt x2".into(), s));
    let mut s = base.clone();
    s.solver.dt *= 2.0;
    out.push(("dt x2".into(), s));
    out
}

/// The accuracy figures of one point beyond the density error.
#[derive(Default)]
struct Accuracy {
    hydrostatic: Option<f64>,
    front: Option<f64>,
    wall_pressure: Option<f64>,
    buoyancy: Option<f64>,
}

fn point(scene: &Scene, variant: &str, stats: &RunStats, acc: Accuracy) -> Point {
    let m = scene.particle_count();
    let cost = stats.wall_s / stats.sim_s.max(1e-12);
    let mass_scale = {
        let s = crate::solver::Solver::new(scene).expect("valid");
        s.total_mass() * s.gravity().norm() * (scene.container.max[2] - scene.container.min[2])
    };
    Point {
        scene: scene.name.clone(),
        variant: variant.into(),
        particles: m,
        spacing_m: scene.fluid.spacing,
        stiffness_pa: scene.solver.stiffness,
        dt_s: scene.solver.dt,
        substeps_max: stats.substeps_max,
        cost_s_per_s: cost,
        realtime_capacity: m as f64 / cost.max(1e-12),
        density_error_mean_pct: stats.density_error_mean_pct,
        density_error_max_pct: stats.density_error_max_pct,
        hydrostatic_error_pct: acc.hydrostatic,
        front_error_pct: acc.front,
        wall_pressure_error_pct: acc.wall_pressure,
        buoyancy_error_pct: acc.buoyancy,
        energy_change_rel: (stats.energy_end - stats.energy_start) / mass_scale,
        pareto: false,
    }
}

/// One case of the sweep: a variant of `hydrostatic` or `dam_break_tall`.
struct Case {
    variant: String,
    scene: Scene,
    hydrostatic: bool,
}

/// The sweep's cases, in order (threads as given: 0 = all cores).
fn cases(threads: usize) -> Vec<Case> {
    let mut out = Vec::new();
    let mut hydro = Scene::builtin("hydrostatic").expect("built-in");
    hydro.solver.threads = threads;
    for (variant, scene) in variants(&hydro, [2.0, 1.25]) {
        out.push(Case {
            variant,
            scene,
            hydrostatic: true,
        });
    }
    // The tools' boundary handling: sampled on their surface, as before
    // issue 16 (only the buoyancy column can differ).
    let mut surface = hydro.clone();
    surface.solver.tool_inset = 0.0;
    out.push(Case {
        variant: "tool inset 0".into(),
        scene: surface,
        hydrostatic: true,
    });
    // The tools' samples weighed by Akinci's volumes alone, as before
    // 2026-12-24 (not by the area each stands for).
    let mut akinci = hydro.clone();
    akinci.solver.tool_volumes = crate::params::ToolVolumes::Akinci;
    out.push(Case {
        variant: "tool volumes akinci".into(),
        scene: akinci,
        hydrostatic: true,
    });
    let mut tall = Scene::builtin("dam_break_tall").expect("built-in");
    tall.solver.threads = threads;
    for (variant, mut scene) in variants(&tall, [2.0, 4.0 / 3.0]) {
        // Keep the slice at least two particles deep.
        let d = scene.fluid.spacing * 2.0;
        if scene.container.max[1] < d {
            scene.container.max[1] = d;
            scene.fluid.blocks[0].max[1] = d;
        }
        out.push(Case {
            variant,
            scene,
            hydrostatic: false,
        });
    }
    out
}

fn measure(c: &Case) -> Point {
    if c.hydrostatic {
        let validate::HydrostaticColumn { probes: r, profile } =
            validate::hydrostatic_column(&c.scene);
        let floor = profile
            .probes
            .last()
            .map(|&(_, measured, reference)| 100.0 * (measured / reference - 1.0));
        let acc = Accuracy {
            hydrostatic: Some(100.0 * r.worst_rel),
            wall_pressure: floor,
            buoyancy: Some(100.0 * (buoyancy(&c.scene) - 1.0)),
            ..Accuracy::default()
        };
        point(&c.scene, &c.variant, &r.stats, acc)
    } else {
        let (curve, stats) = validate::dam_break_front_stats(&c.scene, 3.0);
        let (worst, _) = validate::front_error(&curve, 3.0);
        let acc = Accuracy {
            front: Some(100.0 * worst),
            ..Accuracy::default()
        };
        point(&c.scene, &c.variant, &stats, acc)
    }
}

/// Vertical force / ρ0·g·V on a still sphere of radius 0.08 m (2 spacings
/// of the shipped `hydrostatic`) at mid-depth of a variant of the
/// `hydrostatic` column: its spacing, solver and threads.
fn buoyancy(hydro: &Scene) -> f64 {
    use super::forces::{submerged_force_in, SubmergedCase};
    let column = hydro.fluid.blocks[0].max[2] - hydro.fluid.blocks[0].min[2];
    let mut case = SubmergedCase::issue16(
        crate::scene::ToolShape::Sphere { radius: 0.08 },
        hydro.fluid.spacing,
        0.5 * column,
    );
    case.column = column;
    case.width = hydro.container.max[0] - hydro.container.min[0];
    case.settle = 1.5;
    case.average = 0.5;
    let mut scene = case.scene();
    scene.solver = hydro.solver.clone();
    submerged_force_in(&case, &scene).vertical
}

/// Runs the sweep once (threads as given: 0 = all cores), advancing
/// `progress` by one per case (the caller declares the stage).
pub fn sweep(threads: usize, progress: &dyn Progress) -> Vec<Point> {
    let mut pts = Vec::new();
    for c in cases(threads) {
        progress.note(&format!("{}: {}", c.scene.name, c.variant));
        pts.push(measure(&c));
        progress.advance(1);
    }
    mark_pareto(&mut pts);
    pts
}

fn mark_pareto(pts: &mut [Point]) {
    // what is minimised: cost, mean density error and, where measured,
    // |buoyancy error| (so a cheaper boundary handling that gets the force
    // wrong is not dominated by one that gets it right, nor the reverse)
    let key = |p: &Point| {
        [
            p.cost_s_per_s,
            p.density_error_mean_pct,
            p.buoyancy_error_pct.map_or(0.0, f64::abs),
        ]
    };
    for i in 0..pts.len() {
        let mine = key(&pts[i]);
        let dominated = pts.iter().any(|q| {
            let other = key(q);
            q.scene == pts[i].scene
                && other.iter().zip(&mine).all(|(a, b)| a <= b)
                && other.iter().zip(&mine).any(|(a, b)| a < b)
        });
        pts[i].pareto = !dominated;
    }
}

fn opt(v: Option<f64>) -> String {
    v.map(|x| format!("{x:.2}")).unwrap_or_default()
}

fn signed(v: Option<f64>) -> String {
    v.map(|x| format!("{x:+.2}")).unwrap_or_default()
}

/// The Markdown table.
pub fn table(pts: &[Point]) -> String {
    let mut md = String::new();
    let _ = writeln!(
        md,
        "| scene | variant | particles | dx [m] | β [Pa] | dt [s] | sub-steps | cost [s/s] | real-time capacity | mean / max density error [%] | hydrostatic error [%] | pressure at the floor [%] | sphere's buoyancy [%] | front error [%] | energy change | Pareto |"
    );
    let _ = writeln!(
        md,
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for p in pts {
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.4} | {:.0} | {:.5} | {} | {:.3} | {:.0} | {:.2} / {:.1} | {} | {} | {} | {} | {:+.3} | {} |",
            p.scene,
            p.variant,
            p.particles,
            p.spacing_m,
            p.stiffness_pa,
            p.dt_s,
            p.substeps_max,
            p.cost_s_per_s,
            p.realtime_capacity,
            p.density_error_mean_pct,
            p.density_error_max_pct,
            opt(p.hydrostatic_error_pct),
            signed(p.wall_pressure_error_pct),
            signed(p.buoyancy_error_pct),
            opt(p.front_error_pct),
            p.energy_change_rel,
            if p.pareto { "yes" } else { "" }
        );
    }
    md
}

fn plot(pts: &[Point], path: &Path) -> anyhow::Result<()> {
    let root = SVGBackend::new(path, (900, 550)).into_drawing_area();
    root.fill(&WHITE)?;
    let xmax = pts.iter().map(|p| p.cost_s_per_s).fold(0.0, f64::max) * 1.1;
    let ymax = pts
        .iter()
        .map(|p| p.density_error_mean_pct)
        .fold(0.0, f64::max)
        * 1.1;
    let mut chart = ChartBuilder::on(&root)
        .caption(
            "Cost against accuracy (Pareto front: filled, joined)",
            ("sans-serif", 18),
        )
        .margin(10)
        .x_label_area_size(40)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..xmax.max(1e-9), 0.0..ymax.max(1e-9))?;
    chart
        .configure_mesh()
        .x_desc("compute seconds per simulated second")
        .y_desc("mean density error [%]")
        .draw()?;
    for (scene, colour) in [("hydrostatic", BLUE), ("dam_break_tall", RED)] {
        let mine: Vec<&Point> = pts.iter().filter(|p| p.scene == scene).collect();
        chart
            .draw_series(mine.iter().map(|p| {
                let style = if p.pareto {
                    colour.filled()
                } else {
                    colour.stroke_width(1)
                };
                Circle::new((p.cost_s_per_s, p.density_error_mean_pct), 5, style)
            }))?
            .label(scene)
            .legend(move |(x, y)| Circle::new((x + 10, y), 5, colour.filled()));
        let mut front: Vec<(f64, f64)> = mine
            .iter()
            .filter(|p| p.pareto)
            .map(|p| (p.cost_s_per_s, p.density_error_mean_pct))
            .collect();
        front.sort_by(|a, b| a.0.total_cmp(&b.0));
        chart.draw_series(LineSeries::new(front, colour.stroke_width(1)))?;
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .draw()?;
    root.present()?;
    Ok(())
}

/// The sweep `repeats` times: accuracy is deterministic (bitwise), the cost
/// of each point is the median over the repeats.
pub fn sweep_repeated(threads: usize, repeats: usize, progress: &dyn Progress) -> Vec<Point> {
    let repeats = repeats.max(1);
    progress.stage("tradeoff", (repeats * cases(threads).len()) as u64, "cases");
    let runs: Vec<Vec<Point>> = (0..repeats).map(|_| sweep(threads, progress)).collect();
    let mut pts = runs[0].clone();
    for (k, p) in pts.iter_mut().enumerate() {
        let mut c: Vec<f64> = runs.iter().map(|r| r[k].cost_s_per_s).collect();
        c.sort_by(|a, b| a.total_cmp(b));
        p.cost_s_per_s = c[c.len() / 2];
        p.realtime_capacity = p.particles as f64 / p.cost_s_per_s.max(1e-12);
    }
    mark_pareto(&mut pts);
    pts
}

/// `sph tradeoff --out DIR`: tradeoff.csv, tradeoff.json, tradeoff.md, tradeoff.svg.
pub fn run(
    out: &Path,
    threads: usize,
    repeats: usize,
    progress: &dyn Progress,
) -> anyhow::Result<Vec<Point>> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let pts = sweep_repeated(threads, repeats, progress);
    let mut csv = String::from(
        "scene,variant,particles,spacing_m,stiffness_pa,dt_s,substeps_max,cost_s_per_s,realtime_capacity,density_error_mean_pct,density_error_max_pct,hydrostatic_error_pct,wall_pressure_error_pct,buoyancy_error_pct,front_error_pct,energy_change_rel,pareto\n",
    );
    for p in &pts {
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{},{:.6},{:.1},{:.4},{:.4},{},{},{},{},{:.6},{}",
            p.scene,
            p.variant,
            p.particles,
            p.spacing_m,
            p.stiffness_pa,
            p.dt_s,
            p.substeps_max,
            p.cost_s_per_s,
            p.realtime_capacity,
            p.density_error_mean_pct,
            p.density_error_max_pct,
            opt(p.hydrostatic_error_pct),
            opt(p.wall_pressure_error_pct),
            opt(p.buoyancy_error_pct),
            opt(p.front_error_pct),
            p.energy_change_rel,
            p.pareto
        );
    }
    std::fs::write(out.join("tradeoff.csv"), csv)?;
    std::fs::write(
        out.join("tradeoff.json"),
        serde_json::to_string_pretty(&pts)?,
    )?;
    std::fs::write(out.join("tradeoff.md"), table(&pts))?;
    plot(&pts, &out.join("tradeoff.svg"))?;
    Ok(pts)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn p(scene: &str, cost: f64, err: f64) -> Point {
        Point {
            scene: scene.into(),
            variant: String::new(),
            particles: 1,
            spacing_m: 0.0,
            stiffness_pa: 0.0,
            dt_s: 0.0,
            substeps_max: 1,
            cost_s_per_s: cost,
            realtime_capacity: 0.0,
            density_error_mean_pct: err,
            density_error_max_pct: 0.0,
            hydrostatic_error_pct: None,
            front_error_pct: None,
            wall_pressure_error_pct: None,
            buoyancy_error_pct: None,
            energy_change_rel: 0.0,
            pareto: false,
        }
    }

    /// A point is on the front unless another of its scene is no worse in
    /// both and better in one.
    #[test]
    fn pareto_front_per_scene() {
        let mut v = vec![
            p("a", 1.0, 5.0),
            p("a", 2.0, 1.0),
            p("a", 2.5, 2.0),
            p("a", 1.0, 6.0),
            p("b", 9.0, 9.0),
        ];
        mark_pareto(&mut v);
        let flags: Vec<bool> = v.iter().map(|x| x.pareto).collect();
        assert_eq!(flags, vec![true, true, false, false, true]);
    }

    /// The buoyancy error counts by its size: a point as cheap and as
    /// dense as another but with a worse force is dominated, a cheaper one
    /// with a worse force is not; points without the column compare as
    /// before.
    #[test]
    fn pareto_front_weighs_the_buoyancy_error() {
        let with = |cost: f64, b: f64| Point {
            buoyancy_error_pct: Some(b),
            ..p("a", cost, 1.0)
        };
        let mut v = vec![with(1.0, 0.4), with(1.0, -33.0), with(0.9, 33.0)];
        mark_pareto(&mut v);
        let flags: Vec<bool> = v.iter().map(|x| x.pareto).collect();
        assert_eq!(flags, vec![true, false, true]);
    }
}
