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

    // the simulation reports the parameters it runs with, in a status
    // published after the transition (diagnostics come at 1 Hz: the latest
    // one at hand may be from during it; a CI dry run read one at 0.94 of
    // the transition, 500 particles)
    let mut last = None;
    let kv = wait_for(Duration::from_secs(5), || {
        while let Ok(Some((d, _))) = diag_sub.take() {
            if let Some(st) = d.status.first() {
                last = Some(st.values.clone());
            }
        }
        last.clone()
            .filter(|v| v.iter().any(|x| x.key == "particles" && x.value == "400"))
    })
    .unwrap_or_else(|| panic!("no diagnostics with 400 particles: {last:?}"));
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

/// Every service of the node answers a client of each wire form, with the
/// same answers: ros2-client's Enhanced mapping (the bare payload, as
/// rmw_fastrtps sends it) and its Cyclone mapping (rmw_cyclonedds_cpp's
/// `cdds_request_header_t { uint64_t guid; int64_t seq; }`, serdata.hpp,
/// before the payload; the client takes only a reply that echoes it).
/// Describe gives the declared ranges (dt: (0, 0.1] s, min_particles:
/// [0, 1e8], the rows of `live::params::PARAMS`); each form is counted on
/// /diagnostics; each accepted set arrives on /parameter_events.
// Long: seven services in two forms, one block per service.
#[test]
#[ignore = "DDS: run by scripts/ros_tests.sh inside unshare -n"]
fn every_service_answers_in_both_forms() {
    use ros2_client::{Client, ServiceMapping};
    use ros2_interfaces_jazzy_serde::rcl_interfaces::msg::{
        Parameter, ParameterEvent, ParameterValue,
    };
    use ros2_interfaces_jazzy_serde::rcl_interfaces::srv::*;
    use ros2_interfaces_jazzy_serde::std_srvs::srv::{TriggerRequest, TriggerResponse};
    let _node = start_node(45, &[]);
    let mut p = peer(45);
    let diag = common::diag_sub(&mut p, reliable(100));
    let events = subscribe::<ParameterEvent>(
        &mut p,
        ("/", "parameter_events"),
        ("rcl_interfaces", "ParameterEvent"),
        reliable(100),
    );
    let d0 = common::diag_after_now(&diag);
    let double = |x: f64| ParameterValue {
        type_: 3,
        double_value: x,
        ..Default::default()
    };
    let param = |name: &str, value: ParameterValue| Parameter {
        name: name.into(),
        value,
    };
    let rcl = |ty| ("rcl_interfaces", ty);
    for (k, mapping) in [ServiceMapping::Enhanced, ServiceMapping::Cyclone]
        .into_iter()
        .enumerate()
    {
        let form = format!("{mapping:?}");
        let get: Client<GetParametersRequest, GetParametersResponse> =
            common::try_service_client(&mut p, mapping, "get_parameters", rcl("GetParameters"))
                .unwrap();
        let types: Client<GetParameterTypesRequest, GetParameterTypesResponse> =
            common::try_service_client(
                &mut p,
                mapping,
                "get_parameter_types",
                rcl("GetParameterTypes"),
            )
            .unwrap();
        let list: Client<ListParametersRequest, ListParametersResponse> =
            common::try_service_client(&mut p, mapping, "list_parameters", rcl("ListParameters"))
                .unwrap();
        let describe: Client<DescribeParametersRequest, DescribeParametersResponse> =
            common::try_service_client(
                &mut p,
                mapping,
                "describe_parameters",
                rcl("DescribeParameters"),
            )
            .unwrap();
        let set: Client<SetParametersRequest, SetParametersResponse> =
            common::try_service_client(&mut p, mapping, "set_parameters", rcl("SetParameters"))
                .unwrap();
        let atomic: Client<SetParametersRequest, SetParametersAtomicallyResponse> =
            common::try_service_client(
                &mut p,
                mapping,
                "set_parameters_atomically",
                rcl("SetParametersAtomically"),
            )
            .unwrap();
        let reset: Client<TriggerRequest, TriggerResponse> =
            common::try_service_client(&mut p, mapping, "reset", ("std_srvs", "Trigger")).unwrap();

        let names = |ns: &[&str]| ns.iter().map(|s| s.to_string()).collect::<Vec<_>>();
        let g = call(
            &get,
            GetParametersRequest {
                names: names(&["dt", "frame_id", "nope"]),
            },
        );
        let got: Vec<(u8, f64, String)> = g
            .values
            .iter()
            .map(|v| (v.type_, v.double_value, v.string_value.clone()))
            .collect();
        assert_eq!(
            got,
            [
                (3, 0.001, String::new()),
                (4, 0.0, "world".into()),
                (0, 0.0, String::new())
            ],
            "{form}"
        );
        let t = call(
            &types,
            GetParameterTypesRequest {
                names: names(&["dt", "gravity", "adaptive", "nope"]),
            },
        );
        // ParameterType.msg: double 3, double[] 8, bool 1, not set 0
        assert_eq!(t.types, [3, 8, 1, 0], "{form}");
        let l = call(&list, ListParametersRequest::default()).result;
        assert_eq!(
            l.names.len(),
            adaptive_sph::live::params::PARAMS.len() + 1,
            "{form}: every declared parameter and use_sim_time"
        );
        assert!(l.names.iter().any(|n| n == "use_sim_time"));
        let d = call(
            &describe,
            DescribeParametersRequest {
                names: names(&["dt", "min_particles", "scene"]),
            },
        )
        .descriptors;
        let fr = &d[0].floating_point_range;
        assert_eq!(
            (fr.len(), fr[0].from_value, fr[0].to_value),
            (1, 0.0, 0.1),
            "{form}"
        );
        assert!(
            d[0].additional_constraints.contains("(0, 0.1]"),
            "{:?}",
            d[0]
        );
        assert!(d[0].description.contains("time step") && !d[0].read_only);
        let ir = &d[1].integer_range;
        assert_eq!((ir[0].from_value, ir[0].to_value), (0, 100_000_000));
        assert!(d[2].read_only && d[2].additional_constraints.contains("read-only"));

        let tt = 0.5 + 0.25 * k as f64;
        let r = call(
            &set,
            SetParametersRequest {
                parameters: vec![
                    param("transition_time", double(tt)),
                    param("stiffness", double(-1.0)),
                ],
            },
        );
        let ok: Vec<bool> = r.results.iter().map(|x| x.successful).collect();
        assert_eq!(ok, [true, false], "{form}: {:?}", r.results);
        assert!(r.results[1].reason.contains("stiffness"));
        let a = call(
            &atomic,
            SetParametersRequest {
                parameters: vec![
                    param("viscosity", double(0.02)),
                    param("dt", ParameterValue::default()),
                ],
            },
        );
        assert!(!a.result.successful, "{form}: {:?}", a.result);
        let vis = 0.03 + 0.01 * k as f64;
        let a = call(
            &atomic,
            SetParametersRequest {
                parameters: vec![param("viscosity", double(vis))],
            },
        );
        assert!(a.result.successful, "{form}: {:?}", a.result);
        let g = call(
            &get,
            GetParametersRequest {
                names: names(&["transition_time", "viscosity", "stiffness"]),
            },
        );
        let vals: Vec<f64> = g.values.iter().map(|v| v.double_value).collect();
        assert_eq!(vals, [tt, vis, 50_000.0], "{form}");
        // each accepted set on /parameter_events, with the node's name
        let seen = wait_for(Duration::from_secs(5), || {
            let evs = common::drain(&events);
            let changed: Vec<(String, f64)> = evs
                .iter()
                .filter(|e| e.node == "/adaptive_sph")
                .flat_map(|e| e.changed_parameters.iter())
                .map(|p| (p.name.clone(), p.value.double_value))
                .collect();
            (!changed.is_empty()).then_some(changed)
        })
        .expect("parameter events");
        assert!(seen.contains(&("transition_time".into(), tt)), "{seen:?}");
        let rest = wait_for(Duration::from_secs(2), || {
            if seen.contains(&("viscosity".into(), vis)) {
                return Some(true);
            }
            common::drain(&events)
                .iter()
                .flat_map(|e| e.changed_parameters.iter())
                .any(|p| p.name == "viscosity" && p.value.double_value == vis)
                .then_some(true)
        });
        assert!(rest.is_some(), "{form}: viscosity event");

        let r = call(&reset, TriggerRequest {});
        assert!(
            r.success && r.message.contains("restarted"),
            "{form}: {r:?}"
        );
    }
    let d1 = common::diag_after_now(&diag);
    let n = |k: &str| d1.n(k) - d0.n(k);
    // 9 calls a form (get twice, types, list, describe, set, atomic twice,
    // reset); a repeated call (no reply within 0.7 s) would count more
    assert!(n("service_requests_fastdds_total") >= 9);
    assert!(n("service_requests_cyclone_total") >= 9);
    assert_eq!(n("service_requests_dropped_total"), 0);
    assert_eq!(d1.n("resets") - d0.n("resets"), 2);
}
