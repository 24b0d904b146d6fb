//! Bad input at the node, over DDS: an in-process ros2-client peer on
//! loopback feeds the node bad poses, a pose flood, bad parameter sets and
//! undecodable samples, and checks each documented reaction (README, "Bad
//! input and the node's reaction") while the fluid keeps running with
//! nothing lost. The start-up cases run the node binary on malformed files.
//! Ignored by default (they need DDS); scripts/ros_tests.sh runs them inside
//! a private network namespace:
//!   cargo test --release --test ros_bad_input -- --ignored --test-threads=1

mod common;

use std::time::{Duration, Instant};

use adaptive_sph::ros::msgs::FluidState;
use adaptive_sph::ros::node::TfMessage;
use common::{
    best_effort, call, diag_after_now, diag_sub, drain, get_client, get_params, node_config,
    param_client, pose, publisher, reliable, set_client, set_request, state_sub, tf_sub, wait_for,
    Diag, GetClient, Peer, Running, SetClient, POSE_TYPE, STYLUS_POSE, UNIT,
};
use ros2_client::rcl_interfaces::{
    SetParametersAtomicallyResponse, SetParametersRequest, SetParametersResponse,
};
use ros2_client::{Client, Message, ParameterValue, ServiceMapping};
use ros2_interfaces_jazzy_serde::geometry_msgs::msg::PoseStamped;
use serde::{Deserialize, Serialize};

/// The test tank of tests/common (500 particles, a sphere tool above the
/// fluid); the malformed-file cases edit its text.
fn scene_text() -> String {
    common::tank_yaml("bad_input", "", "")
}

fn scene_file(tag: &str) -> String {
    common::write_scene(&format!("adaptive_sph_bad_input_{tag}"), &scene_text())
}

/// The node in this process. The count is pinned (`adaptive` false) so
/// that "nothing lost" can be checked as an unchanged count and mass.
fn start_node(domain: u16, tag: &str) -> Running {
    let scene = scene_file(tag);
    let argv = [
        "--scene",
        scene.as_str(),
        "--ros-args",
        "-p",
        "adaptive:=false",
    ];
    let cfg = node_config(domain, &argv);
    Running::spawn(move |stop| adaptive_sph::ros::run(cfg, stop))
}

fn peer(domain: u16) -> Peer {
    common::peer(domain, "bad_input_peer")
}

/// The stylus position the node reports on /tf, newest.
fn tool_position(tf: &ros2_client::Subscription<TfMessage>) -> Option<[f64; 3]> {
    drain(tf)
        .into_iter()
        .flat_map(|m| m.transforms)
        .rfind(|t| t.child_frame_id == "adaptive_sph_stylus")
        .map(|t| {
            let v = t.transform.translation;
            [v.x, v.y, v.z]
        })
}

fn wait_tool_at(tf: &ros2_client::Subscription<TfMessage>, want: [f64; 3]) -> [f64; 3] {
    let mut last = [f64::NAN; 3];
    wait_for(Duration::from_secs(10), || {
        if let Some(p) = tool_position(tf) {
            last = p;
        }
        // the tool moves to its target at max_tool_speed and stops on it;
        // 1e-9 m is round-off of the pose sum
        (0..3)
            .all(|a| (last[a] - want[a]).abs() < 1e-9)
            .then_some(())
    })
    .unwrap_or_else(|| panic!("tool at {last:?}, want {want:?}"));
    last
}

/// Fluid state: count, sim time; asserts finite energy.
fn state(s: &ros2_client::Subscription<FluidState>) -> FluidState {
    let st = wait_for(Duration::from_secs(10), || drain(s).into_iter().last()).expect("a state");
    assert!(st.kinetic_energy.is_finite(), "{st:?}");
    st
}

/// Bad poses: each kind is dropped (or ignored, or renormalised) as
/// documented and counted in /diagnostics; the tool stays at the last
/// accepted pose; the fluid keeps its 500 particles and its mass.
#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn bad_poses_are_dropped_counted_and_lose_nothing() {
    let _node = start_node(51, "poses");
    let mut p = peer(51);
    let diag = diag_sub(&mut p, reliable(100));
    let st_sub = state_sub(&mut p, reliable(100));
    let tf = tf_sub(&mut p, reliable(100));
    let (topic, ty) = (STYLUS_POSE, POSE_TYPE);
    let pub_ = publisher::<PoseStamped>(&mut p, topic, ty, reliable(10));
    // a writer of a 4-byte type on the pose topic: undecodable samples
    #[derive(Debug, Clone, Serialize, Deserialize)]
    struct Short {
        a: u32,
    }
    impl Message for Short {}
    let short_pub = publisher::<Short>(&mut p, topic, ty, reliable(10));

    let d0 = diag_after_now(&diag);
    let s0 = state(&st_sub);
    assert_eq!(s0.count, 500);
    let mass0 = d0.get("total_mass_kg");
    assert_eq!(d0.n("poses_received_total"), 0);

    // a first good pose, and make sure the peer is matched before counting
    let good = [0.45, 0.15, 0.25];
    wait_for(Duration::from_secs(20), || {
        pub_.publish(pose(good[0], good[1], good[2], UNIT, (100, 0)))
            .unwrap();
        std::thread::sleep(Duration::from_millis(50));
        tool_position(&tf)
            .filter(|q| (q[2] - good[2]).abs() < 1e-9)
            .map(|_| ())
    })
    .expect("the first good pose is applied");
    let base = diag_after_now(&diag);
    let k = |d: &Diag, key: &str| d.n(key) - base.n(key);

    const N: u64 = 5;
    let nan = f64::NAN;
    let inf = f64::INFINITY;
    let send = |m: PoseStamped| {
        pub_.publish(m).unwrap();
        // one sample per I/O pass of the node (3 ms), none coalesced
        std::thread::sleep(Duration::from_millis(20));
    };
    for i in 0..N as u32 {
        // the good pose again (same stamp: not stale), so that the older
        // stamp below comes well within STALE_RESET_S of an accepted pose
        send(pose(good[0], good[1], good[2], UNIT, (100, 0)));
        let s = (101, i);
        send(pose(nan, 0.1, 0.1, UNIT, s));
        send(pose(0.1, 0.1, 0.1, [0.0, inf, 0.0, 1.0], s));
        send(pose(0.1, 0.1, 0.1, [0.0; 4], s));
        send(pose(0.1, 0.1, 0.1, [0.0, 0.0, 0.0, 2.0], s));
        send(pose(0.1, 0.1, 0.1, [0.0, 0.0, 0.0, 0.9], s));
        send(pose(10.0, 0.1, 0.1, UNIT, s)); // beyond the 0.5 m margin
        send(pose(0.1, -0.6, 0.1, UNIT, s));
        send(pose(0.1, 0.1, 0.1, UNIT, (99, 0))); // older than the accepted (100, 0)
        short_pub.publish(Short { a: 7 }).unwrap();
        std::thread::sleep(Duration::from_millis(20));
    }
    // still at the first good pose: nothing bad moved it
    let at = wait_tool_at(&tf, good);
    // a near-unit quaternion (|q|^2 = 1.006) is renormalised and applied
    let last = [0.5, 0.2, 0.3];
    send(pose(
        last[0],
        last[1],
        last[2],
        [0.0, 0.0, 0.0, 1.003],
        (102, 0),
    ));
    wait_tool_at(&tf, last);
    // an older stamp (50 s) more than STALE_RESET_S = 1 s after the last
    // accepted pose: a restarted publisher; taken as a new time base
    std::thread::sleep(Duration::from_millis(1200));
    let restarted = [0.4, 0.1, 0.3];
    send(pose(
        restarted[0],
        restarted[1],
        restarted[2],
        UNIT,
        (50, 0),
    ));
    wait_tool_at(&tf, restarted);
    let d = diag_after_now(&diag);
    let counts = [
        ("pose_non_finite_total", 2 * N),
        ("pose_zero_quaternion_total", N),
        ("pose_non_unit_quaternion_total", 2 * N),
        ("pose_out_of_bounds_total", 2 * N),
        ("stale_poses_total", N),
        ("pose_decode_errors_total", N),
        ("poses_renormalised_total", 1),
        ("poses_applied_total", N + 2),
        ("poses_coalesced_total", 0),
        ("pose_stamp_resets_total", 1),
        ("poses_received_total", 10 * N + 2),
        ("dropped_poses_total", 8 * N),
    ];
    let got: Vec<(&str, u64)> = counts.iter().map(|(key, _)| (*key, k(&d, key))).collect();
    assert_eq!(got, counts, "counters since the first good pose");
    // the fluid kept running and lost nothing
    let s1 = state(&st_sub);
    assert_eq!(s1.count, 500);
    assert!(
        s1.sim_time > s0.sim_time + 1.0,
        "{} -> {}",
        s0.sim_time,
        s1.sim_time
    );
    assert_eq!(d.get("total_mass_kg"), mass0, "mass unchanged, bit for bit");
    assert_eq!(d.n("quarantined_total"), 0);
    assert_eq!(d.get("particles"), "500");
    eprintln!(
        "bad poses: {got:?}; tool stayed at {at:?}; sim time {:.2} -> {:.2} s",
        s0.sim_time, s1.sim_time
    );
}

fn rss_kib() -> u64 {
    let s = std::fs::read_to_string("/proc/self/status").unwrap();
    s.lines()
        .find(|l| l.starts_with("VmRSS:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .unwrap()
        .parse()
        .unwrap()
}

/// A flood of poses at 10 kHz for 3 s: the node takes the newest, counts
/// the rest (coalesced, or overwritten in the reader's keep-last-10
/// history), keeps simulating, and its memory stays bounded.
#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn pose_flood_at_10_khz_keeps_the_newest_and_bounded_memory() {
    let _node = start_node(52, "flood");
    let mut p = peer(52);
    let diag = diag_sub(&mut p, reliable(100));
    let st_sub = state_sub(&mut p, reliable(100));
    let tf = tf_sub(&mut p, reliable(100));
    // a teleop device publishes best effort
    let pub_ = publisher::<PoseStamped>(&mut p, STYLUS_POSE, POSE_TYPE, best_effort(1));
    wait_for(Duration::from_secs(20), || {
        pub_.publish(pose(0.45, 0.15, 0.3, UNIT, (0, 0))).unwrap();
        std::thread::sleep(Duration::from_millis(50));
        tool_position(&tf).map(|_| ())
    })
    .expect("matched");
    let d0 = diag_after_now(&diag);
    let s0 = state(&st_sub);
    let rss0 = rss_kib();
    let t0 = Instant::now();
    const RATE: f64 = 10_000.0;
    const SECS: f64 = 3.0;
    let total = (RATE * SECS) as u32;
    let mut rtf = Vec::new();
    let mut rss_max = rss0;
    let mut sent = 0u32;
    while sent < total {
        // publish on schedule: sample i at t0 + i / RATE
        let due = ((t0.elapsed().as_secs_f64() * RATE) as u32).min(total);
        while sent < due {
            // a circle over the fluid, stamped in order
            let a = sent as f64 * 1e-3;
            let m = pose(
                0.3 + 0.1 * a.cos(),
                0.15 + 0.1 * a.sin(),
                0.3,
                UNIT,
                (200 + (sent / 1_000_000) as i32, (sent % 1_000_000) * 1000),
            );
            let _ = pub_.publish(m);
            sent += 1;
        }
        rtf.extend(drain(&st_sub).into_iter().map(|s| s.real_time_factor));
        if sent % 5000 < 50 {
            rss_max = rss_max.max(rss_kib());
        }
        std::thread::sleep(Duration::from_micros(100));
    }
    let wall = t0.elapsed().as_secs_f64();
    let final_target = [
        0.3 + 0.1 * ((total - 1) as f64 * 1e-3).cos(),
        0.15 + 0.1 * ((total - 1) as f64 * 1e-3).sin(),
        0.3,
    ];
    // the newest pose wins
    wait_tool_at(&tf, final_target);
    let d1 = diag_after_now(&diag);
    let s1 = state(&st_sub);
    rss_max = rss_max.max(rss_kib());
    let k = |key: &str| d1.n(key) - d0.n(key);
    let (received, applied, coalesced) = (
        k("poses_received_total"),
        k("poses_applied_total"),
        k("poses_coalesced_total"),
    );
    eprintln!(
        "flood: sent {total} in {wall:.2} s ({:.0}/s); node received {received}, applied {applied}, coalesced {coalesced}, \
         dropped {}, stale {}; rtf during flood min {:.3} mean {:.3}; sim time {:.2} -> {:.2} s; RSS {} -> max {} KiB",
        total as f64 / wall,
        k("dropped_poses_total"),
        k("stale_poses_total"),
        rtf.iter().cloned().fold(f64::INFINITY, f64::min),
        rtf.iter().sum::<f64>() / rtf.len().max(1) as f64,
        s0.sim_time,
        s1.sim_time,
        rss0,
        rss_max
    );
    // every received pose is accounted for: applied, coalesced or rejected
    assert!(received <= total as u64 && received > 0);
    assert_eq!(received, applied + coalesced, "all valid and in order");
    assert_eq!((k("dropped_poses_total"), k("stale_poses_total")), (0, 0));
    // at most one pose per tool per step reaches the solver (the rest are
    // coalesced): steps between the two diagnostics = their simulated time
    // over dt (1 ms; +1 for a step in flight at either end)
    let sim = |d: &Diag| d.get("sim_time_s").parse::<f64>().expect("sim_time_s");
    let steps_max = ((sim(&d1) - sim(&d0)) / 1e-3).ceil() as u64 + 1;
    assert!(
        applied <= steps_max,
        "applied {applied} > steps {steps_max}"
    );
    // it kept simulating: a stalled node would fall to ~0 simulated seconds
    // per wall second; half of real time leaves room for this shared 2-core
    // machine running the peer's 10 kHz publisher in the same process
    // (the real-time factor itself is a benchmark figure, printed above)
    assert!(
        s1.sim_time - s0.sim_time > 0.5 * wall,
        "simulated {:.2} s in {wall:.2} s",
        s1.sim_time - s0.sim_time
    );
    assert_eq!(s1.count, 500);
    assert_eq!(d1.get("total_mass_kg"), d0.get("total_mass_kg"));
    // memory bounded: 30 000 poses of ~100 bytes would be 3 MB if kept;
    // the reader keeps 10 and the command queue one per pass. 16 MiB
    // leaves room for allocator and DDS buffer growth in the process
    assert!(
        rss_max < rss0 + 16 * 1024,
        "RSS grew {} KiB during the flood",
        rss_max - rss0
    );
}

type AtomicClient = Client<SetParametersRequest, SetParametersAtomicallyResponse>;

/// Single sets the node refuses: (name, value, a part of the reason).
fn refusals() -> Vec<(&'static str, ParameterValue, &'static str)> {
    use ParameterValue as V;
    vec![
        ("dt", V::Integer(1), "dt must be a double, got an integer"),
        (
            "dt",
            V::String("fast".into()),
            "dt must be a double, got a string",
        ),
        ("gravity", V::Double(9.81), "gravity must be a double array"),
        ("dt", V::Double(-1.0), "dt"),
        ("dt", V::Double(f64::NAN), "dt"),
        ("stiffness", V::Double(f64::INFINITY), "stiffness"),
        (
            "min_particles",
            V::Integer(-3),
            "min_particles must be in [0, 100000000]",
        ),
        (
            "gravity",
            V::DoubleArray(vec![0.0, 1.0]),
            "gravity must be 3 finite numbers",
        ),
        (
            "no_such_parameter",
            V::Double(1.0),
            "unknown parameter `no_such_parameter`",
        ),
        (
            "h_factor",
            V::Double(3.0),
            "h_factor is read-only at run time",
        ),
        ("seed", V::Integer(5), "seed is read-only at run time"),
        (
            "frame_id",
            V::NotSet,
            "frame_id must be a string, got not set",
        ),
        ("use_sim_time", V::Integer(1), "must be Boolean"),
    ]
}

/// Parameters of the wrong type, out of range, unknown, read-only, unset
/// (NotSet would delete them), and atomic sets: each refused with its
/// reason in the SetParameters result, the old value kept (get_parameters),
/// refusals counted in /diagnostics; an atomic set is all or nothing, also
/// when only a cross-field check fails. An undecodable request, in either
/// wire form, gets no reply, is counted and changes nothing. The fluid
/// keeps running.
// Long: one node through every kind of refusal in turn; each step checks
// that the ones before left every value as it was, and the last check
// counts them all.
#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn bad_parameters_are_refused_with_a_reason_and_change_nothing() {
    use ParameterValue as V;
    let _node = start_node(53, "params");
    let mut p = peer(53);
    let diag = diag_sub(&mut p, reliable(100));
    let st_sub = state_sub(&mut p, reliable(100));
    let getc: GetClient = get_client(&mut p);
    let setc: SetClient = set_client(&mut p);
    let atomic: AtomicClient = param_client(
        &mut p,
        "set_parameters_atomically",
        "SetParametersAtomically",
    );
    let names = [
        "dt",
        "stiffness",
        "min_particles",
        "max_particles",
        "h_factor",
        "seed",
        "frame_id",
        "gravity",
        "use_sim_time",
    ];
    let before = get_params(&getc, &names);
    assert_eq!(before[0], V::Double(0.001));
    assert_eq!(
        (before[2].clone(), before[3].clone()),
        (V::Integer(100), V::Integer(0))
    );
    let d0 = diag_after_now(&diag);
    let s0 = state(&st_sub);

    let cases = refusals();
    let r = call(
        &setc,
        set_request(
            &cases
                .iter()
                .map(|(n, v, _)| (*n, v.clone()))
                .collect::<Vec<_>>(),
        ),
    );
    assert_eq!(r.results.len(), cases.len());
    for ((n, v, why), res) in cases.iter().zip(&r.results) {
        assert!(
            !res.successful && res.reason.contains(why),
            "{n} = {v:?}: {res:?}"
        );
    }
    assert_eq!(get_params(&getc, &names), before, "every old value kept");
    for ((n, v, _), res) in cases.iter().zip(&r.results) {
        eprintln!("{n} = {v:?}: {}", res.reason);
    }

    // atomic: a bad member refuses the whole set
    let a = call(
        &atomic,
        set_request(&[("stiffness", V::Double(60_000.0)), ("dt", V::Integer(1))]),
    );
    assert!(
        !a.result.successful && a.result.reason.contains("dt must be a double"),
        "{:?}",
        a.result
    );
    // atomic, regression: each value passes alone (min 400 <= 500 particles,
    // max 300 >= min 100) but together min > max; it used to apply min 400
    let a = call(
        &atomic,
        set_request(&[
            ("min_particles", V::Integer(400)),
            ("max_particles", V::Integer(300)),
        ]),
    );
    assert!(
        !a.result.successful && a.result.reason.contains("particles"),
        "{:?}",
        a.result
    );
    assert_eq!(
        get_params(&getc, &names),
        before,
        "nothing of a refused atomic set applied"
    );
    // atomic sets are checked as a whole, not member by member: a dt that
    // needs too many CFL sub-steps at the current stiffness is accepted
    // together with a lower stiffness (found with the node's own rules)
    let scene = adaptive_sph::Scene::from_yaml(&scene_text(), "bad_input").unwrap();
    let np = adaptive_sph::live::params::NodeParams::from_scene(&scene, "bad_input");
    let beta0 = np.solver.stiffness;
    let beta1 = beta0 / 100.0;
    let dt1 = (2..100)
        .map(|i| i as f64 * 1e-3)
        .find(|&dt| {
            np.with_change("dt", &V::Double(dt)).is_err()
                && np
                    .with_change("stiffness", &V::Double(beta1))
                    .and_then(|q| q.with_change("dt", &V::Double(dt)))
                    .is_ok()
        })
        .expect("a dt valid only with the lower stiffness");
    let r = call(&setc, set_request(&[("dt", V::Double(dt1))]));
    assert!(
        !r.results[0].successful && r.results[0].reason.contains("sub-steps"),
        "{:?}",
        r.results
    );
    let a = call(
        &atomic,
        set_request(&[("dt", V::Double(dt1)), ("stiffness", V::Double(beta1))]),
    );
    assert!(a.result.successful, "{:?}", a.result);
    assert_eq!(
        get_params(&getc, &["dt", "stiffness"]),
        [V::Double(dt1), V::Double(beta1)]
    );
    // and back, again in the order that fails member by member
    let a = call(
        &atomic,
        set_request(&[("stiffness", V::Double(beta0)), ("dt", V::Double(0.001))]),
    );
    assert!(a.result.successful, "{:?}", a.result);
    assert_eq!(get_params(&getc, &names), before);

    // undecodable requests in either wire form: no reply, dropped and
    // counted, nothing changed, and the next valid request is served.
    // * 4 bytes for a sequence of parameters claiming 1e6 of them, bare
    //   (the Fast DDS form) and after rmw_cyclonedds' 16-byte
    //   cdds_request_header_t (rmw_cyclonedds_cpp/src/serdata.hpp:
    //   `uint64_t guid; int64_t seq;`, ros2-client's Cyclone mapping);
    // * the header alone, its request missing (truncated);
    // * 8 bytes, a header cut short, whose first 4 read as a sequence
    //   length of 2^32 - 1.
    #[derive(Debug, Clone, Serialize, Deserialize)]
    struct Garbage {
        count: u32,
    }
    impl Message for Garbage {}
    #[derive(Debug, Clone, Serialize, Deserialize)]
    struct Nothing {}
    impl Message for Nothing {}
    #[derive(Debug, Clone, Serialize, Deserialize)]
    struct Short {
        half: u64,
    }
    impl Message for Short {}
    fn unanswered<Req: Message + Clone + 'static>(
        p: &mut Peer,
        mapping: ServiceMapping,
        req: Req,
    ) -> bool {
        let junk: Client<Req, SetParametersResponse> = common::try_service_client(
            p,
            mapping,
            "set_parameters",
            ("rcl_interfaces", "SetParameters"),
        )
        .unwrap();
        std::thread::sleep(Duration::from_millis(500)); // discovery of the new client
        let id = junk.send_request(req).unwrap();
        wait_for(Duration::from_secs(2), || match junk.receive_response() {
            Ok(Some((rid, _))) if rid == id => Some(()),
            _ => None,
        })
        .is_none()
    }
    let dropped0 = diag_after_now(&diag).n("service_requests_dropped_total");
    use ServiceMapping::{Cyclone, Enhanced};
    let g = Garbage { count: 1_000_000 };
    assert!(
        unanswered(&mut p, Enhanced, g.clone()),
        "bare garbage answered"
    );
    assert!(
        unanswered(&mut p, Cyclone, g),
        "garbage after a header answered"
    );
    assert!(
        unanswered(&mut p, Cyclone, Nothing {}),
        "a header alone answered"
    );
    assert!(
        unanswered(&mut p, Enhanced, Short { half: u64::MAX }),
        "a short header answered"
    );
    assert_eq!(
        diag_after_now(&diag).n("service_requests_dropped_total") - dropped0,
        4,
        "each undecodable request dropped and counted once"
    );
    let r = call(
        &setc,
        set_request(&[
            ("max_particles", V::Integer(0)),
            ("min_particles", V::Integer(100)),
        ]),
    );
    assert!(r.results.iter().all(|x| x.successful), "{:?}", r.results);
    assert_eq!(get_params(&getc, &names), before);

    let d1 = diag_after_now(&diag);
    let s1 = state(&st_sub);
    // 13 single refusals + 2 refused atomic sets + dt alone
    assert_eq!(
        d1.n("parameter_sets_rejected_total") - d0.n("parameter_sets_rejected_total"),
        13 + 2 + 1,
        "every refusal counted, use_sim_time's too"
    );
    assert_eq!(s1.count, 500);
    assert!(s1.sim_time > s0.sim_time);
    assert_eq!(d1.get("total_mass_kg"), d0.get("total_mass_kg"));
    assert_eq!(d1.n("quarantined_total"), 0);
}

/// Runs the node binary; returns (exit code, stderr).
fn run_node(args: &[&str]) -> (i32, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_adaptive_sph_node"))
        .args(args)
        .env("ROS_DISTRO", "jazzy")
        .env("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
        .env("ROS_DOMAIN_ID", "54")
        .output()
        .unwrap();
    (
        out.status.code().unwrap_or(-1),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// A malformed params file or scene file: the node refuses to start, exit
/// code 2, with an error naming the file, the line or field, and the reason.
/// (The binary would join DDS if it started, hence inside `unshare -n`.)
#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn malformed_params_file_and_scene_refuse_to_start() {
    let dir = std::path::Path::new(env!("CARGO_TARGET_TMPDIR"))
        .join(format!("adaptive_sph_bad_files_{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let file = |name: &str, text: &str| {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_string_lossy().into_owned()
    };
    let good_scene = file("good.yaml", &scene_text());
    let params_cases = [
        (
            "indent.yaml",
            "/**:\n  ros__parameters:\n    dt: 0.001\n   bad: 2\n",
            &["not valid YAML", "line 4"][..],
        ),
        (
            "mixed.yaml",
            "/**:\n  ros__parameters:\n    gravity: [0.0, x, 1]\n",
            &["parameter `gravity`", "one type"][..],
        ),
        (
            "range.yaml",
            "/**:\n  ros__parameters:\n    dt: -5.0\n",
            &["parameter `dt`", "must be a finite number > 0, got -5"][..],
        ),
        (
            "type.yaml",
            "/**:\n  ros__parameters:\n    adaptive: 3\n",
            &["parameter `adaptive`", "must be a bool"][..],
        ),
        (
            "noparams.yaml",
            "/**:\n  dt: 0.001\n",
            &["ros__parameters"][..],
        ),
        (
            "list.yaml",
            "- 1\n- 2\n",
            &["top level must be a mapping"][..],
        ),
    ];
    for (name, text, want) in params_cases {
        let f = file(name, text);
        let (code, err) = run_node(&["--scene", &good_scene, "--ros-args", "--params-file", &f]);
        assert_eq!(code, 2, "{name}: {err}");
        assert!(err.contains(&format!("params file {f}")), "{name}: {err}");
        for w in want {
            assert!(err.contains(w), "{name}: want `{w}` in {err}");
        }
        assert!(!err.contains(" up: "), "{name}: started: {err}");
        eprintln!("{name}: {}", err.trim());
    }
    let scene_cases = [
        (
            "syntax.yaml",
            scene_text().replace("max: [0.3, 0.3, 0.15]}", "max: [0.3, 0.3, 0.15]"),
            &["line", "did not find expected"][..],
        ),
        (
            "spacing.yaml",
            scene_text().replace("spacing: 0.03", "spacing: -0.03"),
            &["fluid.spacing", "must be a finite number > 0"][..],
        ),
        (
            "dt.yaml",
            scene_text().replace("dt: 0.001", "dt: banana"),
            &["solver.dt", "invalid type", "line 7"][..],
        ),
        (
            "radius.yaml",
            scene_text().replace("radius: 0.05", "radius: 0"),
            &["tools[0].shape.radius"][..],
        ),
    ];
    for (name, text, want) in scene_cases {
        let f = file(name, &text);
        let (code, err) = run_node(&["--scene", &f]);
        assert_eq!(code, 2, "{name}: {err}");
        assert!(err.contains(&f), "{name}: {err}");
        for w in want {
            assert!(err.contains(w), "{name}: want `{w}` in {err}");
        }
        eprintln!("{name}: {}", err.trim());
    }
    let (code, err) = run_node(&[
        "--scene",
        &good_scene,
        "--ros-args",
        "--params-file",
        "/nonexistent/p.yaml",
    ]);
    assert_eq!(code, 2);
    assert!(
        err.contains("cannot read params file /nonexistent/p.yaml"),
        "{err}"
    );
    std::fs::remove_dir_all(&dir).ok();
}
