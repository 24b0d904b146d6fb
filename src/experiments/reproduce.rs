//! `sph reproduce`: the paper's 1-DOF model (method.md §3) and its §4
//! experiment, with every compensation mode of this project.

use super::progress::Progress;
use crate::compensation::CompensationMode;
use crate::scene::Scene;
use crate::sim::{Checkpoint, Simulation};
use anyhow::Context;
use plotters::prelude::*;
use rayon::prelude::*;
use serde::Serialize;
use std::fmt::Write as _;
use std::path::Path;

// ----- 1-DOF model ----------------------------------------------------------

/// Parameters of the 1-DOF model (the paper's Fig. 4 values by default).
#[derive(Debug, Clone, Serialize)]
pub struct OneDofParams {
    /// Kernel radius h [m]. Paper: 0.15.
    pub h: f64,
    /// Initial mass of every particle [kg]. Paper: 1.
    pub mass: f64,
    /// Feedback gain β (pressure spring) [Pa-like]. Paper: 50.
    pub beta: f64,
    /// Damper between neighbours [N·s/m] (the paper gives none; ours).
    pub damping: f64,
    /// Time over which k vanishes [s]. Paper: 1.
    pub vanish_time: f64,
    /// Simulated time [s]. Paper: 10.
    pub duration: f64,
    /// Time step [s].
    pub dt: f64,
}

impl Default for OneDofParams {
    fn default() -> Self {
        OneDofParams {
            h: 0.15,
            mass: 1.0,
            beta: 50.0,
            damping: 0.5,
            vanish_time: 1.0,
            duration: 10.0,
            dt: 1e-4,
        }
    }
}

/// One sample of the 1-DOF model.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct OneDofSample {
    pub t: f64,
    /// Position of particle i [m].
    pub x_i: f64,
    /// Sum of velocities of the free particles, v_i + v_k [m/s].
    pub sum_v: f64,
    /// Total kinetic energy ½ Σ m v² [J].
    pub kinetic_energy: f64,
}

/// The 1-DOF model (Fig. 4, our reading): on the x axis, particle j fixed at
/// 0, i at h/2, the vanishing particle k at h, and a fixed particle l at
/// 3h/2 that stands for the rest of the fluid and keeps i and k confined
/// (i and k are free). Each particle has a density ρ_a = Σ_b m_b W(r_ab) with
/// the 1-D spiky shape W = (1 − r/h)³/h and a pressure P_a = β(ρ_a/ρ0_a − 1),
/// ρ0_a its initial density, so the start is at rest; the pressure springs
/// act in the symmetric SPH form F_a = −m_a Σ_b m_b (P_a/ρ_a² + P_b/ρ_b²) ∂W/∂x_a,
/// and dampers c·(v_b − v_a) join neighbours within h. m_k goes linearly to 0
/// over `vanish_time`, its mass going equally to m_i and m_j. `mode` adds
/// eq (14) in the `paper` or `paper_all` reading (other modes act as off).
pub fn one_dof(p: &OneDofParams, mode: CompensationMode) -> Vec<OneDofSample> {
    const N: usize = 4;
    let free = [false, true, true, false];
    let h = p.h;
    let w = |r: f64| {
        if r < h {
            (1.0 - r / h).powi(3) / h
        } else {
            0.0
        }
    };
    let dw = |r: f64| {
        if r < h {
            -3.0 * (1.0 - r / h).powi(2) / (h * h)
        } else {
            0.0
        }
    };
    let mut x = [0.0, 0.5 * h, h, 1.5 * h];
    let mut v = [0.0; N];
    let masses = |t: f64| {
        let r = (t / p.vanish_time).clamp(0.0, 1.0);
        let m = p.mass;
        [m * (1.0 + 0.5 * r), m * (1.0 + 0.5 * r), m * (1.0 - r), m]
    };
    let rates = |t: f64| {
        if t < p.vanish_time {
            let d = p.mass / p.vanish_time;
            [0.5 * d, 0.5 * d, -d, 0.0]
        } else {
            [0.0; N]
        }
    };
    let density = |x: &[f64; N], m: &[f64; N]| {
        let mut rho = [0.0; N];
        for a in 0..N {
            for b in 0..N {
                rho[a] += m[b] * w((x[a] - x[b]).abs());
            }
        }
        rho
    };
    let rho0 = density(&x, &masses(0.0));
    let steps = (p.duration / p.dt).round() as usize;
    let every = ((0.01 / p.dt).round() as usize).max(1);
    let mut out = Vec::new();
    for s in 0..=steps {
        let t = s as f64 * p.dt;
        let m = masses(t);
        let md = rates(t);
        let rho = density(&x, &m);
        let pr: Vec<f64> = (0..N).map(|a| p.beta * (rho[a] / rho0[a] - 1.0)).collect();
        if s % every == 0 {
            let ke = 0.5 * (0..N).map(|a| m[a] * v[a] * v[a]).sum::<f64>();
            out.push(OneDofSample {
                t,
                x_i: x[1],
                sum_v: v[1] + v[2],
                kinetic_energy: ke,
            });
        }
        let mut acc = [0.0; N];
        for a in 0..N {
            if !free[a] || m[a] <= 0.0 {
                continue;
            }
            let mut f = 0.0;
            for b in 0..N {
                let d = x[a] - x[b];
                let r = d.abs();
                if a == b || r >= h {
                    continue;
                }
                let grad = dw(r) * d.signum();
                f -= m[a] * m[b] * (pr[a] / (rho[a] * rho[a]) + pr[b] / (rho[b] * rho[b])) * grad;
                f += p.damping * (v[b] - v[a]);
                let include = match mode {
                    CompensationMode::Paper => md[b] >= 0.0,
                    CompensationMode::PaperAll => true,
                    _ => false,
                };
                if include && m[b] > 0.0 {
                    let mb = m[b].max(0.1 * p.mass);
                    acc[a] -= 2.0 * md[b] / mb * (v[a] - v[b]);
                }
            }
            acc[a] += f / m[a];
        }
        for a in 0..N {
            if free[a] {
                v[a] += acc[a] * p.dt;
                x[a] += v[a] * p.dt;
            }
        }
    }
    out
}

fn line_plot(
    path: &Path,
    title: &str,
    ylabel: &str,
    series: &[(String, Vec<(f64, f64)>)],
    vline: Option<f64>,
) -> anyhow::Result<()> {
    let root = SVGBackend::new(path, (900, 500)).into_drawing_area();
    root.fill(&WHITE)?;
    let xmax = series
        .iter()
        .flat_map(|s| s.1.iter().map(|p| p.0))
        .fold(0.0, f64::max);
    let ymin = series
        .iter()
        .flat_map(|s| s.1.iter().map(|p| p.1))
        .fold(f64::MAX, f64::min)
        .min(0.0);
    let ymax = series
        .iter()
        .flat_map(|s| s.1.iter().map(|p| p.1))
        .fold(f64::MIN, f64::max);
    let pad = (ymax - ymin).abs().max(1e-9) * 0.05;
    let mut chart = ChartBuilder::on(&root)
        .caption(title, ("sans-serif", 18))
        .margin(10)
        .x_label_area_size(35)
        .y_label_area_size(70)
        .build_cartesian_2d(0.0..xmax, (ymin - pad)..(ymax + pad))?;
    chart
        .configure_mesh()
        .x_desc("t [s]")
        .y_desc(ylabel)
        .draw()?;
    let colours = [
        BLACK,
        RED,
        BLUE,
        GREEN,
        MAGENTA,
        CYAN,
        RGBColor(255, 140, 0),
    ];
    for (k, (name, pts)) in series.iter().enumerate() {
        let c = colours[k % colours.len()];
        chart
            .draw_series(LineSeries::new(pts.iter().copied(), c.stroke_width(2)))?
            .label(name.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], c.stroke_width(2)));
    }
    if let Some(t) = vline {
        chart.draw_series(LineSeries::new(
            vec![(t, ymin - pad), (t, ymax + pad)],
            RGBColor(150, 150, 150),
        ))?;
    }
    chart
        .configure_series_labels()
        .border_style(BLACK)
        .background_style(WHITE.mix(0.8))
        .draw()?;
    root.present()?;
    Ok(())
}

/// Summary of the 1-DOF reproduction for one mode.
#[derive(Debug, Clone, Serialize)]
pub struct OneDofSummary {
    pub mode: String,
    pub peak_kinetic_energy: f64,
    pub peak_time_s: f64,
    /// The paper's finding: the peak comes before k has vanished.
    pub peak_before_vanished: bool,
}

/// `sph reproduce one-dof --out DIR`.
pub fn reproduce_one_dof(out: &Path) -> anyhow::Result<Vec<OneDofSummary>> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let p = OneDofParams::default();
    let modes = [
        CompensationMode::Off,
        CompensationMode::Paper,
        CompensationMode::PaperAll,
    ];
    let runs: Vec<(CompensationMode, Vec<OneDofSample>)> =
        modes.iter().map(|&m| (m, one_dof(&p, m))).collect();
    let mut csv = String::from("mode,t,x_i,sum_v,kinetic_energy\n");
    let mut summaries = Vec::new();
    for (m, r) in &runs {
        for s in r {
            writeln!(
                csv,
                "{},{:.4},{:.9e},{:.9e},{:.9e}",
                m.name(),
                s.t,
                s.x_i,
                s.sum_v,
                s.kinetic_energy
            )?;
        }
        let (tp, kp) = r
            .iter()
            .map(|s| (s.t, s.kinetic_energy))
            .fold((0.0, 0.0), |a, b| if b.1 > a.1 { b } else { a });
        summaries.push(OneDofSummary {
            mode: m.name().into(),
            peak_kinetic_energy: kp,
            peak_time_s: tp,
            peak_before_vanished: tp < p.vanish_time,
        });
    }
    std::fs::write(out.join("one_dof.csv"), csv)?;
    // Plots show off and paper; paper_all diverges (its peak is ~100x
    // larger and would flatten the others); its values are in the CSV.
    let pick = |f: fn(&OneDofSample) -> f64| -> Vec<(String, Vec<(f64, f64)>)> {
        runs.iter()
            .filter(|(m, _)| *m != CompensationMode::PaperAll)
            .map(|(m, r)| {
                (
                    m.name().to_string(),
                    r.iter().map(|s| (s.t, f(s))).collect(),
                )
            })
            .collect()
    };
    line_plot(
        &out.join("fig5_position_i.svg"),
        "1-DOF model: position of particle i (Fig. 5)",
        "x_i [m]",
        &pick(|s| s.x_i),
        Some(p.vanish_time),
    )?;
    line_plot(
        &out.join("fig6_sum_velocity.svg"),
        "1-DOF model: sum of velocities (Fig. 6)",
        "v_i + v_k [m/s]",
        &pick(|s| s.sum_v),
        Some(p.vanish_time),
    )?;
    line_plot(
        &out.join("fig7_kinetic_energy.svg"),
        "1-DOF model: total kinetic energy (Fig. 7)",
        "KE [J]",
        &pick(|s| s.kinetic_energy),
        Some(p.vanish_time),
    )?;
    std::fs::write(
        out.join("one_dof.json"),
        serde_json::to_string_pretty(&(&p, &summaries))?,
    )?;
    Ok(summaries)
}

// ----- §4 experiment --------------------------------------------------------

/// Settling protocol: `damped_s` seconds with artificial viscosity
/// `damped_alpha`, then `quiet_s` seconds at the scene's own viscosity.
#[derive(Debug, Clone, Serialize)]
pub struct Settle {
    pub damped_s: f64,
    pub damped_alpha: f64,
    pub quiet_s: f64,
}

pub const SETTLE: Settle = Settle {
    damped_s: 3.0,
    damped_alpha: 0.5,
    quiet_s: 1.0,
};

/// Steps of one [`settle`] at time step `dt`.
fn settle_steps(s: &Settle, dt: f64) -> (usize, usize) {
    (
        (s.damped_s / dt).round() as usize,
        (s.quiet_s / dt).round() as usize,
    )
}

fn settle(sim: &mut Simulation, s: &Settle, progress: &dyn Progress) -> anyhow::Result<()> {
    let mut p = sim.solver().params().clone();
    let alpha = p.viscosity;
    p.viscosity = s.damped_alpha;
    sim.solver_mut().set_params(p.clone())?;
    let (damped, quiet) = settle_steps(s, p.dt);
    for _ in 0..damped {
        sim.step()?;
        progress.advance(1);
    }
    p.viscosity = alpha;
    sim.solver_mut().set_params(p)?;
    for _ in 0..quiet {
        sim.step()?;
        progress.advance(1);
    }
    Ok(())
}

/// The settled 800- and 600-particle states of `paper_box`; `progress`
/// sees them as one stage, "settle", in steps.
pub fn settled_states(
    threads: usize,
    progress: &dyn Progress,
) -> anyhow::Result<(Scene, Checkpoint, Checkpoint)> {
    let mut scene = Scene::builtin("paper_box").expect("built-in");
    scene.solver.threads = threads;
    scene.adaptation.enabled = false;
    scene.adaptation.transition_time = 0.0;
    let mut sim = Simulation::new(&scene)?;
    let (damped, quiet) = settle_steps(&SETTLE, sim.solver().params().dt);
    progress.stage("settle", 2 * (damped + quiet) as u64, "steps");
    settle(&mut sim, &SETTLE, progress)?;
    let s800 = sim.checkpoint().expect("no transition");
    sim.request_count(600)?; // T_b = 0: instant
    settle(&mut sim, &SETTLE, progress)?;
    let s600 = sim.checkpoint().expect("no transition");
    Ok((scene, s800, s600))
}

/// One arm of the experiment.
#[derive(Debug, Clone, Serialize)]
pub struct Arm {
    pub direction: String,
    pub transition_time_s: f64,
    pub mode: String,
    /// ∫ Σ|v|² dt over the window [m²/s]; None if the run diverged.
    pub integral: Option<f64>,
    pub ratio_to_off: Option<f64>,
    pub peak_sum_v2: Option<f64>,
    /// Max over the window of the max compression [% of ρ0].
    pub density_error_max_pct: Option<f64>,
    /// Time from the end of the transition until Σ|v|² stays below twice
    /// the no-transition baseline's mean [s]; None if it never does.
    pub settle_time_s: Option<f64>,
    pub diverged: bool,
    #[serde(skip)]
    pub series: Vec<(f64, f64)>,
}

/// Window after the transition's end over which Σ|v|² is integrated [s].
pub const WINDOW_AFTER_S: f64 = 4.0;

/// Steps of an arm with transition time `tb` at time step `dt`.
fn arm_steps(tb: f64, dt: f64) -> usize {
    ((tb + WINDOW_AFTER_S) / dt).round() as usize
}

#[allow(clippy::too_many_arguments)]
fn run_arm(
    scene: &Scene,
    start: &Checkpoint,
    target: Option<usize>,
    tb: f64,
    mode: CompensationMode,
    direction: &str,
    baseline_mean: Option<f64>,
    progress: &dyn Progress,
) -> Arm {
    let mut sc = scene.clone();
    sc.adaptation.transition_time = tb;
    sc.adaptation.compensation = mode;
    sc.adaptation.max_particles = 800;
    let mut sim = Simulation::new(&sc).expect("valid scene");
    sim.restore(start);
    let t0 = sim.solver().time();
    if let Some(n) = target {
        sim.request_count(n).expect("in range");
    }
    let dt = sc.solver.dt;
    let steps = arm_steps(tb, dt);
    let mut series = Vec::with_capacity(steps / 10 + 1);
    let mut integral = 0.0;
    let mut peak: f64 = 0.0;
    let mut err: f64 = 0.0;
    let mut last_above = None;
    let mut diverged = false;
    let mut done = 0;
    for k in 0..steps {
        done += 1;
        progress.advance(1);
        match sim.step() {
            Ok(r) => {
                let sv = r.step.sum_v2;
                if !sv.is_finite() || r.step.quarantined > 0 {
                    diverged = true;
                    break;
                }
                integral += sv * dt;
                peak = peak.max(sv);
                err = err.max(r.step.density_error_max_pct);
                if let Some(b) = baseline_mean {
                    if sv > 2.0 * b {
                        last_above = Some(r.step.time - t0);
                    }
                }
                if k % 10 == 0 {
                    series.push((r.step.time - t0, sv));
                }
            }
            Err(_) => {
                diverged = true;
                break;
            }
        }
    }
    // A diverged arm's remaining steps count as done.
    progress.advance((steps - done) as u64);
    let some = |v: f64| if diverged { None } else { Some(v) };
    Arm {
        direction: direction.into(),
        transition_time_s: tb,
        mode: mode.name().into(),
        integral: some(integral),
        ratio_to_off: None,
        peak_sum_v2: some(peak),
        density_error_max_pct: some(err),
        settle_time_s: if diverged || baseline_mean.is_none() {
            None
        } else {
            Some(last_above.map(|t| (t - tb).max(0.0)).unwrap_or(0.0))
        },
        diverged,
        series,
    }
}

/// The transition times of Table 1.
pub const TB: [f64; 4] = [1.0, 2.0, 4.0, 8.0];

/// `sph reproduce paper --out DIR`. Long (about 140 lines): the settle,
/// the arms from one checkpoint, the table and the plots are one
/// experiment, written in the order docs/reproduction.md describes it.
///
/// `progress` sees three stages, in steps: "settle", "baselines" (the runs
/// without a transition) and "transitions" (one arm per direction, T_b and
/// mode); the arms run in parallel and advance it from their threads.
pub fn reproduce_paper(
    out: &Path,
    modes: &[CompensationMode],
    progress: &dyn Progress,
) -> anyhow::Result<Vec<Arm>> {
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let (scene, s800, s600) = settled_states(1, progress)?;
    let dt = scene.solver.dt;
    let tb_steps: usize = TB.iter().map(|&tb| arm_steps(tb, dt)).sum();
    progress.stage("baselines", 2 * tb_steps as u64, "steps");
    // Baselines: no transition, same windows (for the settle criterion and
    // to show the floor the integrals sit on).
    let base: Vec<(String, f64, Arm)> = ["decrease", "increase"]
        .par_iter()
        .flat_map(|d| TB.par_iter().map(move |&tb| (d.to_string(), tb)))
        .map(|(d, tb)| {
            let start = if d == "decrease" { &s800 } else { &s600 };
            let a = run_arm(
                &scene,
                start,
                None,
                tb,
                CompensationMode::Off,
                &d,
                None,
                progress,
            );
            (d, tb, a)
        })
        .collect();
    let mut jobs = Vec::new();
    for d in ["decrease", "increase"] {
        for tb in TB {
            for &m in modes {
                jobs.push((d, tb, m));
            }
        }
    }
    progress.stage("transitions", (2 * modes.len() * tb_steps) as u64, "steps");
    let mut arms: Vec<Arm> = jobs
        .par_iter()
        .map(|&(d, tb, m)| {
            let (start, target) = if d == "decrease" {
                (&s800, 600)
            } else {
                (&s600, 800)
            };
            let b = base
                .iter()
                .find(|b| b.0 == d && b.1 == tb)
                .and_then(|b| b.2.integral)
                .map(|i| i / (tb + WINDOW_AFTER_S));
            let a = run_arm(&scene, start, Some(target), tb, m, d, b, progress);
            progress.note(&format!("{d} T_b = {tb} s {} done", m.name()));
            a
        })
        .collect();
    for k in 0..arms.len() {
        let off = arms
            .iter()
            .find(|a| {
                a.direction == arms[k].direction
                    && a.transition_time_s == arms[k].transition_time_s
                    && a.mode == "off"
            })
            .and_then(|a| a.integral);
        arms[k].ratio_to_off = match (arms[k].integral, off) {
            (Some(i), Some(o)) if o > 0.0 => Some(i / o),
            _ => None,
        };
    }
    // Files: table1.json, table1.md, series CSV, plots.
    std::fs::write(
        out.join("table1.json"),
        serde_json::to_string_pretty(&arms)?,
    )?;
    let mut md = String::new();
    writeln!(md, "| direction | T_b [s] | mode | ∫Σ\\|v\\|² dt [m²/s] | ratio to off | peak Σ\\|v\\|² [m²/s²] | max density error [%] | settle time [s] |")?;
    writeln!(md, "|---|---|---|---|---|---|---|---|")?;
    let f = |v: Option<f64>, p: usize| {
        v.map(|x| format!("{x:.p$}"))
            .unwrap_or_else(|| "diverged".into())
    };
    for d in ["decrease", "increase"] {
        for tb in TB {
            if let Some(b) = base.iter().find(|b| b.0 == d && b.1 == tb) {
                writeln!(
                    md,
                    "| {d} | {tb} | (no transition) | {} | | {} | {} | |",
                    f(b.2.integral, 3),
                    f(b.2.peak_sum_v2, 3),
                    f(b.2.density_error_max_pct, 2)
                )?;
            }
            for a in arms
                .iter()
                .filter(|a| a.direction == d && a.transition_time_s == tb)
            {
                writeln!(
                    md,
                    "| {d} | {tb} | {} | {} | {} | {} | {} | {} |",
                    a.mode,
                    f(a.integral, 3),
                    f(a.ratio_to_off, 3),
                    f(a.peak_sum_v2, 3),
                    f(a.density_error_max_pct, 2),
                    f(a.settle_time_s, 2)
                )?;
            }
        }
    }
    std::fs::write(out.join("table1.md"), &md)?;
    let mut csv = String::from("direction,transition_time_s,mode,t,sum_v2\n");
    let rows = arms
        .iter()
        .map(|a| (a, a.mode.as_str()))
        .chain(base.iter().map(|b| (&b.2, "none")));
    for (a, mode) in rows {
        for (t, v) in &a.series {
            writeln!(
                csv,
                "{},{},{},{:.3},{:.6e}",
                a.direction, a.transition_time_s, mode, t, v
            )?;
        }
    }
    std::fs::write(out.join("sum_v2.csv"), csv)?;
    for d in ["decrease", "increase"] {
        for tb in [1.0, 4.0] {
            let series: Vec<(String, Vec<(f64, f64)>)> = arms
                .iter()
                // paper_all's Σ|v|² is 10³–10⁴ times the others': it is in
                // the table and the CSV, not in the plots.
                .filter(|a| {
                    a.direction == d
                        && a.transition_time_s == tb
                        && !a.diverged
                        && a.mode != "paper_all"
                })
                .map(|a| (a.mode.clone(), a.series.clone()))
                .collect();
            let name = format!("sum_v2_{d}_tb{tb}.svg");
            let title = format!(
                "paper_box {d} ({}), T_b = {tb} s: Σ|v|² (Figs. 9–10)",
                if d == "decrease" {
                    "800 → 600"
                } else {
                    "600 → 800"
                }
            );
            line_plot(&out.join(name), &title, "Σ|v|² [m²/s²]", &series, Some(tb))?;
        }
    }
    Ok(arms)
}
