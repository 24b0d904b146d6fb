//! `sph`: offline work with the solver — run, validate, reproduce, bench.

use adaptive_sph::run::{run_solver, RunSummary};
use adaptive_sph::{snapshot, validate, Scene, Solver};
use anyhow::Context;
use clap::{Parser, Subcommand};
use indicatif::{ProgressBar, ProgressStyle};
use std::io::IsTerminal;
use std::path::PathBuf;

#[derive(Parser)]
#[command(name = "sph", about = "adaptive_sph offline tools: run, validate, reproduce, bench")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Headless run of a scene; prints a summary.
    Run {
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
    },
    /// Runs the validation cases; exits non-zero on a failure.
    Validate {
        /// Simulated seconds for the "every shipped scene runs" rows.
        #[arg(long, default_value_t = 5.0)]
        scene_seconds: f64,
        /// Print the rows as JSON.
        #[arg(long)]
        json: bool,
    },
    /// Lists the built-in scenes.
    Scenes,
}

fn progress(steps: u64) -> Option<ProgressBar> {
    if !std::io::stdout().is_terminal() || steps < 200 {
        return None;
    }
    let pb = ProgressBar::new(steps);
    pb.set_style(ProgressStyle::with_template("{bar:40} {pos}/{len} steps {elapsed_precise} eta {eta} {msg}").ok()?);
    Some(pb)
}

fn print_summary(r: &RunSummary) {
    println!("scene               {}", r.scene);
    println!("particles           {}", r.particles);
    println!("threads             {}", r.threads);
    println!("steps               {} ({:.3} s simulated)", r.steps, r.simulated_s);
    println!("wall time           {:.3} s", r.wall_s);
    println!("particle-steps/s    {:.3e}", r.particle_steps_per_s);
    println!(
        "density error       mean {:.3} %, max {:.3} %",
        r.density_error_mean_pct, r.density_error_max_pct
    );
    println!("kinetic energy      {:.4e} J (max speed {:.3} m/s)", r.kinetic_energy, r.max_speed);
    println!("escaped/non-finite  {} / {}", r.escaped, r.non_finite);
    println!("mass drift          {:.3e} (relative)", r.mass_drift_rel);
    println!("max sub-steps       {}", r.substeps_max);
    let p = &r.phases_ms;
    println!(
        "ms per step         total {:.3}: neighbours {:.3}, density {:.3}, forces {:.3}, boundaries {:.3}, integration {:.3}",
        p.total, p.neighbours, p.density, p.forces, p.boundaries, p.integration
    );
}

fn main() -> anyhow::Result<()> {
    let cli = Cli::parse();
    match cli.cmd {
        Cmd::Run {
            scene,
            duration,
            threads,
            json,
            snapshot: snap,
        } => {
            if !duration.is_finite() || duration < 0.0 {
                anyhow::bail!("--duration must be a finite number >= 0, got {duration}");
            }
            let mut sc = Scene::load(&scene)?;
            sc.solver.threads = threads;
            let mut solver = Solver::new(&sc)?;
            let steps = (duration / sc.solver.dt).round() as u64;
            let pb = if json { None } else { progress(steps) };
            let r = run_solver(&mut solver, &sc.name, duration, |_, rep| {
                if let Some(pb) = &pb {
                    pb.inc(1);
                    if rep.time.fract() < sc.solver.dt {
                        pb.set_message(format!("KE {:.3e} J", rep.kinetic_energy));
                    }
                }
            })?;
            if let Some(pb) = pb {
                pb.finish_and_clear();
            }
            if json {
                println!("{}", serde_json::to_string(&r)?);
            } else {
                print_summary(&r);
            }
            if let Some(path) = snap {
                let title = format!("{} at t = {:.2} s, {} particles (colour: speed)", sc.name, solver.time(), r.particles);
                snapshot::write_svg(&solver, &path, &title).with_context(|| format!("writing {}", path.display()))?;
                if !json {
                    println!("snapshot            {}", path.display());
                }
            }
        }
        Cmd::Validate { scene_seconds, json } => {
            let rows = validate::all(scene_seconds);
            if json {
                println!("{}", serde_json::to_string(&rows)?);
            } else {
                println!("{:<48} {:>12} {:>10} {:>10} {:>6}  result  note", "case", "measured", "reference", "tolerance", "unit");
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
        }
        Cmd::Scenes => {
            for (name, _) in adaptive_sph::scene::BUILTIN_SCENES {
                let s = Scene::builtin(name).expect("built-in");
                println!("{:<16} {:>7} particles  {}", name, s.particle_count(), s.description);
            }
        }
    }
    Ok(())
}
