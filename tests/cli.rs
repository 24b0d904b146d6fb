//! The `sph` command as a user runs it.

use std::process::Command;

fn sph() -> Command {
    Command::new(env!("CARGO_BIN_EXE_sph"))
}

/// Runs `sph` with `args`; fails the test with its stderr unless it succeeds.
fn sph_ok(args: &[&str]) -> std::process::Output {
    let out = sph().args(args).output().unwrap();
    assert!(
        out.status.success(),
        "sph {}: {}",
        args.join(" "),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// `sph run --json` prints one JSON object on one line with the keys the
/// issue lists.
#[test]
fn run_json_has_the_summary_keys() {
    let out = sph_ok(&[
        "run",
        "--scene",
        "paper_box",
        "--duration",
        "0.05",
        "--json",
    ]);
    let text = String::from_utf8(out.stdout).unwrap();
    assert_eq!(text.trim().lines().count(), 1);
    let v: serde_json::Value = serde_json::from_str(text.trim()).unwrap();
    for key in [
        "scene",
        "particles",
        "steps",
        "wall_s",
        "particle_steps_per_s",
        "density_error_mean_pct",
        "density_error_max_pct",
        "kinetic_energy",
        "escaped",
        "non_finite",
        "mass_drift_rel",
        "wall_clamps",
        "tool_clamps",
    ] {
        assert!(v.get(key).is_some(), "missing {key} in {text}");
    }
    assert_eq!(v["particles"], 800);
    assert_eq!(v["steps"], 50);
    assert_eq!(v["escaped"], 0);
    // the paper's box has no tools: nothing to put back out of one
    assert_eq!(v["tool_clamps"], 0);
}

/// A bad scene file: a clear error naming the field, non-zero exit.
#[test]
fn bad_scene_file_is_reported() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("sph-cli-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.yaml");
    std::fs::write(
        &path,
        "name: bad\ncontainer: {min: [0,0,0], max: [1,1,1]}\nfluid:\n  spacing: -0.1\n  blocks:\n    - {min: [0,0,0], max: [0.5,0.5,0.5]}\n",
    )
    .unwrap();
    let out = sph()
        .args([
            "run",
            "--scene",
            path.to_str().unwrap(),
            "--duration",
            "0.01",
        ])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("fluid.spacing"), "{err}");
    let out = sph()
        .args(["run", "--scene", "no_such_scene", "--duration", "0.01"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("unknown scene"));
}

/// `--snapshot` writes an SVG.
#[test]
fn snapshot_writes_svg() {
    let path = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("sph-snap-{}.svg", std::process::id()));
    sph_ok(&[
        "run",
        "--scene",
        "paper_box",
        "--duration",
        "0.02",
        "--snapshot",
        path.to_str().unwrap(),
    ]);
    let svg = std::fs::read_to_string(&path).unwrap();
    assert!(svg.starts_with("<svg") && svg.matches("<circle").count() >= 800);
}

/// `sph tradeoff` writes its four files, 14 points, and at least one Pareto
/// point per scene; the accuracy columns match the validation cases (the
/// shipped hydrostatic point is the validation's hydrostatic run); the
/// tools' boundary handling changes the sphere's buoyancy and nothing of
/// the tool-less column.
#[test]
fn tradeoff_writes_table_and_plot() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("sph-tradeoff-{}", std::process::id()));
    sph_ok(&["tradeoff", "--out", dir.to_str().unwrap(), "--repeats", "1"]);
    for f in [
        "tradeoff.csv",
        "tradeoff.json",
        "tradeoff.md",
        "tradeoff.svg",
    ] {
        assert!(dir.join(f).exists(), "{f}");
    }
    // Regression: a variant label with a comma shifted its CSV row.
    let csv = std::fs::read_to_string(dir.join("tradeoff.csv")).unwrap();
    let cols = csv.lines().next().unwrap().split(',').count();
    assert!(csv.lines().all(|l| l.split(',').count() == cols), "{csv}");
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("tradeoff.json")).unwrap()).unwrap();
    let pts = v.as_array().unwrap();
    assert_eq!(pts.len(), 14);
    for scene in ["hydrostatic", "dam_break_tall"] {
        assert!(pts
            .iter()
            .any(|p| p["scene"] == scene && p["pareto"] == true));
    }
    let shipped = pts
        .iter()
        .find(|p| p["scene"] == "hydrostatic" && p["variant"] == "shipped")
        .unwrap();
    let hydro = adaptive_sph::experiments::validate::hydrostatic_run();
    let e = shipped["hydrostatic_error_pct"].as_f64().unwrap();
    assert!((e - 100.0 * hydro.worst_rel).abs() < 0.01, "{e}");
    let surface = pts
        .iter()
        .find(|p| p["scene"] == "hydrostatic" && p["variant"] == "tool inset 0")
        .unwrap();
    let akinci = pts
        .iter()
        .find(|p| p["scene"] == "hydrostatic" && p["variant"] == "tool volumes akinci")
        .unwrap();
    for column in ["hydrostatic_error_pct", "wall_pressure_error_pct"] {
        assert_eq!(shipped[column], surface[column], "{column}");
        assert_eq!(shipped[column], akinci[column], "{column}");
    }
    // Both measured; sampled on the surface, the sphere displaces more
    // than its volume (docs/tradeoff/: +31.9 % against +1.3 %).
    let b = |p: &serde_json::Value| p["buoyancy_error_pct"].as_f64().unwrap();
    assert!(b(surface) > b(shipped) + 10.0, "{surface} {shipped}");
}

/// Regression (2026-12-13): the README's example scene named the removed
/// compensation mode `offset` and did not load. Every ```yaml block of the
/// README that is a scene (has a `container:` key) must load as one.
#[test]
fn readme_scene_examples_load() {
    let readme = include_str!("../README.md");
    let mut found = 0;
    for block in readme.split("```yaml\n").skip(1) {
        let yaml = block.split("```").next().unwrap_or("");
        if !yaml.lines().any(|l| l.starts_with("container:")) {
            continue;
        }
        found += 1;
        if let Err(e) = adaptive_sph::Scene::from_yaml(yaml, "README.md") {
            panic!("a README scene does not load: {e}\n{yaml}");
        }
    }
    assert!(found >= 1, "no scene example found in the README");
}

/// `sph run --out` writes a frame at the start and every `--every` steps:
/// 50 steps of `paper_box` every 10 steps are 6 frames, each listed in
/// `run.pvd` with its tool file (none: `paper_box` has no tool); `--every 0`
/// is refused with the reason and writes nothing. The files' contents are
/// checked by independent readers in scripts/export_check.sh.
#[test]
fn run_out_writes_a_time_series_and_refuses_every_zero() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("export_{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let d = dir.to_str().unwrap();
    let base = ["run", "--scene", "paper_box", "--duration", "0.05"];
    sph_ok(&[&base[..], &["--out", d, "--every", "10", "--json"]].concat());
    let pvd = std::fs::read_to_string(dir.join("run.pvd")).unwrap();
    assert_eq!(pvd.matches("<DataSet ").count(), 6, "{pvd}");
    for k in 0..6 {
        assert!(dir.join(format!("fluid_{k:06}.vtp")).exists());
    }
    assert!(!dir.join("fluid_000006.vtp").exists());
    let bad = dir.join("every_zero");
    let out = sph()
        .args(base)
        .args(["--out", bad.to_str().unwrap(), "--every", "0"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--every must be at least 1"), "{err}");
    assert!(!bad.exists(), "nothing written for a refused --every");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Progress-bar bytes: a carriage return or an ANSI escape.
fn has_bar_bytes(b: &[u8]) -> bool {
    b.iter().any(|&c| c == b'\r' || c == 0x1b)
}

/// With `--json`, stdout is one JSON document and nothing else, and the
/// piped stderr carries no progress bar.
#[test]
fn json_stdout_is_only_json() {
    let cmds: [&[&str]; 3] = [
        &[
            "run",
            "--scene",
            "paper_box",
            "--duration",
            "0.05",
            "--json",
        ],
        &[
            "bench",
            "--scene",
            "paper_box",
            "--steps",
            "5",
            "--warmup",
            "1",
            "--repeats",
            "1",
            "--json",
        ],
        &[
            "realtime",
            "--scene",
            "paper_box",
            "--duration",
            "0.4",
            "--json",
        ],
    ];
    for args in cmds {
        let out = sph().args(args).output().unwrap();
        assert!(
            out.status.success(),
            "{args:?}: {}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8(out.stdout).unwrap();
        let v: serde_json::Value = serde_json::from_str(&text)
            .unwrap_or_else(|e| panic!("{args:?}: stdout is not one JSON value ({e}): {text}"));
        assert!(v.is_object(), "{args:?}: {text}");
        assert!(!has_bar_bytes(&out.stderr), "{args:?}: {:?}", out.stderr);
    }
}

/// `--quiet` is global (before or after the subcommand): a successful run
/// leaves stderr empty, while stdout keeps the result. Without it the
/// informational line (what was written where) goes to stderr, not stdout.
#[test]
fn quiet_leaves_stderr_empty() {
    let run = ["run", "--scene", "paper_box", "--duration", "0.05"];
    let a = sph().arg("--quiet").args(run).output().unwrap();
    let b = sph().args(run).arg("-q").output().unwrap();
    for out in [&a, &b] {
        assert!(out.status.success());
        assert!(out.stderr.is_empty(), "{:?}", out.stderr);
        assert!(String::from_utf8_lossy(&out.stdout).contains("particles           800"));
    }
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("sph-quiet-{}", std::process::id()));
    let d = dir.to_str().unwrap();
    let loud = sph()
        .args(["reproduce", "one-dof", "--out", d])
        .output()
        .unwrap();
    let quiet = sph()
        .args(["reproduce", "one-dof", "--out", d, "--quiet"])
        .output()
        .unwrap();
    assert!(loud.status.success() && quiet.status.success());
    assert_eq!(
        String::from_utf8_lossy(&loud.stderr),
        format!("wrote {d}\n")
    );
    assert!(quiet.stderr.is_empty(), "{:?}", quiet.stderr);
    assert_eq!(loud.stdout, quiet.stdout);
    assert!(!String::from_utf8_lossy(&loud.stdout).contains("wrote"));
    // Errors are still reported under --quiet, with a non-zero exit.
    let bad = sph()
        .args(["--quiet", "run", "--scene", "no_such_scene"])
        .output()
        .unwrap();
    assert!(!bad.status.success());
    assert!(String::from_utf8_lossy(&bad.stderr).contains("unknown scene"));
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The progress bar is drawn only on a terminal: with stderr piped a run
/// writes nothing there; under a pseudo-terminal (`script`, util-linux) the
/// same run draws its bar, which `--quiet` silences.
#[test]
fn progress_bar_only_on_a_terminal() {
    let args = ["run", "--scene", "paper_box", "--duration", "0.3"];
    let out = sph().args(args).output().unwrap();
    assert!(out.status.success());
    assert!(out.stderr.is_empty(), "{:?}", out.stderr);
    assert!(!has_bar_bytes(&out.stdout));
    let on_tty = |extra: &str| {
        let cmd = format!("'{}' {} {extra}", env!("CARGO_BIN_EXE_sph"), args.join(" "));
        Command::new("script")
            .args(["-qec", &cmd, "/dev/null"])
            .env("TERM", "xterm")
            .stdin(std::process::Stdio::null())
            .output()
    };
    match on_tty("") {
        Err(e) => eprintln!("no `script` to make a terminal ({e}): the bar itself not checked"),
        Ok(tty) => {
            assert!(tty.status.success());
            let text = String::from_utf8_lossy(&tty.stdout);
            // (The terminal turns each newline into \r\n: look for the
            // bar's own text and its erase-line escape.)
            assert!(
                text.contains("/300 steps") && text.contains('\x1b'),
                "{text}"
            );
            let quiet = on_tty("--quiet").unwrap();
            assert!(quiet.status.success());
            let text = String::from_utf8_lossy(&quiet.stdout);
            assert!(
                !text.contains("/300 steps") && !text.contains('\x1b'),
                "{text}"
            );
            assert!(text.contains("particles           800"), "{text}");
        }
    }
}

/// `sph run --mcap` writes a bag and says how many messages: 50 steps of the
/// stirring scene (one tool) are 50 poses + 50 wrenches, and at --rate 100
/// (every 10 steps) 6 frames of cloud, state and TF: 118. `--rate 0` is
/// refused with its reason. The bag's contents are checked by independent
/// readers in scripts/export_check.sh.
#[test]
#[cfg(feature = "ros")]
fn run_mcap_writes_a_bag_and_refuses_a_zero_rate() {
    let bag = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("run_{}.mcap", std::process::id()));
    let b = bag.to_str().unwrap();
    let base = [
        "run",
        "--scene",
        "stirring",
        "--no-adapt",
        "--duration",
        "0.05",
    ];
    let out = sph_ok(&[&base[..], &["--mcap", b, "--rate", "100"]].concat());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("bag                 118 messages"), "{text}");
    let bytes = std::fs::read(&bag).unwrap();
    // the MCAP magic at both ends: the file was finished
    assert!(bytes.starts_with(b"\x89MCAP0\r\n") && bytes.ends_with(b"\x89MCAP0\r\n"));
    std::fs::remove_file(&bag).unwrap();
    let out = sph()
        .args(base)
        .args(["--mcap", b, "--rate", "0"])
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("--rate must be a finite number > 0"), "{err}");
    assert!(!bag.exists(), "nothing written for a refused --rate");
}
