//! Faults and load (issue 6): the node binary under a vanishing subscriber,
//! a dying pose publisher, SIGTERM in the middle of a transition and a CPU
//! hog. Each test starts `adaptive_sph_node` as a child process and watches
//! it over DDS with an in-process ros2-client peer bound to loopback.
//! Ignored by default (they need DDS); scripts/ros_tests.sh runs them inside
//! a private network namespace:
//!   cargo test --release --test ros_faults -- --ignored --test-threads=1
//! `subscriber_that_vanishes_and_comes_back` also needs the Cyclone DDS venv
//! (SPH_VENV, default ~/.cache/adaptive_sph/venv; scripts/ros_tests.sh makes it).

mod common;

use std::io::{BufRead, BufReader};
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use adaptive_sph::ros::msgs::FluidState;
use adaptive_sph::ros::node::TfMessage;
use common::{
    diag_sub, drain, peer, pose, pose_pub, reliable, set_client, set_request, state_sub, tf_sub,
    try_call, wait_for, SetClient, UNIT,
};
use ros2_interfaces_jazzy_serde::diagnostic_msgs::msg::DiagnosticArray;
use ros2_interfaces_jazzy_serde::geometry_msgs::msg::PoseStamped;

// ---------------------------------------------------------------- helpers

/// The test tank (as tests/ros_node.rs; 500 particles at `spacing` 0.03
/// m) with a sphere tool above the fluid; `max_tool_speed` [m/s] as given.
fn scene_file(tag: &str, spacing: f64, max_tool_speed: f64) -> String {
    let text = common::tank_yaml_spaced(
        &format!("faults_{tag}"),
        spacing,
        &format!(", max_tool_speed: {max_tool_speed}"),
        "adaptation: {enabled: false, min_particles: 100, transition_time: 2.0}\n",
    );
    common::write_scene(&format!("adaptive_sph_faults_{tag}"), &text)
}

/// The node binary as a child process; killed (SIGKILL) if a test fails
/// before it stops it.
struct NodeProc {
    child: Child,
    log: PathBuf,
}

impl NodeProc {
    fn pid(&self) -> u32 {
        self.child.id()
    }
    fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
    /// SIGTERM, then waits up to `limit` for the exit. Returns (exit code,
    /// time from the signal to the exit).
    fn terminate(&mut self, limit: Duration) -> (Option<i32>, Duration) {
        signal(self.pid(), "TERM");
        let t = Instant::now();
        while t.elapsed() < limit + Duration::from_secs(5) {
            if let Some(s) = self.child.try_wait().unwrap() {
                return (s.code(), t.elapsed());
            }
            std::thread::sleep(Duration::from_millis(2));
        }
        (None, t.elapsed())
    }
}

impl Drop for NodeProc {
    fn drop(&mut self) {
        if self.child.try_wait().ok().flatten().is_none() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// How the node is scheduled.
#[derive(Clone, Copy, PartialEq)]
enum Sched {
    /// An ordinary child process.
    Plain,
    /// In a session of its own raised to nice -10 (see [`raise`]).
    Raised,
    /// Raised and pinned to this core (taskset).
    Pinned(usize),
}

/// Starts the node binary on `domain` with `args` after `--ros-args`.
/// setsid and taskset exec the node, so the pid is the node's.
fn spawn_node(domain: u16, scene: &str, args: &[&str], sched: Sched) -> NodeProc {
    let bin = env!("CARGO_BIN_EXE_adaptive_sph_node");
    let log = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!(
        "adaptive_sph_faults_node_{domain}_{}.log",
        std::process::id()
    ));
    let out = std::fs::File::create(&log).unwrap();
    let mut cmd = match sched {
        Sched::Plain => Command::new(bin),
        Sched::Raised => {
            let mut k = Command::new("setsid");
            k.arg(bin);
            k
        }
        Sched::Pinned(c) => {
            let mut k = Command::new("setsid");
            k.args(["taskset", "-c", &c.to_string(), bin]);
            k
        }
    };
    cmd.args(["--scene", scene, "--ros-args"])
        .args(args)
        .env("ROS_DOMAIN_ID", domain.to_string())
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("ROS_DISTRO", "jazzy")
        .stdout(out.try_clone().unwrap())
        .stderr(out);
    let node = NodeProc {
        child: cmd.spawn().expect("start adaptive_sph_node"),
        log,
    };
    if sched != Sched::Plain {
        raise(node.pid());
    }
    node
}

/// Gives the session (autogroup) of `pid` the weight of nice -10, about
/// nine times that of an ordinary session. With autogroups the scheduler
/// shares a core between sessions first; other developers' builds on this
/// 2-core machine would otherwise take an unknown share of the node's core.
/// The node and the hog each get such a session, so they split the core
/// evenly and the rest of the machine hardly matters. Needs root
/// (CAP_SYS_NICE), as the DDS tests' `unshare -n` does.
fn raise(pid: u32) {
    // the new session exists once setsid has run in the child
    let path = format!("/proc/{pid}/autogroup");
    let ok = wait_for(Duration::from_secs(2), || {
        let own = std::fs::read_to_string(&path).ok()?;
        let ours = std::fs::read_to_string("/proc/self/autogroup").ok()?;
        (own.split_whitespace().next() != ours.split_whitespace().next()).then_some(())
    });
    assert!(ok.is_some(), "{pid} did not get a session of its own");
    std::fs::write(&path, "-10").unwrap_or_else(|e| panic!("raise {path}: {e} (needs root)"));
}

fn signal(pid: u32, sig: &str) {
    let ok = Command::new("kill")
        .args([&format!("-{sig}"), &pid.to_string()])
        .status()
        .unwrap()
        .success();
    assert!(ok, "kill -{sig} {pid}");
}

/// VmRSS of a process [kB].
fn rss_kb(pid: u32) -> u64 {
    let s = std::fs::read_to_string(format!("/proc/{pid}/status")).unwrap();
    s.lines()
        .find_map(|l| l.strip_prefix("VmRSS:"))
        .and_then(|v| v.split_whitespace().next())
        .and_then(|v| v.parse().ok())
        .expect("VmRSS")
}

/// A busy loop pinned to `cpu`, in a raised session like the node's: while
/// it runs, a node pinned to the same core gets about half of it.
struct Hog(Child);

impl Hog {
    fn start(cpu: usize) -> Hog {
        let h = Hog(Command::new("setsid")
            .args([
                "taskset",
                "-c",
                &cpu.to_string(),
                "sh",
                "-c",
                "while :; do :; done",
            ])
            .spawn()
            .expect("start the hog"));
        raise(h.0.id());
        h
    }
}

impl Drop for Hog {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// An unstamped pose of the stylus (never stale, whatever the order of peers).
fn pose_msg(x: [f64; 3]) -> PoseStamped {
    pose(x[0], x[1], x[2], UNIT, (0, 0))
}

/// Sets parameters; panics unless every one is accepted.
fn set_params(set: &SetClient, ps: &[(&str, ros2_client::ParameterValue)]) {
    let r = try_call(set, set_request(ps), Duration::from_secs(20))
        .unwrap_or_else(|| panic!("no set_parameters reply"));
    for (x, (n, _)) in r.results.iter().zip(ps) {
        assert!(x.successful, "{n}: {}", x.reason);
    }
}

/// The value of key `k` in the node's latest diagnostics status.
fn diag_value(d: &DiagnosticArray, k: &str) -> Option<String> {
    d.status
        .first()?
        .values
        .iter()
        .find(|x| x.key == k)
        .map(|x| x.value.clone())
}

fn no_panic(node: &NodeProc) {
    let log = node.log_text();
    assert!(!log.contains("panicked"), "node log:\n{log}");
}

// ---------------------------------------------------------------- SIGTERM

/// Upper bound on the time from SIGTERM to the exit (the same bound
/// scripts/ros_tests.sh applies to the python peer run). Measured 2–10 ms;
/// the slack covers a loaded 2-core machine.
const SHUTDOWN_LIMIT: Duration = Duration::from_secs(1);

/// SIGTERM while a transition runs (target_particles set through the
/// parameter service, T_b = 30 s so it is surely still running): exit code
/// 0 within SHUTDOWN_LIMIT, no panic, the shutdown logged as complete.
#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn sigterm_during_transition_exits_cleanly() {
    use ros2_client::ParameterValue as V;
    let scene = scene_file("sigterm", 0.03, 5.0);
    let mut node = spawn_node(51, &scene, &["-p", "transition_time:=30.0"], Sched::Plain);
    let mut p = peer(51, "faults_sigterm_peer");
    let states = state_sub(&mut p, reliable(10));
    let set = set_client(&mut p);
    let s0 = wait_for(Duration::from_secs(20), || drain(&states).pop()).expect("a state");
    assert_eq!((s0.count, s0.transition_progress), (500, 1.0), "{s0:?}");
    set_params(&set, &[("target_particles", V::Integer(250))]);
    let during = wait_for(Duration::from_secs(10), || {
        drain(&states)
            .into_iter()
            .rev()
            .find(|s| s.target_count == 250 && s.transition_progress > 0.0)
    })
    .expect("a running transition");
    assert!(during.transition_progress < 1.0, "{during:?}");
    std::thread::sleep(Duration::from_millis(300));
    let last = drain(&states).pop().unwrap_or(during);
    assert!(
        last.target_count == 250 && last.count == 500 && last.transition_progress < 1.0,
        "transition still running when the signal is sent: {last:?}"
    );
    let (code, took) = node.terminate(SHUTDOWN_LIMIT);
    let log = node.log_text();
    assert_eq!(code, Some(0), "exit code; log:\n{log}");
    assert!(took <= SHUTDOWN_LIMIT, "exit {took:?} after SIGTERM");
    assert!(log.contains("shutdown complete"), "log:\n{log}");
    no_panic(&node);
    eprintln!(
        "SIGTERM at transition progress {:.3}: exit 0 after {:.1} ms",
        last.transition_progress,
        took.as_secs_f64() * 1e3
    );
}

// ---------------------------------------------------------------- dead-man

/// The tool's position from the latest /tf message.
fn tool_position(tf: &ros2_client::Subscription<TfMessage>) -> Option<nalgebra::Vector3<f64>> {
    drain(tf).pop().and_then(|m| {
        m.transforms
            .iter()
            .find(|t| t.child_frame_id == "adaptive_sph_stylus")
            .map(|t| {
                let v = &t.transform.translation;
                nalgebra::Vector3::new(v.x, v.y, v.z)
            })
    })
}

/// A pose publisher that dies while its tool is on the way to a far target
/// (max_tool_speed 0.2 m/s, so the 0.3 m trip takes 1.5 s): with
/// pose_timeout 0.3 s the tool stops where it is, short of the target, and
/// /diagnostics reports it held (WARN); a new publisher releases it and the
/// tool goes on. With pose_timeout 0 the same fault lets the tool finish
/// its trip and nothing is held.
#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn pose_publisher_that_dies_leaves_the_tool_held() {
    use ros2_client::ParameterValue as V;
    let scene = scene_file("deadman", 0.03, 0.2);
    let node = spawn_node(52, &scene, &["-p", "pose_timeout:=0.3"], Sched::Plain);
    let mut mon = peer(52, "faults_deadman_monitor");
    let tf = tf_sub(&mut mon, reliable(10));
    let diags = diag_sub(&mut mon, reliable(10));
    let set = set_client(&mut mon);
    let start = wait_for(Duration::from_secs(20), || tool_position(&tf)).expect("tool on /tf");
    assert!((start - nalgebra::Vector3::new(0.45, 0.15, 0.3)).norm() < 1e-6);

    // A publisher that commands a far target and then dies (its participant
    // is dropped); returns the tool position when it died.
    let publish_then_die = |target: [f64; 3], tag: &str| {
        let mut a = peer(52, tag);
        let w = pose_pub(&mut a, reliable(10));
        let end = Instant::now() + Duration::from_secs(10);
        // the first pose reaches the node only after discovery: publish until
        // the tool moves, then for 0.2 s more
        let mut moved_at = None;
        while Instant::now() < end {
            w.publish(pose_msg(target)).unwrap();
            std::thread::sleep(Duration::from_millis(20));
            if let Some(x) = tool_position(&tf) {
                if moved_at.is_none() && (x - start).norm() > 1e-3 {
                    moved_at = Some(Instant::now());
                }
            }
            if moved_at.is_some_and(|t| t.elapsed() > Duration::from_millis(200)) {
                break;
            }
        }
        assert!(moved_at.is_some(), "the tool never moved");
        drop(w);
        drop(a);
    };

    // 1. pose_timeout 0.3 s: held short of the target
    let far = nalgebra::Vector3::new(0.15, 0.15, 0.3);
    publish_then_die([far.x, far.y, far.z], "faults_dying_pub_1");
    std::thread::sleep(Duration::from_millis(1500));
    let a = wait_for(Duration::from_secs(2), || tool_position(&tf)).unwrap();
    std::thread::sleep(Duration::from_millis(1000));
    let b = wait_for(Duration::from_secs(2), || tool_position(&tf)).unwrap();
    // 1 mm: the held tool does not move at all (its target is its pose)
    assert!((b - a).norm() < 1e-3, "tool still moving: {a:?} -> {b:?}");
    // the trip is 0.3 m; at 0.2 m/s the tool covers ~0.1 m in the 0.2 s of
    // publishing plus the 0.3 s timeout, so it must stop well short of it
    let short = (far - b).norm();
    assert!(
        short > 0.1,
        "tool at {b:?}, {short} m from the target: not held"
    );
    assert!((b - start).norm() > 0.01, "tool at {b:?} never moved");
    let d = wait_for(Duration::from_secs(3), || drain(&diags).pop()).expect("diagnostics");
    assert_eq!(diag_value(&d, "tools_held").as_deref(), Some("stylus"));
    assert_eq!(d.status[0].level, 1, "WARN: {:?}", d.status[0].message);
    assert!(d.status[0].message.contains("holding still"), "{d:?}");

    // 2. a new publisher releases it: the tool reaches a pose it commands
    let mut c = peer(52, "faults_new_pub");
    let w = pose_pub(&mut c, reliable(10));
    let near = nalgebra::Vector3::new(0.3, 0.15, 0.3);
    // publish until the tool is there and diagnostics show no hold (the
    // stream must go on: 0.3 s after it stops the tool is held again)
    let (mut reached, mut released) = (false, false);
    let end = Instant::now() + Duration::from_secs(10);
    while Instant::now() < end && !(reached && released) {
        w.publish(pose_msg([near.x, near.y, near.z])).unwrap();
        std::thread::sleep(Duration::from_millis(20));
        reached |= tool_position(&tf).is_some_and(|x| (x - near).norm() < 1e-3);
        released |= drain(&diags)
            .iter()
            .any(|d| reached && diag_value(d, "tools_held").as_deref() == Some(""));
    }
    assert!(reached, "released tool did not reach {near:?}");
    assert!(released, "hold not released in diagnostics");
    drop(w);
    drop(c);

    // 3. pose_timeout 0: the same fault, the tool finishes its trip
    set_params(&set, &[("pose_timeout", V::Double(0.0))]);
    let far2 = nalgebra::Vector3::new(0.55, 0.15, 0.3);
    publish_then_die([far2.x, far2.y, far2.z], "faults_dying_pub_2");
    // The trip (0.25 m at about 0.2 m/s) takes about 1.3 s of simulated
    // time; 15 s of wall time leaves room for a node slowed by other work
    // on the machine (a CI dry run beside two busy processes failed at
    // 5 s; alone the whole test takes 5.4 s). With the dead-man on, the
    // tool would never arrive.
    let arrived = wait_for(Duration::from_secs(15), || {
        tool_position(&tf).filter(|x| (x - far2).norm() < 1e-3)
    });
    assert!(arrived.is_some(), "without the dead-man the tool finishes");
    let d = wait_for(Duration::from_secs(3), || drain(&diags).pop()).expect("diagnostics");
    assert_eq!(diag_value(&d, "tools_held").as_deref(), Some(""), "{d:?}");
    no_panic(&node);
    eprintln!("dead-man: held {short:.3} m short of the target; released; off with pose_timeout 0");
}

// ---------------------------------------------------------------- vanishing subscriber

fn venv_python() -> PathBuf {
    let venv = std::env::var("SPH_VENV")
        .map(PathBuf::from)
        .unwrap_or_else(|_| {
            PathBuf::from(std::env::var("HOME").unwrap()).join(".cache/adaptive_sph/venv")
        });
    let py = venv.join("bin/python");
    assert!(
        py.exists(),
        "{py:?} missing: run scripts/ros_tests.sh, which creates the venv"
    );
    py
}

/// The Cyclone python subscriber (tests/python/sub_peer.py) and the totals
/// it prints.
struct SubPeer {
    child: Child,
    rx: std::sync::mpsc::Receiver<(u64, u64, u64)>,
}

impl SubPeer {
    fn start(domain: u16) -> SubPeer {
        let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/python");
        let mut child = Command::new(venv_python())
            .arg("sub_peer.py")
            .current_dir(dir)
            .env("ROS_DOMAIN_ID", domain.to_string())
            .stdout(Stdio::piped())
            .spawn()
            .expect("start sub_peer.py");
        let out = child.stdout.take().unwrap();
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(out).lines().map_while(Result::ok) {
                let n: Vec<u64> = line
                    .split_whitespace()
                    .filter_map(|kv| kv.split_once('=').and_then(|(_, v)| v.parse().ok()))
                    .collect();
                if n.len() == 3 && tx.send((n[0], n[1], n[2])).is_err() {
                    break;
                }
            }
        });
        SubPeer { child, rx }
    }
    /// Waits until it has received clouds, states and diagnostics.
    fn wait_all(&self, timeout: Duration) -> Option<(u64, u64, u64)> {
        wait_for(timeout, || {
            self.rx
                .try_iter()
                .last()
                .filter(|n| n.0 > 0 && n.1 > 0 && n.2 > 0)
        })
    }
    /// SIGKILL: the process sends no goodbye, so the node's writers keep a
    /// matched reliable reader that never acknowledges until its lease ends.
    fn crash(mut self) {
        self.child.kill().unwrap();
        self.child.wait().unwrap();
    }
}

impl Drop for SubPeer {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// A reliable subscriber of the cloud, ~/state and /diagnostics that is
/// killed (no goodbye) and comes back, three times. With `cloud_reliable` on, every
/// writer it matched is reliable. While it is gone (12 s, longer than
/// Cyclone's 10 s default lease, so its match also expires) the node keeps
/// publishing ~/state at rate to a second peer and keeps real time; each
/// returning subscriber gets clouds, states and diagnostics again; the
/// node's resident memory does not grow across the cycles.
#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n (needs the python venv)"]
fn subscriber_that_vanishes_and_comes_back() {
    // spacing 0.05 (108 particles): a step takes 0.17-0.2 ms of the 1 ms dt
    // on the 2-core EPYC VM (`sph bench --scene` of this tank, 1 and 2
    // threads), so a stalled loop shows in the RTF; the 0.03 tank's 500
    // took 0.7-1.2 ms there, real time only on a quiet hour (CI failed on
    // it). The extra fields keep the cloud at 2.2 kB for the memory check.
    let scene = scene_file("vanish", 0.05, 5.0);
    let node = spawn_node(
        53,
        &scene,
        &[
            "-p",
            "cloud_reliable:=true",
            "-p",
            "cloud_fields:=[speed,density]",
        ],
        Sched::Raised,
    );
    let mut mon = peer(53, "faults_vanish_monitor");
    // depth 100 (3 s at 30 Hz): the monitor may be descheduled for a while
    // on the loaded machine without losing states; the rate is binned by
    // the node's own stamps, so it measures the node's publishing
    let states = state_sub(&mut mon, reliable(100));
    wait_for(Duration::from_secs(20), || drain(&states).pop()).expect("a state");
    let first = SubPeer::start(53);
    first
        .wait_all(Duration::from_secs(30))
        .expect("the subscriber receives clouds, states and diagnostics");
    // warm-up: the first match and its buffers
    std::thread::sleep(Duration::from_secs(2));
    let rss0 = rss_kb(node.pid());
    let mut sub = Some(first);
    let mut rates = Vec::new();
    let mut rtfs = Vec::new();
    let mut rss = vec![rss0];
    let mut rss_gone = Vec::new();
    let wall = || {
        std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .unwrap()
            .as_secs_f64()
    };
    for cycle in 0..3 {
        sub.take().unwrap().crash();
        // 12 one-second bins of the node's stamps with the subscriber gone
        let t0 = wall();
        let mut bins = [0usize; 12];
        let end = Instant::now() + Duration::from_millis(12_500);
        drain(&states);
        while Instant::now() < end {
            for s in drain(&states) {
                let at = s.header.stamp.sec as f64 + s.header.stamp.nanosec as f64 * 1e-9 - t0;
                if (0.0..12.0).contains(&at) {
                    bins[at as usize] += 1;
                }
                rtfs.push(s.real_time_factor);
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        rates.extend_from_slice(&bins);
        rss_gone.push(rss_kb(node.pid()));
        let back = SubPeer::start(53);
        let got = back.wait_all(Duration::from_secs(30));
        assert!(
            got.is_some(),
            "cycle {cycle}: the returning subscriber got nothing"
        );
        sub = Some(back);
        rss.push(rss_kb(node.pid()));
    }
    std::thread::sleep(Duration::from_secs(2));
    let rss1 = rss_kb(node.pid());
    drop(sub);
    // publish_rate is 30 Hz: at least 20 states in every second (the slack
    // covers a loaded machine; a blocked writer would give 0)
    let min_rate = *rates.iter().min().unwrap();
    assert!(min_rate >= 20, "~/state per second while gone: {rates:?}");
    // real time kept: the 108-particle tank needs a fifth of a core
    let mut sorted = rtfs.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    assert!(median >= 0.95, "RTF while gone: {rtfs:?}");
    // memory: a leak per vanished subscriber would repeat in every cycle.
    // Cycles 2 and 3 together may add at most 1 MB (measured 0.08 MB with
    // this tank; with the 500-particle one 0.2-0.5 MB, after the first
    // absence had grown it by 2.0 MB, docs/reliability.md, finding 4):
    // keeping one absence's clouds, 12 s x 30 Hz x 2.2 kB = 0.78 MB, per
    // cycle would add 1.6 MB. The whole run at most 4 MB
    let later = rss[rss.len() - 1] as i64 - rss[1] as i64;
    assert!(
        later <= 1024 && rss1 <= rss0 + 4096,
        "RSS {rss0} kB at the start, after each return {rss:?}, at the end {rss1} kB"
    );
    no_panic(&node);
    eprintln!(
        "vanishing subscriber: states/s while gone min {min_rate} (all {rates:?}), RTF median {median:.3}, \
         RSS {rss0} -> {rss1} kB (after each return: {rss:?}; at the end of each absence: {rss_gone:?})"
    );
}

// ---------------------------------------------------------------- CPU hog

/// One ~/state sample as the peer received it.
#[derive(Debug, Clone, Copy)]
struct Sample {
    at: Instant,
    sim: f64,
    count: u32,
    target: u32,
    progress: f64,
}

struct Recorder {
    sub: ros2_client::Subscription<FluidState>,
    samples: Vec<Sample>,
}

impl Recorder {
    fn poll(&mut self) {
        let now = Instant::now();
        for s in drain(&self.sub) {
            self.samples.push(Sample {
                at: now,
                sim: s.sim_time,
                count: s.count,
                target: s.target_count,
                progress: s.transition_progress,
            });
        }
    }
    fn run_for(&mut self, d: Duration) {
        let end = Instant::now() + d;
        while Instant::now() < end {
            self.poll();
            std::thread::sleep(Duration::from_millis(5));
        }
    }
    /// Simulated over wall time in the `window` before sample `i`.
    fn rtf_at(&self, i: usize, window: Duration) -> Option<f64> {
        let s = self.samples[i];
        let j = self.samples[..i]
            .iter()
            .rposition(|x| s.at.duration_since(x.at) >= window)?;
        let a = self.samples[j];
        Some((s.sim - a.sim) / s.at.duration_since(a.at).as_secs_f64())
    }
}

/// A CPU hog on the node's core: the controller lowers the count and the
/// simulation keeps pace with wall time again within 2·T_b of the hog's
/// start, on the wall clock and on the simulation's; once the hog stops the
/// count rises again.
///
/// Determinism on a shared 2-core machine: the node is pinned with taskset
/// to the last core and runs its solver on one thread (`threads:=1`); the
/// hog is a busy loop pinned to the same core; each runs in a session of its
/// own raised to nice -10 ([`raise`]), so the two split the core evenly and
/// other load on the machine hardly matters: while the hog runs the node
/// gets half of what it had. Controller knobs for a prompt reaction and a
/// count that settles: decision_period 0.25 s, filter_time 0.2 s, dead band
/// 0.2, budget 0.5 (half the step for headroom), max_change at its default
/// 0.25. T_b = 4 s during the test (0.3 s while the count first settles
/// from 4000).
///
/// Why the wall clock needs the headroom: a decrease keeps computing the
/// vanishing particles until T_b ends, with h (and the neighbour count)
/// growing towards the new count's, so a transition step costs about 1.4
/// steady ones. With half the core, the transition then runs at about
/// 0.5 / (1.4 · budget) of real time (0.7 at budget 0.5; 0.6–0.65
/// measured), and T_b of simulated time takes about T_b / 0.65 of wall
/// time, plus the time to notice.
/// At T_b = 2 s that is 3.7–4.0 s (docs/reliability.md), at the bound; at
/// T_b = 4 s, 6.1–6.7 s against 8.
// Long: settle, hog and hog off are one recording of one node; each phase
// starts from the state and samples the one before left.
#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn cpu_hog_lowers_the_count_and_real_time_is_regained() {
    use ros2_client::ParameterValue as V;
    // T_b [s]; ADAPTIVE_SPH_HOG_TB overrides it (docs/reliability.md
    // records T_b = 2 s too)
    let tb_env = std::env::var("ADAPTIVE_SPH_HOG_TB").ok();
    let tb: f64 = tb_env.map_or(4.0, |v| v.parse().expect("ADAPTIVE_SPH_HOG_TB: seconds"));
    // the budget; ADAPTIVE_SPH_HOG_BUDGET overrides it (the record has 0.8,
    // the default, too)
    let budget = std::env::var("ADAPTIVE_SPH_HOG_BUDGET").map_or("0.5".to_string(), |v| {
        v.parse::<f64>()
            .expect("ADAPTIVE_SPH_HOG_BUDGET: a fraction");
        v
    });
    let budget_arg = format!("budget:={budget}");
    let cpu = std::thread::available_parallelism().map_or(1, |n| n.get()) - 1;
    let node = spawn_node(
        54,
        "default",
        &[
            "-p",
            "threads:=1",
            "-p",
            &budget_arg,
            "-p",
            "transition_time:=0.3",
            "-p",
            "decision_period:=0.25",
            "-p",
            "filter_time:=0.2",
            "-p",
            "hysteresis:=0.2",
        ],
        Sched::Pinned(cpu),
    );
    let mut mon = peer(54, "faults_hog_monitor");
    let set = set_client(&mut mon);
    let mut rec = Recorder {
        sub: state_sub(&mut mon, reliable(10)),
        samples: Vec::new(),
    };
    wait_for(Duration::from_secs(20), || {
        rec.poll();
        rec.samples.last().copied()
    })
    .expect("a state");

    // 1. settle: no transition for 4 s and real time kept over the last 2 s
    let settle_end = Instant::now() + Duration::from_secs(120);
    let mut settled = None;
    let mut tb_set = false;
    while Instant::now() < settle_end {
        rec.run_for(Duration::from_millis(200));
        let i = rec.samples.len() - 1;
        let quiet = rec
            .samples
            .iter()
            .rev()
            .take_while(|s| rec.samples[i].at.duration_since(s.at) < Duration::from_secs(4))
            .all(|s| s.progress >= 1.0 && s.count == s.target);
        let long = rec.samples[0].at.elapsed() > Duration::from_secs(6);
        if quiet
            && long
            && rec
                .rtf_at(i, Duration::from_secs(2))
                .is_some_and(|r| r >= 0.98)
        {
            if !tb_set {
                set_params(&set, &[("transition_time", V::Double(tb))]);
                tb_set = true;
                continue;
            }
            settled = Some(rec.samples[i].count);
            break;
        }
    }
    let n_settled = settled.expect("the count settles in real time before the hog");

    // 2. the hog on the node's core; record until real time is regained
    let hog = Hog::start(cpu);
    let t_hog = Instant::now();
    let i_hog = rec.samples.len();
    let sim_hog = rec.samples[i_hog - 1].sim;
    let rtf = |rec: &Recorder, i: usize| rec.rtf_at(i, Duration::from_millis(500));
    // real time regained: once the lowered count is reached, the simulated
    // time advances at least 0.98 as fast as wall time over 0.5 s
    let find = |rec: &Recorder| -> Option<(usize, usize)> {
        let drop_at = (i_hog..rec.samples.len()).find(|&i| rec.samples[i].target < n_settled)?;
        let n_low = rec.samples[drop_at].target;
        let regain = (drop_at..rec.samples.len())
            .skip_while(|&i| rec.samples[i].count != n_low)
            .find(|&i| rtf(rec, i).is_some_and(|r| r >= 0.98))?;
        Some((drop_at, regain))
    };
    let end = t_hog + Duration::from_secs(60);
    let mut found = None;
    while Instant::now() < end && found.is_none() {
        rec.run_for(Duration::from_millis(200));
        found = find(&rec);
    }
    rec.run_for(Duration::from_secs(1));
    drop(hog);
    // the timeline, every second from the hog's start (for the record)
    let mut line = String::new();
    let mut next = t_hog;
    for i in i_hog..rec.samples.len() {
        let s = rec.samples[i];
        if s.at >= next {
            next += Duration::from_secs(1);
            line += &format!(
                " [{:.0}s n={}->{} s={:.2} rtf={:.2}]",
                s.at.duration_since(t_hog).as_secs_f64(),
                s.count,
                s.target,
                s.progress,
                rtf(&rec, i).unwrap_or(f64::NAN)
            );
        }
    }
    eprintln!("hog timeline:{line}");
    let (drop_at, regain) = found.expect("count lowered and real time regained under the hog");
    let n_low = rec.samples[drop_at].target;
    let t_decide = rec.samples[drop_at].at.duration_since(t_hog).as_secs_f64();
    let wall_regain = rec.samples[regain].at.duration_since(t_hog).as_secs_f64();
    let sim_regain = rec.samples[regain].sim - sim_hog;
    let behind = (i_hog..regain)
        .filter_map(|i| rtf(&rec, i))
        .fold(f64::INFINITY, f64::min);
    assert!(
        (n_low as f64) < 0.9 * n_settled as f64,
        "count {n_settled} -> {n_low}: not lowered by the hog"
    );
    // T_b is simulated time (the transition ramps over the solver's clock);
    // the bound holds on both clocks
    assert!(
        wall_regain <= 2.0 * tb,
        "real time regained {wall_regain:.2} s of wall time after the hog started \
         (2 T_b = {} s); count {n_settled} -> {n_low} decided at {t_decide:.2} s",
        2.0 * tb
    );
    assert!(
        sim_regain <= 2.0 * tb,
        "real time regained {sim_regain:.2} s of simulated time after the hog started \
         (2 T_b = {} s); count {n_settled} -> {n_low} decided at {t_decide:.2} s",
        2.0 * tb
    );

    // 3. the hog stops: the count rises again
    let i_off = rec.samples.len();
    let t_off = Instant::now();
    let low_now = rec.samples[i_off - 1].target;
    let mut risen = None;
    let end = Instant::now() + Duration::from_secs_f64(3.0 * tb + 5.0);
    while Instant::now() < end && risen.is_none() {
        rec.run_for(Duration::from_millis(100));
        risen = rec.samples[i_off..]
            .iter()
            .find(|s| s.target as f64 >= 1.2 * low_now as f64)
            .map(|s| (s.target, s.at.duration_since(t_off).as_secs_f64()));
    }
    let (n_up, t_up) = risen.expect("the count rises once the hog stops");
    no_panic(&node);
    eprintln!(
        "hog on cpu {cpu}: settled {n_settled}; hog: lowered to {n_low} (decided at {t_decide:.2} s), \
         real time regained after {sim_regain:.2} s simulated = {wall_regain:.2} s wall (2 T_b = {:.0} s; \
         worst 0.5 s RTF {behind:.2}); \
         hog off: target {n_up} at {t_up:.2} s",
        2.0 * tb
    );
}
