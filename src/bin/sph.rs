//! `sph`: offline work with the solver — run, validate, reproduce, bench.

use adaptive_sph::compensation::CompensationMode;
use adaptive_sph::experiments::progress::Progress;
use adaptive_sph::experiments::run::{run_simulation, RunSummary};
use adaptive_sph::experiments::{export, reproduce, snapshot, validate};
use adaptive_sph::{Scene, Simulation};
use anyhow::Context;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;
use std::sync::Mutex;
use std::time::Duration;

#[derive(Parser)]
#[command(
    name = "sph",
    about = "adaptive_sph offline tools: run, validate, reproduce, bench"
)]
struct Cli {
    /// No progress bars and no informational lines on stderr (errors are
    /// still reported there, with a non-zero exit).
    #[arg(long, short, global = true)]
    quiet: bool,
    #[command(subcommand)]
    cmd: Cmd,
}

/// `sph run`'s options.
#[derive(clap::Args)]
struct RunArgs {
    /// Built-in scene name or path to a scene YAML file.
    #[arg(long, default_value = "default")]
    scene: String,
    /// Simulated duration [s].
    #[arg(long, default_value_t = 1.0)]
    duration: f64,
    /// Worker threads (0 = all cores).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Print one JSON object on one line.
    #[arg(long)]
    json: bool,
    /// Draw the particles at the end into this SVG file.
    #[arg(long)]
    snapshot: Option<PathBuf>,
    /// Write a time series of the run into this directory (ParaView: open
    /// `run.pvd`; see --format).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Steps between two frames of --out [default: the steps in 1/30 s of
    /// simulated time, a 30 frames-per-second movie].
    #[arg(long)]
    every: Option<u64>,
    /// File format of --out: VTK PolyData with a .pvd collection, or PLY.
    #[arg(long, value_enum, default_value = "vtp")]
    format: export::Format,
    /// Record the run as a ROS 2 bag (MCAP, Jazzy's default storage): the
    /// cloud, ~/state and TF at --rate, the tools' poses and wrenches every
    /// step, under the node's default topic names.
    #[arg(long)]
    mcap: Option<PathBuf>,
    /// Keep the authored count even when the scene adapts (a run that
    /// repeats bit for bit on any machine).
    #[arg(long)]
    no_adapt: bool,
    /// Frames per second of simulated time in --mcap.
    #[arg(long, default_value_t = 30.0)]
    rate: f64,
}

#[derive(Subcommand)]
enum Cmd {
    /// Headless run of a scene; prints a summary.
    Run(RunArgs),
    /// Runs the validation cases; exits non-zero on a failure.
    Validate {
        /// Simulated seconds for the "every shipped scene runs" rows.
        #[arg(long, default_value_t = 5.0)]
        scene_seconds: f64,
        /// Print the rows as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Reproduces the paper: `one-dof` (§3, Figs. 5–7) or `paper` (§4, Table 1).
    Reproduce {
        #[command(subcommand)]
        what: Reproduce,
    },
    /// Lists the built-in scenes.
    Scenes,
    /// Sweeps resolution, stiffness and dt on hydrostatic and dam_break_tall:
    /// cost against accuracy (CSV, JSON, Markdown, SVG with the Pareto front).
    Tradeoff {
        #[arg(long, default_value = "out/tradeoff")]
        out: PathBuf,
        /// Worker threads (0 = all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Sweeps to run; each point's cost is the median over them.
        #[arg(long, default_value_t = 3)]
        repeats: usize,
    },
    /// Times the solver on a scene: warm-up, then repeats (median, spread).
    Bench {
        /// Built-in scene name or path to a scene YAML file.
        #[arg(long, default_value = "dam_break")]
        scene: String,
        /// Timed steps per repeat.
        #[arg(long, default_value_t = 300)]
        steps: usize,
        /// Untimed warm-up steps before each repeat.
        #[arg(long, default_value_t = 20)]
        warmup: usize,
        /// Timed repeats, each from a fresh solver.
        #[arg(long, default_value_t = 5)]
        repeats: usize,
        /// Worker threads (0 = all cores).
        #[arg(long, default_value_t = 0)]
        threads: usize,
        /// Scale the scene's box and fluid to about this many particles.
        #[arg(long)]
        particles: Option<usize>,
        /// Print one JSON object on one line.
        #[arg(long)]
        json: bool,
    },
    /// The largest particle count that holds real time on a scene within a
    /// mean density error bound: β from a list, dt at its CFL bound, count
    /// bisected (measured runs, not extrapolated).
    Capacity {
        /// Built-in scene name or path to a scene YAML file.
        #[arg(long, default_value = "dam_break")]
        scene: String,
        /// Comma-separated thread counts.
        #[arg(long, default_value = "1,2")]
        threads: String,
        /// Bound on the mean density error [%].
        #[arg(long, default_value_t = 1.0)]
        max_error: f64,
        /// Comma-separated factors on the scene's stiffness β.
        #[arg(long, default_value = "0.6,0.8,1")]
        stiffness_factors: String,
        /// Simulated seconds per run.
        #[arg(long, default_value_t = 1.0)]
        duration: f64,
        /// Runs per point (the median cost counts).
        #[arg(long, default_value_t = 1)]
        repeats: usize,
        /// Print one JSON object on one line: {"points": [...], "capacity": [...]}.
        #[arg(long)]
        json: bool,
    },
    /// Runs the node's simulation loop against the wall clock (no DDS), the
    /// scene's tool stirring, optionally beside a CPU-burning thread; reports
    /// settling, deadline misses and real-time factor.
    Realtime {
        /// Built-in scene name or path to a scene YAML file.
        #[arg(long, default_value = "default")]
        scene: String,
        /// Wall time to run [s].
        #[arg(long, default_value_t = 60.0)]
        duration: f64,
        /// Solver threads (default: the node's default, all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// A busy thread runs from START to END [s of wall time], e.g. 30:60.
        #[arg(long)]
        hog: Option<String>,
        /// Leave the tool still (default: it stirs on the soak's path).
        #[arg(long)]
        no_stir: bool,
        /// A node parameter, NAME=VALUE (value read as YAML); repeatable.
        #[arg(long = "set", value_name = "NAME=VALUE")]
        set: Vec<String>,
        /// Print the report as JSON.
        #[arg(long)]
        json: bool,
        /// Write realtime.csv, realtime.json and realtime.svg here.
        #[arg(long)]
        out: Option<PathBuf>,
    },
}

fn csv_list<T: std::str::FromStr>(s: &str, what: &str) -> anyhow::Result<Vec<T>> {
    s.split(',')
        .map(|x| {
            x.trim()
                .parse()
                .map_err(|_| anyhow::anyhow!("--{what}: `{x}` is not a number"))
        })
        .collect()
}

#[derive(Subcommand)]
enum Reproduce {
    /// The 1-DOF model of §3: CSV and SVG of x_i, Σv and kinetic energy.
    OneDof {
        #[arg(long, default_value = "out/one_dof")]
        out: PathBuf,
    },
    /// §4: 800 → 600 and 600 → 800 in paper_box for T_b in {1, 2, 4, 8} s and every mode.
    Paper {
        #[arg(long, default_value = "out/paper")]
        out: PathBuf,
        /// Comma-separated compensation modes (default: all).
        #[arg(long)]
        modes: Option<String>,
    },
}

/// What the user asked of the terminal: progress and informational lines on
/// stderr unless `--quiet`; results alone on stdout.
struct Ui {
    quiet: bool,
}

impl Ui {
    /// An informational line (what was written where) on stderr.
    fn info(&self, msg: &str) {
        if !self.quiet {
            eprintln!("{msg}");
        }
    }

    /// The progress bar of a long command: drawn only when stderr is a
    /// terminal and not `--quiet`; otherwise every call is a no-op.
    fn bar(&self) -> Bar {
        Bar {
            on: !self.quiet && std::io::stderr().is_terminal(),
            pb: Mutex::new(None),
        }
    }
}

/// [`Progress`] on stderr through indicatif: one bar per stage, cleared
/// when the next stage begins and when the command ends.
struct Bar {
    on: bool,
    pb: Mutex<Option<ProgressBar>>,
}

impl Bar {
    fn with<R>(&self, f: impl FnOnce(&ProgressBar) -> R) -> Option<R> {
        let guard = self.pb.lock().unwrap_or_else(|e| e.into_inner());
        guard.as_ref().map(f)
    }

    /// Clears the bar (the command's output follows it).
    fn clear(&self) {
        let mut guard = self.pb.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(pb) = guard.take() {
            pb.finish_and_clear();
        }
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        self.clear();
    }
}

impl Progress for Bar {
    fn stage(&self, name: &str, total: u64, unit: &str) {
        self.clear();
        if !self.on {
            return;
        }
        // Explicitly stderr; indicatif hides this target by itself too when
        // stderr is not a terminal (or TERM=dumb).
        let target = ProgressDrawTarget::stderr();
        let (pb, template) = if total > 0 {
            (
                ProgressBar::with_draw_target(Some(total), target),
                format!("{{prefix:>11}} {{bar:24}} {{pos}}/{{len}} {unit} {{elapsed}} eta {{eta}} {{wide_msg}}"),
            )
        } else {
            (
                ProgressBar::with_draw_target(None, target),
                format!("{{prefix:>11}} {{spinner}} {{pos}} {unit} {{elapsed}} {{wide_msg}}"),
            )
        };
        if let Ok(style) = ProgressStyle::with_template(&template) {
            pb.set_style(style);
        }
        pb.set_prefix(name.to_string());
        // Redraw between events too: a case or probe can take seconds, and
        // the clock and the spinner should move meanwhile.
        pb.enable_steady_tick(Duration::from_millis(200));
        *self.pb.lock().unwrap_or_else(|e| e.into_inner()) = Some(pb);
    }

    fn advance(&self, n: u64) {
        self.with(|pb| pb.inc(n));
    }

    fn note(&self, msg: &str) {
        self.with(|pb| pb.set_message(msg.to_string()));
    }
}

fn print_summary(r: &RunSummary) {
    println!("scene               {}", r.scene);
    if r.particles_start == r.particles && r.transitions == 0 {
        println!("particles           {}", r.particles);
    } else {
        println!(
            "particles           {} -> {} ({} transitions)",
            r.particles_start, r.particles, r.transitions
        );
    }
    println!("threads             {}", r.threads);
    println!(
        "steps               {} ({:.3} s simulated)",
        r.steps, r.simulated_s
    );
    println!("wall time           {:.3} s", r.wall_s);
    println!("particle-steps/s    {:.3e}", r.particle_steps_per_s);
    println!(
        "density error       mean {:.3} %, max {:.3} %",
        r.density_error_mean_pct, r.density_error_max_pct
    );
    println!(
        "kinetic energy      {:.4e} J (max speed {:.3} m/s)",
        r.kinetic_energy, r.max_speed
    );
    println!("escaped/non-finite  {} / {}", r.escaped, r.non_finite);
    println!("mass drift          {:.3e} (relative)", r.mass_drift_rel);
    println!("max sub-steps       {}", r.substeps_max);
    println!(
        "put back            {} into the container, {} out of tools",
        r.wall_clamps, r.tool_clamps
    );
    let p = &r.phases_ms;
    println!(
        "ms per step         total {:.3}: neighbours {:.3}, density {:.3}, forces {:.3}, boundaries {:.3}, integration {:.3}",
        p.total, p.neighbours, p.density, p.forces, p.boundaries, p.integration
    );
}

/// `sph run`: a headless run of a scene, its summary, optionally a snapshot.
fn cmd_run(a: RunArgs, ui: &Ui) -> anyhow::Result<()> {
    let RunArgs {
        scene,
        duration,
        threads,
        json,
        snapshot: snap,
        out,
        every,
        format,
        mcap,
        rate,
        no_adapt,
    } = a;
    if !duration.is_finite() || duration < 0.0 {
        anyhow::bail!("--duration must be a finite number >= 0, got {duration}");
    }
    if !rate.is_finite() || rate <= 0.0 {
        anyhow::bail!("--rate must be a finite number > 0 Hz, got {rate}");
    }
    let mut sc = Scene::load(&scene)?;
    sc.solver.threads = threads;
    if no_adapt {
        sc.adaptation.enabled = false;
    }
    let mut sim = Simulation::new(&sc)?;
    let steps = (duration / sc.solver.dt).round() as u64;
    let bar = ui.bar();
    bar.stage("run", steps, "steps");
    let mut exporter = match &out {
        Some(dir) => {
            let every = every.unwrap_or(((1.0 / 30.0) / sc.solver.dt).round().max(1.0) as u64);
            let mut e = export::Exporter::new(dir, format, every)?;
            e.frame(sim.solver())?;
            Some(e)
        }
        None => None,
    };
    let mut recorder = match &mcap {
        Some(path) => Some(bag::start(path, &sc, &scene, rate, &sim)?),
        None => None,
    };
    let mut export_error = None;
    let mut done = 0u64;
    let t_run = std::time::Instant::now();
    let r = run_simulation(&mut sim, &sc.name, duration, |s, sr| {
        let rep = &sr.step;
        if let (Some(e), None) = (exporter.as_mut(), export_error.as_ref()) {
            export_error = e.after_step(s.solver()).err();
        }
        if let (Some(b), None) = (recorder.as_mut(), export_error.as_ref()) {
            export_error = b.after_step(s, sr, t_run.elapsed().as_secs_f64()).err();
        }
        bar.advance(1);
        done += 1;
        if done % 10 == 1 || done == steps {
            bar.note(&format!(
                "t = {:.2}/{duration} s, KE {:.2e} J",
                rep.time, rep.kinetic_energy
            ));
        }
    })?;
    bar.clear();
    if let Some(e) = export_error {
        return Err(e);
    }
    let frames = exporter.as_ref().map_or(0, |e| e.frames().count());
    let exported = exporter.map(|e| e.finish()).transpose()?;
    let recorded = recorder.map(|b| b.finish()).transpose()?;
    if json {
        println!("{}", serde_json::to_string(&r)?);
    } else {
        print_summary(&r);
        if let Some(dir) = &exported {
            println!("frames              {frames} in {}", dir.display());
        }
        if let (Some(n), Some(path)) = (recorded, &mcap) {
            println!("bag                 {n} messages in {}", path.display());
        }
    }
    if let Some(path) = snap {
        let title = format!(
            "{} at t = {:.2} s, {} particles (colour: speed)",
            sc.name,
            sim.solver().time(),
            r.particles
        );
        snapshot::write_svg(sim.solver(), &path, &title)
            .with_context(|| format!("writing {}", path.display()))?;
        if !json {
            println!("snapshot            {}", path.display());
        }
    }
    Ok(())
}

/// `sph validate`: every case as a table or JSON; exits 1 on a failure.
fn cmd_validate(scene_seconds: f64, json: bool, ui: &Ui) -> anyhow::Result<()> {
    let bar = ui.bar();
    let rows = validate::all(scene_seconds, &bar);
    bar.clear();
    if json {
        println!("{}", serde_json::to_string(&rows)?);
    } else {
        println!(
            "{:<48} {:>12} {:>10} {:>10} {:>6}  result  note",
            "case", "measured", "reference", "tolerance", "unit"
        );
        for c in &rows {
            println!(
                "{:<48} {:>12.4e} {:>10} {:>10} {:>6}  {}    {}",
                c.name,
                c.measured,
                c.reference,
                c.tolerance,
                c.unit,
                if c.pass { "pass" } else { "FAIL" },
                c.note
            );
        }
    }
    let failed = rows.iter().filter(|c| !c.pass).count();
    if failed > 0 {
        eprintln!("{failed} validation case(s) failed");
        std::process::exit(1);
    }
    Ok(())
}

/// `sph realtime`: the live loop against the wall clock, reported.
#[allow(clippy::too_many_arguments)] // one argument per command-line option
fn cmd_realtime(
    scene: String,
    duration: f64,
    threads: Option<usize>,
    hog: Option<String>,
    no_stir: bool,
    set: Vec<String>,
    json: bool,
    out: Option<PathBuf>,
    ui: &Ui,
) -> anyhow::Result<()> {
    anyhow::ensure!(
        duration.is_finite() && duration > 0.0,
        "--duration must be > 0"
    );
    let hog = match hog {
        None => None,
        Some(h) => {
            let v: Vec<f64> = h
                .split(':')
                .map(|x| x.trim().parse::<f64>())
                .collect::<Result<_, _>>()
                .map_err(|_| anyhow::anyhow!("--hog must be START:END in seconds, got `{h}`"))?;
            anyhow::ensure!(
                v.len() == 2 && v[0].is_finite() && v[1].is_finite() && v[0] >= 0.0 && v[1] > v[0],
                "--hog must be START:END with 0 <= START < END, got `{h}`"
            );
            Some((v[0], v[1]))
        }
    };
    let overrides = set
        .iter()
        .map(|kv| {
            kv.split_once('=')
                .map(|(k, v)| (k.trim().to_string(), v.trim().to_string()))
                .ok_or_else(|| anyhow::anyhow!("--set wants NAME=VALUE, got `{kv}`"))
        })
        .collect::<anyhow::Result<Vec<_>>>()?;
    let opt = adaptive_sph::experiments::realtime::RealtimeOptions {
        scene,
        duration,
        threads,
        hog,
        stir: !no_stir,
        overrides,
    };
    let bar = ui.bar();
    let (rep, samples) = adaptive_sph::experiments::realtime::run(&opt, &bar)?;
    bar.clear();
    if let Some(dir) = &out {
        adaptive_sph::experiments::realtime::write_outputs(dir, &rep, &samples)?;
        ui.info(&format!("wrote {}", dir.display()));
    }
    if json {
        println!("{}", serde_json::to_string(&rep)?);
    } else {
        print!("{}", rep.text());
    }
    Ok(())
}

/// `sph reproduce`: the paper's 1-DOF model or its §4 experiment.
fn cmd_reproduce(what: Reproduce, ui: &Ui) -> anyhow::Result<()> {
    match what {
        Reproduce::OneDof { out } => {
            let rows = reproduce::reproduce_one_dof(&out)?;
            for r in rows {
                println!(
                    "{:<10} peak KE {:.4e} J at t = {:.2} s: {}",
                    r.mode,
                    r.peak_kinetic_energy,
                    r.peak_time_s,
                    if r.peak_before_vanished {
                        "before k has vanished (the paper's finding holds)"
                    } else {
                        "after k has vanished"
                    }
                );
            }
            ui.info(&format!("wrote {}", out.display()));
        }
        Reproduce::Paper { out, modes } => {
            let modes: Vec<CompensationMode> = match modes {
                None => CompensationMode::ALL.to_vec(),
                Some(s) => s
                    .split(',')
                    .map(|m| {
                        CompensationMode::parse(m.trim())
                            .ok_or_else(|| anyhow::anyhow!("unknown mode `{m}`"))
                    })
                    .collect::<anyhow::Result<_>>()?,
            };
            if !modes.contains(&CompensationMode::Off) {
                anyhow::bail!("--modes must include `off` (ratios are taken to it)");
            }
            let bar = ui.bar();
            reproduce::reproduce_paper(&out, &modes, &bar)?;
            bar.clear();
            print!("{}", std::fs::read_to_string(out.join("table1.md"))?);
            ui.info(&format!("wrote {}", out.display()));
        }
    }
    Ok(())
}

/// `sph capacity`: the largest count that holds real time at the error bound.
#[allow(clippy::too_many_arguments)] // one argument per command-line option
fn cmd_capacity(
    scene: String,
    threads: String,
    max_error: f64,
    stiffness_factors: String,
    duration: f64,
    repeats: usize,
    json: bool,
    ui: &Ui,
) -> anyhow::Result<()> {
    let sc = Scene::load(&scene)?;
    let opt = adaptive_sph::experiments::capacity::Options {
        duration,
        max_error_pct: max_error,
        stiffness_factors: csv_list(&stiffness_factors, "stiffness-factors")?,
        threads: csv_list(&threads, "threads")?,
        repeats,
    };
    anyhow::ensure!(
        duration > 0.0 && max_error > 0.0,
        "--duration and --max-error must be > 0"
    );
    let bar = ui.bar();
    let (pts, caps) = adaptive_sph::experiments::capacity::run(&sc, &opt, &bar)?;
    bar.clear();
    if json {
        println!(
            "{}",
            serde_json::json!({"scene": sc.name, "points": pts, "capacity": caps})
        );
    } else {
        print!(
            "{}",
            adaptive_sph::experiments::capacity::table(&pts, &caps)
        );
    }
    Ok(())
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    let ui = Ui { quiet: cli.quiet };
    match cli.cmd {
        Cmd::Run(a) => cmd_run(a, &ui)?,
        Cmd::Validate {
            scene_seconds,
            json,
        } => cmd_validate(scene_seconds, json, &ui)?,
        Cmd::Reproduce { what } => cmd_reproduce(what, &ui)?,
        Cmd::Tradeoff {
            out,
            threads,
            repeats,
        } => {
            let bar = ui.bar();
            let pts = adaptive_sph::experiments::tradeoff::run(&out, threads, repeats, &bar)?;
            bar.clear();
            print!("{}", adaptive_sph::experiments::tradeoff::table(&pts));
            ui.info(&format!("wrote {}", out.display()));
        }
        Cmd::Realtime {
            scene,
            duration,
            threads,
            hog,
            no_stir,
            set,
            json,
            out,
        } => cmd_realtime(scene, duration, threads, hog, no_stir, set, json, out, &ui)?,
        Cmd::Capacity {
            scene,
            threads,
            max_error,
            stiffness_factors,
            duration,
            repeats,
            json,
        } => cmd_capacity(
            scene,
            threads,
            max_error,
            stiffness_factors,
            duration,
            repeats,
            json,
            &ui,
        )?,
        Cmd::Bench {
            scene,
            steps,
            warmup,
            repeats,
            threads,
            particles,
            json,
        } => {
            let sc = Scene::load(&scene)?;
            let opt = adaptive_sph::experiments::bench::BenchOptions {
                steps,
                warmup,
                repeats,
                threads,
                particles,
            };
            let r = adaptive_sph::experiments::bench::run(&sc, &opt)?;
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                adaptive_sph::experiments::bench::print(&r);
            }
        }
        Cmd::Scenes => {
            for (name, _) in adaptive_sph::scene::BUILTIN_SCENES {
                let s = Scene::builtin(name).expect("built-in");
                println!(
                    "{:<16} {:>7} particles  {}",
                    name,
                    s.particle_count(),
                    s.description
                );
            }
        }
    }
    Ok(())
}

/// `sph run --mcap`: the bag recorder (the `ros` feature has the message
/// types and CDR).
#[cfg(feature = "ros")]
mod bag {
    use adaptive_sph::ros::bag::{RecordOptions, Recorder, Topics};
    use adaptive_sph::ros::cloud::CloudField;
    use adaptive_sph::ros::names::NameResolver;
    use adaptive_sph::ros::node::NODE_NAME;
    use adaptive_sph::{live::params::NodeParams, Scene, Simulation};
    use std::path::Path;

    pub fn start(
        path: &Path,
        sc: &Scene,
        scene_arg: &str,
        rate: f64,
        sim: &Simulation,
    ) -> anyhow::Result<Recorder> {
        // the node's defaults for this scene: frame and cloud fields
        let p = NodeParams::from_scene(sc, scene_arg);
        let every = (1.0 / (rate * sc.solver.dt)).round().max(1.0) as u64;
        let start_ns = std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_nanos() as u64);
        let mut r = Recorder::create(
            path,
            RecordOptions {
                // the names the node would publish under, without remapping
                topics: Topics::new(
                    &NameResolver::new(NODE_NAME, &[]).map_err(anyhow::Error::msg)?,
                    sc,
                ),
                frame_id: p.frame_id,
                cloud_fields: p
                    .cloud_fields
                    .iter()
                    .filter_map(|f| CloudField::parse(f))
                    .collect(),
                every,
                start_ns,
            },
        )?;
        r.start(sim)?;
        Ok(r)
    }
}

#[cfg(not(feature = "ros"))]
mod bag {
    use adaptive_sph::{sim::SimReport, Scene, Simulation};
    use std::path::Path;

    pub struct Recorder;
    impl Recorder {
        pub fn after_step(&mut self, _: &Simulation, _: &SimReport, _: f64) -> anyhow::Result<()> {
            Ok(())
        }
        pub fn finish(self) -> anyhow::Result<u64> {
            Ok(0)
        }
    }

    pub fn start(_: &Path, _: &Scene, _: &str, _: f64, _: &Simulation) -> anyhow::Result<Recorder> {
        anyhow::bail!("--mcap needs the `ros` feature (this `sph` was built without it)")
    }
}
