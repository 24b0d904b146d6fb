//! In-process DDS tests of the node: a ros2-client peer on loopback.
//! Ignored by default (they need DDS); scripts/ros_tests.sh runs them inside
//! a private network namespace:
//!   cargo test --release --test ros_node -- --ignored --test-threads=1

mod common;

use std::time::{Duration, Instant};

use adaptive_sph::ros::cloud::read_field;
use adaptive_sph::ros::msgs::PointCloud2Fast;
use common::{
    best_effort, call, cloud_sub, get_client, get_params, latest, node_config, pose, pose_pub,
    reliable, set_client, set_request, subscribe, wait_for, GetClient, Peer, Running, SetClient,
    UNIT,
};
use ros2_interfaces_jazzy_serde::geometry_msgs::msg::WrenchStamped;
use ros2_interfaces_jazzy_serde::std_msgs::msg::UInt32;

/// The test tank (500 particles, the sphere tool above the fluid).
fn scene_file() -> String {
    common::write_scene(
        "adaptive_sph_ros_test",
        &common::tank_yaml("ros_test", "", ""),
    )
}

fn start_node(domain: u16, extra: &[&str]) -> Running {
    let scene = scene_file();
    let mut argv = vec!["--scene", scene.as_str(), "--ros-args"];
    argv.extend_from_slice(extra);
    let cfg = node_config(domain, &argv);
    Running::spawn(move |stop| adaptive_sph::ros::run(cfg, stop))
        .with_shutdown_limit(Duration::from_secs(1))
}

fn peer(domain: u16) -> Peer {
    common::peer(domain, "ros_node_test_peer")
}

#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn cloud_layout_and_values() {
    let _node = start_node(
        41,
        &[
            "-p",
            "cloud_fields:=[speed, density]",
            "-p",
            "frame_id:=lab",
        ],
    );
    let mut p = peer(41);
    let sub = cloud_sub(&mut p);
    let c = latest(&sub, Duration::from_secs(20)).expect("a cloud");
    assert_eq!(c.header.frame_id, "lab");
    assert_eq!((c.height, c.width), (1, 500));
    let names: Vec<&str> = c.fields.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names, ["x", "y", "z", "speed", "density"]);
    assert!(c
        .fields
        .iter()
        .enumerate()
        .all(|(i, f)| f.offset == 4 * i as u32 && f.datatype == 7 && f.count == 1));
    assert_eq!(c.point_step, 20);
    assert_eq!(c.row_step as usize, c.data.len());
    assert!(!c.is_bigendian);
    for i in 0..c.width as usize {
        let (x, y, z) = (
            read_field(&c, i, "x").unwrap(),
            read_field(&c, i, "y").unwrap(),
            read_field(&c, i, "z").unwrap(),
        );
        assert!(
            (-0.01..=0.61).contains(&x)
                && (-0.01..=0.31).contains(&y)
                && (-0.01..=0.41).contains(&z),
            "point {i}: {x} {y} {z}"
        );
        let rho = read_field(&c, i, "density").unwrap();
        assert!(rho > 500.0 && rho < 1500.0, "density {rho}");
        assert!(read_field(&c, i, "speed").unwrap() >= 0.0);
    }
    // a second frame arrives too (periodic publishing)
    assert!(latest(&sub, Duration::from_secs(5)).is_some());
}

#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn parameters_get_set_and_reject() {
    let _node = start_node(42, &[]);
    let mut p = peer(42);
    let (get, set) = param_clients(&mut p);
    use ros2_client::ParameterValue as V;
    let v = get_params(
        &get,
        &[
            "transition_time",
            "mass_compensation",
            "dt",
            "frame_id",
            "nope",
        ],
    );
    assert_eq!(v[0], V::Double(2.0));
    assert_eq!(v[1], V::String("paper_viscous".into()));
    assert_eq!(v[2], V::Double(0.001));
    assert_eq!(v[3], V::String("world".into()));
    assert_eq!(v[4], V::NotSet);

    let res = set_params(
        &set,
        &[
            ("transition_time", V::Double(0.5)),
            ("stiffness", V::Double(-1.0)),
            ("h_factor", V::Double(3.0)),
            ("dt", V::Integer(1)),
            ("mass_compensation", V::String("kernel".into())),
        ],
    );
    assert!(res[0].0, "{res:?}");
    assert!(!res[1].0 && res[1].1.contains("stiffness"), "{res:?}");
    assert!(!res[2].0 && res[2].1.contains("read-only"), "{res:?}");
    assert!(!res[3].0, "{res:?}");
    assert!(res[4].0, "{res:?}");
    let v = get_params(
        &get,
        &[
            "transition_time",
            "stiffness",
            "h_factor",
            "mass_compensation",
        ],
    );
    assert_eq!(v[0], V::Double(0.5));
    assert_eq!(v[1], V::Double(50_000.0), "old value kept");
    assert_eq!(v[2], V::Double(2.0));
    assert_eq!(v[3], V::String("kernel".into()));
}

#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn tool_pose_displaces_fluid_and_wrench_opposes_motion() {
    let _node = start_node(43, &[]);
    let mut p = peer(43);
    let sub = cloud_sub(&mut p);
    let wrench_sub = subscribe::<WrenchStamped>(
        &mut p,
        ("/adaptive_sph/tools/stylus", "wrench"),
        ("geometry_msgs", "WrenchStamped"),
        // the wrench is best effort (the sensor-data convention): a
        // reliable subscriber would not match
        best_effort(10),
    );
    let pose_pub = pose_pub(&mut p, reliable(10));

    let start = nalgebra::Vector3::new(0.45, 0.15, 0.3);
    let target = nalgebra::Vector3::new(0.15, 0.15, 0.07);
    let dir = (target - start).normalize();
    let near = |c: &PointCloud2Fast, r: f32| {
        (0..c.width as usize)
            .filter(|&i| {
                let d = [
                    read_field(c, i, "x").unwrap() - target.x as f32,
                    read_field(c, i, "y").unwrap() - target.y as f32,
                    read_field(c, i, "z").unwrap() - target.z as f32,
                ];
                (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() < r
            })
            .count()
    };
    let before = latest(&sub, Duration::from_secs(20)).expect("a cloud");
    let n_before = near(&before, 0.04);
    assert!(n_before > 5, "fluid at the target before: {n_before}");

    let mut opposing = None;
    let mut seq = 1;
    let end = Instant::now() + Duration::from_secs(12);
    let mut after = 0usize;
    while Instant::now() < end {
        pose_pub
            .publish(pose(target.x, target.y, target.z, UNIT, (10, seq)))
            .unwrap();
        seq += 1;
        while let Ok(Some((w, _))) = wrench_sub.take() {
            assert_eq!(w.header.frame_id, "adaptive_sph_stylus");
            let f = nalgebra::Vector3::new(w.wrench.force.x, w.wrench.force.y, w.wrench.force.z);
            if f.norm() > 1e-3 && f.dot(&dir) < 0.0 && opposing.is_none() {
                opposing = Some(f);
            }
        }
        if let Some(c) = latest(&sub, Duration::from_millis(200)) {
            after = near(&c, 0.04);
            if after == 0 && opposing.is_some() {
                break;
            }
        }
    }
    let f = opposing.expect("a non-zero wrench opposing the motion");
    assert!(
        after == 0,
        "particles left near the tool centre: {after} (before {n_before})"
    );
    eprintln!("wrench opposing motion: {f:?}; particles near target {n_before} -> {after}");
}

fn param_clients(p: &mut Peer) -> (GetClient, SetClient) {
    (get_client(p), set_client(p))
}

fn set_params(set: &SetClient, ps: &[(&str, ros2_client::ParameterValue)]) -> Vec<(bool, String)> {
    call(set, set_request(ps))
        .results
        .iter()
        .map(|x| (x.successful, x.reason.clone()))
        .collect()
}

/// `transition_time`, `mass_compensation` and `ramp` set through the
/// parameter service take effect in the running simulation: with adaptive
/// off, a lower `target_particles` starts a transition of exactly T_b
/// (simulated time) after which ~/particle_count is exactly the target; the
/// simulation reports the mode it uses on /diagnostics. A bad mode string is
/// rejected with a reason and the old value kept.
// Long: one transition followed from the parameter set to its end on
// ~/state, ~/particle_count and /diagnostics.
#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn transition_time_and_mass_compensation_applied_live() {
    use ros2_client::ParameterValue as V;
    const TB: f64 = 0.5;
    let _node = start_node(44, &[]);
    let mut p = peer(44);
    let (get, set) = param_clients(&mut p);
    let count_sub = subscribe::<UInt32>(
        &mut p,
        ("/adaptive_sph", "particle_count"),
        ("std_msgs", "UInt32"),
        reliable(10),
    );
    let state_sub = common::state_sub(&mut p, reliable(10));
    let diag_sub = common::diag_sub(&mut p, reliable(10));
    let s0 = latest(&state_sub, Duration::from_secs(20)).expect("a state");
    assert_eq!((s0.count, s0.target_count), (500, 500), "{s0:?}");
    assert_eq!(s0.transition_progress, 1.0);

    // a bad mode: rejected with the reason, old value kept
    let res = set_params(&set, &[("mass_compensation", V::String("magic".into()))]);
    assert!(
        !res[0].0 && res[0].1.contains("mass_compensation") && res[0].1.contains("paper_viscous"),
        "{res:?}"
    );
    assert_eq!(
        get_params(&get, &["mass_compensation"]),
        [V::String("paper_viscous".into())]
    );

    let res = set_params(
        &set,
        &[
            ("adaptive", V::Boolean(false)),
            ("transition_time", V::Double(TB)),
            ("mass_compensation", V::String("kernel".into())),
            ("ramp", V::String("linear".into())),
            ("target_particles", V::Integer(400)),
        ],
    );
    assert!(res.iter().all(|r| r.0), "{res:?}");
    assert_eq!(
        get_params(&get, &["transition_time", "mass_compensation", "ramp"]),
        [
            V::Double(TB),
            V::String("kernel".into()),
            V::String("linear".into())
        ]
    );

    // follow the transition on ~/state and ~/particle_count
    let mut during: Vec<(f64, f64, u32)> = Vec::new(); // (sim time, progress, count)
    let mut done_at = None;
    let mut counts: Vec<u32> = Vec::new();
    let end = Instant::now() + Duration::from_secs(15);
    while Instant::now() < end && done_at.is_none() {
        while let Ok(Some((s, _))) = state_sub.take() {
            if s.target_count == 400 && s.transition_progress < 1.0 {
                during.push((s.sim_time, s.transition_progress, s.count));
            }
            if s.count == 400 && done_at.is_none() {
                assert_eq!(s.transition_progress, 1.0, "{s:?}");
                done_at = Some(s.sim_time);
            }
        }
        while let Ok(Some((c, _))) = count_sub.take() {
            counts.push(c.data);
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let done_at = done_at.expect("the count reached the target");
    assert!(during.len() >= 3, "transition samples: {during:?}");
    assert!(during.iter().all(|d| d.2 == 500), "{during:?}");
    let (a, b) = (during[0], during[during.len() - 1]);
    let tb = (b.0 - a.0) / (b.1 - a.1);
    assert!((tb / TB - 1.0).abs() < 0.05, "T_b measured {tb} s");
    let t0 = a.0 - a.1 * TB;
    let took = done_at - t0;
    assert!(
        (TB - 1e-6..TB + 0.25).contains(&took),
        "count reached 400 after {took} s of simulated time"
    );
    // ~/particle_count: 500 until the end of the transition, then exactly 400
    let c = latest(&count_sub, Duration::from_secs(5)).expect("a count");
    counts.push(c.data);
    let first_400 = counts.iter().position(|&c| c == 400).expect("count 400");
    assert!(
        counts[..first_400].iter().all(|&c| c == 500)
            && counts[first_400..].iter().all(|&c| c == 400),
        "{counts:?}"
    );
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(
        latest(&count_sub, Duration::from_secs(5)).unwrap().data,
        400
    );

    // the simulation reports the parameters it runs with
    let kv = wait_for(Duration::from_secs(5), || {
        let mut got = None;
        while let Ok(Some((d, _))) = diag_sub.take() {
            if let Some(st) = d.status.first() {
                got = Some(st.values.clone());
            }
        }
        got
    })
    .expect("diagnostics");
    let val = |k: &str| {
        kv.iter()
            .find(|x| x.key == k)
            .map(|x| x.value.clone())
            .unwrap_or_default()
    };
    assert_eq!(val("mass_compensation"), "kernel", "{kv:?}");
    assert_eq!(val("transition_time_s"), "0.5", "{kv:?}");
    assert_eq!(val("ramp"), "linear", "{kv:?}");
    assert_eq!(val("adaptive"), "false", "{kv:?}");
    assert_eq!(val("particles"), "400", "{kv:?}");
    eprintln!(
        "transition: {} samples, T_b measured {tb:.4} s, count 400 at {took:.3} s after the start",
        during.len()
    );
}
