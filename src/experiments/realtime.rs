//! `sph realtime`: the node's simulation thread against the wall clock,
//! without DDS (the same loop, `live::sim_thread`), with the scene's tool
//! stirring on a scripted path and an optional CPU-burning thread over a
//! time window. Reports how the count settles and how real time holds.

use super::progress::Progress;
use crate::live::params::NodeParams;
use crate::live::sim_thread::{build_engine, spawn, Command, Shared, Status};
use crate::Scene;
use nalgebra::{Isometry3, Translation3, UnitQuaternion};
use serde::Serialize;
use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc};
use std::time::{Duration, Instant};

/// "Settled": no change of the target count for this long [s].
pub const SETTLE_TIME: f64 = 10.0;
/// The status is sampled this often [s].
const SAMPLE_PERIOD: f64 = 0.05;

/// What to run.
#[derive(Debug, Clone)]
pub struct RealtimeOptions {
    pub scene: String,
    /// Wall time to run [s].
    pub duration: f64,
    /// Solver threads (None: the scene's or node default).
    pub threads: Option<usize>,
    /// A busy thread runs over [start, end) [s of wall time].
    pub hog: Option<(f64, f64)>,
    /// Move the scene's first tool on the stirring path (unless the scene
    /// gives it a scripted path, which it then follows).
    pub stir: bool,
    /// Node parameters set on top of the defaults (`name`, YAML value).
    pub overrides: Vec<(String, String)>,
}

/// One sample of the run.
#[derive(Debug, Clone, Serialize)]
pub struct Sample {
    /// Wall time since the loop started [s].
    pub t: f64,
    pub count: usize,
    pub target: usize,
    /// Real-time factor over the last 1-s window ending at or before `t`.
    pub rtf: f64,
    /// Filtered compute time per step [s].
    pub step_cost: f64,
    /// Predicted steady cost per step at the count (model controller) [s].
    pub predicted: f64,
    pub substeps: u32,
    pub transition: bool,
    pub hog: bool,
    pub late_steps: u64,
    pub steps: u64,
    /// Threads the solver ran on.
    pub threads: usize,
}

/// The figures of a run.
#[derive(Debug, Clone, Serialize)]
pub struct RealtimeReport {
    pub scene: String,
    pub duration_s: f64,
    pub threads: usize,
    pub controller: String,
    pub calibration: Option<String>,
    pub initial_count: usize,
    pub final_count: usize,
    /// Wall time of the first 10-s stretch without a target change, from
    /// its start [s] (None: never settled).
    pub first_settle_s: Option<f64>,
    /// Target changes after the first settle.
    pub changes_after_settle: usize,
    /// Target changes in all.
    pub changes: usize,
    pub steps: u64,
    pub late_steps: u64,
    /// late_steps / (steps + dropped steps) [-].
    pub miss_fraction: f64,
    /// The same after the first settle (None: never settled).
    pub miss_fraction_settled: Option<f64>,
    /// Deadline misses per tick (the loop's older measure).
    pub tick_misses: u64,
    pub ticks: u64,
    /// Paced steps (`tick_rate` 0) that started on schedule: lateness of
    /// their start against the ideal schedule, p50 / p99 / max [ms].
    pub start_late_p50_ms: f64,
    pub start_late_p99_ms: f64,
    pub start_late_max_ms: f64,
    /// Real-time factor over the 1-s windows after the first settle.
    pub rtf_p5: f64,
    pub rtf_p50: f64,
    pub rtf_min: f64,
    /// Fraction of those windows with a factor ≥ 0.98.
    pub rtf_ok_fraction: f64,
    pub windows: usize,
    /// Wall time spent in transitions [s].
    pub transition_time_s: f64,
    /// Under the hog: seconds from its start until the first sample (1 s
    /// or more after it) from which every 1-s window stays at ≥ 0.98 and
    /// the target unchanged for 10 s (or to the hog's end).
    pub hog_regained_s: Option<f64>,
    /// Under the hog: seconds from its start to the first sample whose
    /// real-time factor is below 0.98 (a busy thread may share the cores
    /// for seconds before it takes one of ours), None if none was.
    pub hog_lost_s: Option<f64>,
    /// Seconds from that first late sample until real time is regained and
    /// settled as `hog_regained_s` counts it.
    pub hog_regained_after_loss_s: Option<f64>,
    /// After the hog: seconds from its end until the target is within 10 %
    /// of the count before it.
    pub hog_recovered_s: Option<f64>,
    pub count_before_hog: Option<usize>,
    pub count_under_hog: Option<usize>,
    /// (wall time, target) at each change.
    pub target_changes: Vec<(f64, usize)>,
    /// The model controller's decisions (wall time of the sample that saw it).
    pub decisions: Vec<(f64, crate::adapt::planner::Decision)>,
}

/// The stirring path (as the soak's peer drives it): an ellipse through the
/// fluid in the x-z plane of the default tank, period 8 s, a slow sway in y.
pub fn stir_pose(t: f64) -> Isometry3<f64> {
    let ph = 2.0 * std::f64::consts::PI * t / 8.0;
    Isometry3::from_parts(
        Translation3::new(
            0.6 + 0.35 * ph.cos(),
            0.3 + 0.15 * (ph / 5.0).sin(),
            0.15 + 0.1 * ph.sin(),
        ),
        UnitQuaternion::identity(),
    )
}

/// Runs it; `progress` sees one stage, "realtime", in milliseconds of wall
/// time, with the real-time factor and the count noted at each sample.
pub fn run(
    o: &RealtimeOptions,
    progress: &dyn Progress,
) -> anyhow::Result<(RealtimeReport, Vec<Sample>)> {
    let scene = Scene::load(&o.scene)?;
    let mut p = NodeParams::from_scene(&scene, &o.scene);
    for (k, v) in &o.overrides {
        let value = crate::live::params::parse_param_value(v).map_err(|e| anyhow::anyhow!(e))?;
        p = p
            .with_override(k, &value)
            .map_err(|e| anyhow::anyhow!("{k}: {e}"))?;
    }
    if let Some(t) = o.threads {
        p = p
            .with_override(
                "threads",
                &crate::live::params::ParamValue::Integer(t as i64),
            )
            .map_err(|e| anyhow::anyhow!(e))?;
    }
    let engine = build_engine(&scene, &p).map_err(|e| anyhow::anyhow!(e))?;
    let threads = engine.solver().threads();
    let calibration = engine.sim().calibration().map(|c| c.summary());
    let initial_count = engine.solver().fluid().len();
    let shared = Arc::new(Shared::default());
    let (tx, rx) = mpsc::channel();
    // a tool on a scripted path follows it; --stir moves a tool without one
    let has_tool = scene.tools.first().is_some_and(|t| t.path.is_none());
    let sim = spawn(scene, p.clone(), engine, shared.clone(), rx)?;
    let t0 = Instant::now();
    let stop_hog = Arc::new(AtomicBool::new(false));
    let mut hog: Option<std::thread::JoinHandle<()>> = None;
    let mut samples = Vec::new();
    let mut win: Vec<(f64, f64)> = Vec::new(); // (wall, sim) at each sample
    let mut next = 0.0;
    let mut decisions = Vec::new();
    let mut seen = 0;
    let total_ms = (o.duration * 1e3).round() as u64;
    let mut shown_ms = 0;
    progress.stage("realtime", total_ms, "ms");
    loop {
        let t = t0.elapsed().as_secs_f64();
        let ms = if t >= o.duration {
            total_ms
        } else {
            ((t * 1e3) as u64).min(total_ms)
        };
        progress.advance(ms - shown_ms);
        shown_ms = ms;
        if t >= o.duration {
            break;
        }
        let hog_on = o.hog.is_some_and(|(a, b)| t >= a && t < b);
        if hog_on && hog.is_none() {
            stop_hog.store(false, Ordering::SeqCst);
            let stop = stop_hog.clone();
            hog = Some(std::thread::spawn(move || {
                let mut x = 0u64;
                while !stop.load(Ordering::Relaxed) {
                    x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
                }
            }));
        } else if !hog_on {
            if let Some(h) = hog.take() {
                stop_hog.store(true, Ordering::SeqCst);
                let _ = h.join();
            }
        }
        if o.stir && has_tool {
            let _ = tx.send(Command::ToolTarget(0, stir_pose(t)));
        }
        if t >= next {
            next += SAMPLE_PERIOD;
            let st: Status = shared.status.lock().unwrap().clone();
            if st.ticks == 0 {
                // the loop has not published its first status yet
                std::thread::sleep(Duration::from_millis(1));
                continue;
            }
            if st.decisions != seen {
                seen = st.decisions;
                if let Some(d) = &st.last_decision {
                    decisions.push((t, d.clone()));
                }
            }
            win.push((t, st.sim_time));
            let rtf = window_rtf(&win, t);
            let r = &st.report;
            progress.note(&format!(
                "real-time factor {rtf:.2}, {} particles",
                r.step.particles
            ));
            samples.push(Sample {
                t,
                count: r.step.particles,
                target: r.target_particles,
                rtf,
                step_cost: r.compute_time_s,
                predicted: r.predicted_cost_s,
                substeps: r.step.substeps,
                transition: r.transition_progress < 1.0,
                hog: hog_on,
                late_steps: st.late_steps,
                steps: st.steps,
                threads: r.threads,
            });
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    stop_hog.store(true, Ordering::SeqCst);
    if let Some(h) = hog.take() {
        let _ = h.join();
    }
    shared.stop.store(true, Ordering::SeqCst);
    let _ = sim.join();
    let st = shared.status.lock().unwrap().clone();
    let mut rep = report(o, &p, threads, calibration, initial_count, &st, &samples);
    rep.decisions = decisions;
    Ok((rep, samples))
}

/// Real-time factor over the last full second of samples.
fn window_rtf(win: &[(f64, f64)], t: f64) -> f64 {
    let Some(&(tw, sw)) = win.last() else {
        return 1.0;
    };
    let from = win.iter().rev().find(|(a, _)| t - a >= 1.0);
    match from {
        Some(&(ta, sa)) if tw > ta => (sw - sa) / (tw - ta),
        _ => 1.0,
    }
}

/// Real time regained under a hog over [a, b) [s after a]: the first sample
/// at or after a + 1 s from which, until min(b, t + SETTLE_TIME), every
/// sample's rtf is ≥ 0.98 and no target change follows. (One sample at
/// 0.98 is not enough: a transition that starts while the loop catches up
/// falls behind again.)
fn hog_regained(s: &[Sample], changes: &[(f64, usize)], a: f64, b: f64) -> Option<f64> {
    regained_from(s, changes, a + 1.0, b).map(|t| t - a)
}

/// The first sample at or after `from`, before `b`, from which every
/// sample's rtf is ≥ 0.98 until min(b, t + SETTLE_TIME) and no target
/// change follows in that span: its time [s].
fn regained_from(s: &[Sample], changes: &[(f64, usize)], from: f64, b: f64) -> Option<f64> {
    for (i, x) in s.iter().enumerate() {
        if x.t < from || x.t >= b || x.rtf < 0.98 {
            continue;
        }
        let until = (x.t + SETTLE_TIME).min(b);
        let held = s[i..]
            .iter()
            .take_while(|y| y.t < until)
            .all(|y| y.rtf >= 0.98);
        if held && !changes.iter().any(|c| c.0 > x.t && c.0 < until) {
            return Some(x.t);
        }
    }
    None
}

/// (clock time, new target) at each change of the target.
fn target_changes(s: &[Sample]) -> Vec<(f64, usize)> {
    let mut changes = Vec::new();
    let mut prev = s.first().map(|x| x.target);
    for x in s {
        if Some(x.target) != prev {
            changes.push((x.t, x.target));
            prev = Some(x.target);
        }
    }
    changes
}

/// Under a hog over [a, b): real time regained after its start
/// (`hog_regained`), the first late sample after its start, and real time
/// regained after that sample [s]. `changes`: `target_changes(s)`.
fn report_hog(
    s: &[Sample],
    changes: &[(f64, usize)],
    (a, b): (f64, f64),
) -> (Option<f64>, Option<f64>, Option<f64>) {
    let first_late = s.iter().find(|x| x.t >= a && x.t < b && x.rtf < 0.98);
    let after_loss = first_late.and_then(|l| regained_from(s, changes, l.t, b).map(|t| t - l.t));
    (
        hog_regained(s, changes, a, b),
        first_late.map(|x| x.t - a),
        after_loss,
    )
}

fn quantile(v: &mut [f64], q: f64) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let i = ((v.len() - 1) as f64 * q).round() as usize;
    v[i]
}

/// The figures of one run from its samples. Long (about 130 lines): one
/// pass per figure of the report, each a few lines, in the report's order.
fn report(
    o: &RealtimeOptions,
    p: &NodeParams,
    threads: usize,
    calibration: Option<String>,
    initial_count: usize,
    st: &Status,
    s: &[Sample],
) -> RealtimeReport {
    let changes = target_changes(s);
    let end = s.last().map(|x| x.t).unwrap_or(0.0);
    // first settle: the first instant from which SETTLE_TIME passes with no
    // change; it starts at 0 or at a change
    let mut starts = vec![0.0];
    starts.extend(changes.iter().map(|c| c.0));
    let mut first_settle = None;
    for (k, &a) in starts.iter().enumerate() {
        let next_change = starts.get(k + 1).copied().unwrap_or(f64::INFINITY);
        if next_change - a >= SETTLE_TIME && end - a >= SETTLE_TIME {
            first_settle = Some(a);
            break;
        }
    }
    let after = first_settle.map(|a| changes.iter().filter(|c| c.0 > a).count());
    // 1-s windows after settling (outside the hog and 2·T_b + 1 s after it)
    let reaction = 2.0 * p.adapt.transition_time + 1.0;
    let disturbed = |t: f64| o.hog.is_some_and(|(a, b)| t >= a && t < b + reaction);
    let mut rtfs = Vec::new();
    if let Some(a) = first_settle {
        let mut w = a + 1.0;
        while w <= end {
            if !disturbed(w - 1.0) && !disturbed(w) {
                if let Some(x) = s.iter().find(|x| x.t >= w) {
                    rtfs.push(x.rtf);
                }
            }
            w += 1.0;
        }
    }
    let ok = rtfs.iter().filter(|&&r| r >= 0.98).count();
    let windows = rtfs.len();
    let rtf_min = rtfs.iter().copied().fold(f64::INFINITY, f64::min);
    let mut q = rtfs.clone();
    let rtf_p5 = quantile(&mut q, 0.05);
    let rtf_p50 = quantile(&mut q, 0.5);
    let tr_time: f64 = 0.0
        + s.windows(2)
            .filter(|w| w[0].transition)
            .map(|w| w[1].t - w[0].t)
            .sum::<f64>();
    // hog figures
    let (mut regained, mut recovered, mut before, mut under) = (None, None, None, None);
    let (mut lost, mut regained_after_loss) = (None, None);
    if let Some((a, b)) = o.hog {
        before = s.iter().rev().find(|x| x.t < a).map(|x| x.target);
        under = s.iter().rev().find(|x| x.t < b).map(|x| x.target);
        (regained, lost, regained_after_loss) = report_hog(s, &changes, (a, b));
        if let Some(nb) = before {
            recovered = s
                .iter()
                .find(|x| x.t >= b && (x.target as f64 - nb as f64).abs() <= 0.1 * nb as f64)
                .map(|x| x.t - b);
        }
    }
    let total = st.steps;
    let settled_misses = first_settle.and_then(|a| {
        let x0 = s.iter().find(|x| x.t >= a)?;
        let x1 = s.last()?;
        let steps = x1.steps.saturating_sub(x0.steps);
        (steps > 0).then(|| x1.late_steps.saturating_sub(x0.late_steps) as f64 / steps as f64)
    });
    RealtimeReport {
        scene: o.scene.clone(),
        duration_s: o.duration,
        threads,
        controller: p.adapt.controller.name().to_string(),
        calibration,
        initial_count,
        final_count: s.last().map(|x| x.count).unwrap_or(initial_count),
        first_settle_s: first_settle,
        changes_after_settle: after.unwrap_or(changes.len()),
        changes: changes.len(),
        steps: st.steps,
        late_steps: st.late_steps,
        miss_fraction: if total > 0 {
            st.late_steps as f64 / total as f64
        } else {
            0.0
        },
        miss_fraction_settled: settled_misses,
        tick_misses: st.deadline_misses,
        ticks: st.ticks,
        start_late_p50_ms: st.jitter.quantile(0.5) * 1e3,
        start_late_p99_ms: st.jitter.quantile(0.99) * 1e3,
        start_late_max_ms: st.jitter.max_s * 1e3,
        rtf_p5,
        rtf_p50,
        rtf_min: if rtf_min.is_finite() {
            rtf_min
        } else {
            f64::NAN
        },
        rtf_ok_fraction: if windows > 0 {
            ok as f64 / windows as f64
        } else {
            0.0
        },
        windows,
        transition_time_s: tr_time,
        hog_regained_s: regained,
        hog_lost_s: lost,
        hog_regained_after_loss_s: regained_after_loss,
        hog_recovered_s: recovered,
        count_before_hog: before,
        count_under_hog: under,
        target_changes: changes,
        decisions: Vec::new(),
    }
}

impl RealtimeReport {
    /// A human-readable summary.
    pub fn text(&self) -> String {
        let f = |x: Option<f64>| x.map(|v| format!("{v:.1} s")).unwrap_or("never".into());
        let mut out = format!(
            "scene {} for {:.0} s, {} threads, controller {}\n",
            self.scene, self.duration_s, self.threads, self.controller
        );
        if let Some(c) = &self.calibration {
            out += &format!("{c}\n");
        }
        out += &format!(
            "count {} -> {}; first settled at {}; {} target changes after it ({} in all); {:.1} s in transitions\n",
            self.initial_count,
            self.final_count,
            f(self.first_settle_s),
            self.changes_after_settle,
            self.changes,
            self.transition_time_s
        );
        out += &format!(
            "late steps {} of {} ({:.3} %; {} after settling); tick misses {} of {}\n",
            self.late_steps,
            self.steps,
            self.miss_fraction * 100.0,
            self.miss_fraction_settled
                .map(|m| format!("{:.3} %", m * 100.0))
                .unwrap_or("-".into()),
            self.tick_misses,
            self.ticks
        );
        if self.start_late_max_ms > 0.0 {
            out += &format!(
                "step start after its due time (on-schedule steps): p50 {:.3} ms, p99 {:.3} ms, max {:.3} ms\n",
                self.start_late_p50_ms, self.start_late_p99_ms, self.start_late_max_ms
            );
        }
        out += &format!(
            "real-time factor after settling, {} 1-s windows: p5 {:.3}, median {:.3}, min {:.3}; {:.1} % at >= 0.98\n",
            self.windows,
            self.rtf_p5,
            self.rtf_p50,
            self.rtf_min,
            self.rtf_ok_fraction * 100.0
        );
        if self.count_before_hog.is_some() {
            out += &format!(
                "hog: count {:?} before, {:?} under it; real time regained and settled {} after its start ({} after the first late sample, {} after the start); back within 10 % {} after its end\n",
                self.count_before_hog,
                self.count_under_hog,
                f(self.hog_regained_s),
                f(self.hog_regained_after_loss_s),
                f(self.hog_lost_s),
                f(self.hog_recovered_s)
            );
        }
        let ch: Vec<String> = self
            .target_changes
            .iter()
            .map(|(t, n)| format!("{t:.1}s:{n}"))
            .collect();
        out += &format!("target changes: {}\n", ch.join(" "));
        for (t, d) in &self.decisions {
            out += &format!(
                "  {t:.1}s: {} -> {} (model {:.0}, cost {:.3} ms, predicted there {:.3} ms, sub-steps {:.2}, band {:.3}{})\n",
                d.from,
                d.to,
                d.ideal,
                d.cost * 1e3,
                d.predicted * 1e3,
                d.substeps,
                d.dead_band,
                if d.far_behind { ", far behind" } else { "" }
            );
        }
        out
    }
}

/// Writes DIR/realtime.csv and DIR/realtime.svg.
pub fn write_outputs(dir: &Path, rep: &RealtimeReport, s: &[Sample]) -> anyhow::Result<()> {
    use plotters::prelude::*;
    std::fs::create_dir_all(dir)?;
    let mut csv = String::from(
        "t_s,count,target,rtf,step_cost_ms,predicted_ms,substeps,transition,hog,late_steps,steps,threads\n",
    );
    for x in s {
        csv += &format!(
            "{:.3},{},{},{:.4},{:.4},{:.4},{},{},{},{},{},{}\n",
            x.t,
            x.count,
            x.target,
            x.rtf,
            x.step_cost * 1e3,
            x.predicted * 1e3,
            x.substeps,
            x.transition as u8,
            x.hog as u8,
            x.late_steps,
            x.steps,
            x.threads
        );
    }
    std::fs::write(dir.join("realtime.csv"), csv)?;
    std::fs::write(
        dir.join("realtime.json"),
        serde_json::to_string_pretty(rep)?,
    )?;
    let path = dir.join("realtime.svg");
    let root = SVGBackend::new(&path, (1000, 720)).into_drawing_area();
    root.fill(&WHITE)?;
    let parts = root.split_evenly((3, 1));
    let t_end = s.last().map(|x| x.t).unwrap_or(1.0).max(1.0);
    let nmax = s.iter().map(|x| x.count.max(x.target)).max().unwrap_or(1) as f64 * 1.1;
    let mut c = ChartBuilder::on(&parts[0])
        .caption(
            format!("{}: particle count and target", rep.scene),
            ("sans-serif", 16),
        )
        .margin(8)
        .x_label_area_size(24)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_end, 0.0..nmax)?;
    c.configure_mesh().x_desc("wall time [s]").draw()?;
    c.draw_series(LineSeries::new(
        s.iter().map(|x| (x.t, x.count as f64)),
        &BLUE,
    ))?
    .label("count")
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], BLUE));
    c.draw_series(LineSeries::new(
        s.iter().map(|x| (x.t, x.target as f64)),
        &RED,
    ))?
    .label("target")
    .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], RED));
    c.configure_series_labels().border_style(BLACK).draw()?;
    let rmax = s.iter().map(|x| x.rtf).fold(1.1, f64::max);
    let mut c = ChartBuilder::on(&parts[1])
        .caption("real-time factor (1-s window)", ("sans-serif", 16))
        .margin(8)
        .x_label_area_size(24)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_end, 0.0..rmax)?;
    c.configure_mesh().x_desc("wall time [s]").draw()?;
    c.draw_series(LineSeries::new(s.iter().map(|x| (x.t, x.rtf)), &BLUE))?;
    c.draw_series(LineSeries::new(
        [(0.0, 0.98), (t_end, 0.98)],
        &BLACK.mix(0.4),
    ))?;
    let cmax = s
        .iter()
        .map(|x| x.step_cost.max(x.predicted))
        .fold(0.0, f64::max)
        * 1e3
        * 1.1;
    let mut c = ChartBuilder::on(&parts[2])
        .caption(
            "step cost, filtered (blue) and predicted (red) [ms]; hog (grey)",
            ("sans-serif", 16),
        )
        .margin(8)
        .x_label_area_size(24)
        .y_label_area_size(60)
        .build_cartesian_2d(0.0..t_end, 0.0..cmax.max(0.1))?;
    c.configure_mesh().x_desc("wall time [s]").draw()?;
    c.draw_series(LineSeries::new(
        s.iter().map(|x| (x.t, x.step_cost * 1e3)),
        &BLUE,
    ))?;
    c.draw_series(LineSeries::new(
        s.iter()
            .filter(|x| x.predicted > 0.0)
            .map(|x| (x.t, x.predicted * 1e3)),
        &RED,
    ))?;
    c.draw_series(LineSeries::new(
        s.iter()
            .map(|x| (x.t, if x.hog { cmax * 0.95 } else { 0.0 })),
        &BLACK.mix(0.3),
    ))?;
    root.present()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::experiments::progress::{Event, Recorder};

    /// The observer sees one stage in milliseconds of wall time, advanced
    /// exactly to its total, and one note per sample.
    #[test]
    fn progress_follows_the_wall_clock() {
        let o = RealtimeOptions {
            scene: "paper_box".into(),
            duration: 0.3,
            threads: Some(1),
            hog: None,
            stir: false,
            overrides: Vec::new(),
        };
        let rec = Recorder::new();
        let (_, samples) = run(&o, &rec).unwrap();
        assert_eq!(rec.stages(), vec![("realtime".to_string(), 300, 300)]);
        let notes = rec
            .events()
            .iter()
            .filter(|e| matches!(e, Event::Note(_)))
            .count();
        assert!(!samples.is_empty());
        assert_eq!(notes, samples.len());
    }

    fn sample(t: f64, rtf: f64) -> Sample {
        Sample {
            t,
            count: 1000,
            target: 1000,
            rtf,
            step_cost: 0.0,
            predicted: 0.0,
            substeps: 1,
            transition: false,
            hog: true,
            late_steps: 0,
            steps: 0,
            threads: 1,
        }
    }

    /// 40 s of samples every 0.05 s at rtf 0.99, 0.9 within `late`.
    fn late_between(late: std::ops::Range<f64>) -> Vec<Sample> {
        (0..800)
            .map(|k| {
                let t = k as f64 * 0.05;
                sample(t, if late.contains(&t) { 0.9 } else { 0.99 })
            })
            .collect()
    }

    /// Regression (hog runs, 2026-12-22): one sample at rtf ≥ 0.98 while
    /// the loop caught up, before its cut's transition fell behind again,
    /// counted as real time regained. Now the rtf must hold from there on.
    /// Hog from 10 s to 40 s; rtf 0.9 at 12–14 s, 0.99 elsewhere, no
    /// change: regained at 14 s, 4 s after the hog came.
    #[test]
    fn real_time_regained_needs_the_rtf_to_hold_not_one_sample() {
        let s = late_between(12.0..14.0);
        let r = hog_regained(&s, &[], 10.0, 40.0).unwrap();
        // the first sample at or after 14 s (the grid's 0.05 s)
        assert!((r - 4.0).abs() < 0.051, "{r}");
        // and a change 5 s later moves it past the change
        let r = hog_regained(&s, &[(19.0, 900)], 10.0, 40.0).unwrap();
        assert!((r - 9.0).abs() < 0.051, "{r}");
    }

    /// A hog that shares the cores for a while before it costs real time
    /// (2026-12-22: 4.3 s): regained counted from the first late sample
    /// as well. rtf 0.99 but 0.9 at 14.3–15 s, hog 10–40 s: regained 5 s
    /// after the hog's start, 0.7 s after the loss (the 0.05-s grid).
    #[test]
    fn real_time_regained_is_also_counted_from_the_first_late_sample() {
        let s = late_between(14.3..15.0);
        let r = report_hog(&s, &target_changes(&s), (10.0, 40.0));
        assert!((r.0.unwrap() - 5.0).abs() < 0.051, "{r:?}");
        assert!((r.1.unwrap() - 4.3).abs() < 0.051, "{r:?}");
        assert!((r.2.unwrap() - 0.7).abs() < 0.051, "{r:?}");
    }
}
