//! Fuzzing of everything the node receives, without DDS: arbitrary bytes
//! and mutated valid CDR encodings go through the exact decoding path the
//! node's endpoints use, and what decodes goes on through the node's own
//! handling (pose intake, parameter gate) into a running simulation.
//!
//! Decoding paths (ros2-client 0.12.1 on rustdds 0.15.1):
//! * topics (`~/tools/<name>/pose`): a `Subscription<M>` is a
//!   `SimpleDataReaderCdr<M>`: rustdds splits the 4-byte encapsulation header
//!   (`SerializedPayload::from_bytes`), keeps only the representations
//!   `CDRDeserializerAdapter::supported_encodings()` lists, and decodes with
//!   `CDRDeserializerAdapter::<M>::from_bytes`;
//! * services (`~/reset` and the six parameter services, the node's own
//!   layer `adaptive_sph::ros::services`): the reader's adapter passes the
//!   bytes through with their encoding, and `services::wire::classify`
//!   decides the form (bare or after rmw_cyclonedds' request header) and
//!   decodes them; the parameter requests then go through
//!   `services::params::ParamServices`, as on the node.
//!
//! Run: `cargo test --release --test fuzz_decode` (a few seconds).

mod common;

use std::sync::Mutex;

use adaptive_sph::live::params::{NodeParams, ParamGate, ParamValue};
use adaptive_sph::live::sim_thread::build_engine;
use adaptive_sph::ros::node::cdr_le;
use adaptive_sph::ros::pose::{PoseCounters, PoseIntake};
use adaptive_sph::ros::services::params::{to_msg, ParamServices};
use adaptive_sph::ros::services::wire::{self, Body, Meta};
use adaptive_sph::ros::services::TriggerIn;
use adaptive_sph::Scene;
use proptest::prelude::*;
use ros2_interfaces_jazzy_serde::geometry_msgs::msg::PoseStamped;
use ros2_interfaces_jazzy_serde::rcl_interfaces::msg::Parameter;
use ros2_interfaces_jazzy_serde::rcl_interfaces::srv::{
    DescribeParametersRequest, GetParameterTypesRequest, GetParametersRequest,
    ListParametersRequest, SetParametersRequest,
};
use ros2_interfaces_jazzy_serde::std_srvs::srv::TriggerRequest;
use rustdds::bytes::Bytes;
use rustdds::no_key::DeserializerAdapter;
use rustdds::rpc::SampleIdentity;
use rustdds::{CDRDeserializerAdapter, SerializedPayload};
use rustdds::{SequenceNumber, GUID};
use serde::de::DeserializeOwned;

/// A topic sample as a `Subscription<M>` decodes it.
fn decode_topic<M: DeserializeOwned + 'static>(wire: &[u8]) -> Option<M> {
    let payload = SerializedPayload::from_bytes(&Bytes::copy_from_slice(wire)).ok()?;
    let rep = payload.representation_identifier;
    if !<CDRDeserializerAdapter<M> as DeserializerAdapter<M>>::supported_encodings().contains(&rep)
    {
        return None;
    }
    CDRDeserializerAdapter::<M>::from_bytes(&payload.value, rep).ok()
}

/// A service request as the node's service layer decodes it, from a
/// Cyclone DDS writer (vendor 0x0110) without inline QoS: either form.
fn decode_request<R: Body>(wire: &[u8]) -> Option<R> {
    let payload = SerializedPayload::from_bytes(&Bytes::copy_from_slice(wire)).ok()?;
    let mut g = [3u8; 16];
    g[..2].copy_from_slice(&wire::VENDOR_CYCLONE);
    let meta = Meta {
        sample: SampleIdentity {
            writer_guid: GUID::from_bytes(g),
            sequence_number: SequenceNumber::from(1),
        },
        related: None,
    };
    wire::classify::<R>(&payload.value, payload.representation_identifier, &meta)
        .ok()
        .map(|(_, r)| r)
}

/// The 500-particle tank of the DDS tests with its sphere tool.
fn scene() -> Scene {
    Scene::from_yaml(&common::tank_yaml("fuzz", "", ""), "fuzz").expect("fuzz scene")
}

/// The node's receiving side: pose intake and parameter gate, feeding one
/// simulation (shared by all cases; each case steps it once).
struct Receiver {
    scene: Scene,
    engine: adaptive_sph::live::engine::Engine,
    intake: PoseIntake,
    counts: PoseCounters,
    gate: ParamGate,
    mass0: f64,
    now_s: f64,
}

impl Receiver {
    fn new() -> Receiver {
        let scene = scene();
        let p = NodeParams::from_scene(&scene, "fuzz");
        let engine = build_engine(&scene, &p).unwrap();
        let mass0 = engine.solver().total_mass();
        Receiver {
            scene,
            engine,
            intake: PoseIntake::default(),
            counts: PoseCounters::default(),
            gate: ParamGate::new(p),
            mass0,
            now_s: 0.0,
        }
    }

    /// What the node's I/O loop does with a pose sample, then one step.
    fn pose(&mut self, m: &PoseStamped) {
        self.now_s += 0.01;
        let (lo, hi) = (self.scene.container.lo(), self.scene.container.hi());
        let margin = self.gate.current().pose_margin;
        let _ = self
            .intake
            .offer(m, self.now_s, lo, hi, margin, &mut self.counts);
        if let Some(iso) = self.intake.take(&mut self.counts) {
            assert!(iso.translation.vector.iter().all(|x| x.is_finite()));
            assert!((iso.rotation.quaternion().norm() - 1.0).abs() < 1e-9);
            self.engine.solver_mut().set_tool_target(0, iso).unwrap();
            self.step_and_check();
        }
    }

    /// What the node's parameter services do with a SetParameters or
    /// SetParametersAtomically request (one request type for both).
    fn set_parameters(&mut self, req: &SetParametersRequest, atomic: bool) {
        let before = self.gate.current().clone();
        let mut use_sim_time = false;
        let mut ps = ParamServices {
            gate: &mut self.gate,
            use_sim_time: &mut use_sim_time,
        };
        let committed: Vec<NodeParams> = if atomic {
            let (r, acc) = ps.set_atomically(req);
            if !r.result.successful {
                assert_eq!(*ps.gate.current(), before, "atomic: all or nothing");
            }
            acc.and_then(|a| a.params).into_iter().collect()
        } else {
            let (r, acc) = ps.set(req);
            assert_eq!(r.results.len(), req.parameters.len());
            acc.into_iter().filter_map(|a| a.params).collect()
        };
        self.gate.current().validate().unwrap();
        if committed.is_empty() {
            return;
        }
        for n in committed {
            n.validate().expect("only valid sets are committed");
            self.engine.apply(&n).expect("a valid set applies");
        }
        self.step_and_check();
    }

    fn step_and_check(&mut self) {
        let r = match self.engine.step() {
            Ok(r) => r,
            // a committed dt/stiffness may need more sub-steps than allowed:
            // the step is refused and the state left as it was (no NaN)
            Err(_) => self.engine.report(),
        };
        let f = self.engine.solver().fluid();
        assert!(f
            .pos
            .iter()
            .chain(f.vel.iter())
            .all(|v| v.iter().all(|x| x.is_finite())));
        assert_eq!(r.step.quarantined, 0);
        // Σ m stays the scene's mass, also through count transitions the
        // fuzzed parameters may start (tests/extremes.rs: within 1e-12)
        let m = self.engine.solver().total_mass();
        assert!(
            (m / self.mass0 - 1.0).abs() < 1e-12,
            "mass {m} vs {}",
            self.mass0
        );
    }
}

static RX: Mutex<Option<Receiver>> = Mutex::new(None);

fn with_rx(f: impl FnOnce(&mut Receiver)) {
    let mut g = RX.lock().unwrap_or_else(|e| e.into_inner());
    f(g.get_or_insert_with(Receiver::new));
}

// ---- generators of valid messages (any field values, including NaN) ----

fn any_f64() -> BoxedStrategy<f64> {
    prop_oneof![
        3 => -1.0f64..1.0,
        1 => any::<f64>(),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(0.0),
    ]
    .boxed()
}

/// Unit, nearly unit (within and beyond the tolerance) and arbitrary.
fn quaternion() -> BoxedStrategy<[f64; 4]> {
    let unit = [-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0].prop_map(|q| {
        let n = q.iter().map(|x| x * x).sum::<f64>().sqrt().max(1e-3);
        q.map(|x| x / n)
    });
    prop_oneof![
        2 => unit.clone(),
        2 => (unit, 0.98f64..1.02).prop_map(|(q, s)| q.map(|x| x * s)),
        1 => [any_f64(), any_f64(), any_f64(), any_f64()],
    ]
    .boxed()
}

fn pose_msg() -> BoxedStrategy<PoseStamped> {
    let coord = || prop_oneof![8 => -0.5f64..0.5, 1 => any_f64()];
    let stamp = prop_oneof![
        2 => Just((0i32, 0u32)),
        2 => (0i32..100, 0u32..1_000_000_000),
        1 => (any::<i32>(), any::<u32>()),
    ];
    (
        stamp,
        "[a-z]{0,6}",
        [coord(), coord(), coord()],
        quaternion(),
    )
        .prop_map(|((sec, nsec), frame, p, q)| {
            let mut m = PoseStamped::default();
            m.header.stamp.sec = sec;
            m.header.stamp.nanosec = nsec;
            m.header.frame_id = frame;
            m.pose.position.x = 0.3 + p[0];
            m.pose.position.y = 0.15 + p[1];
            m.pose.position.z = 0.2 + p[2];
            m.pose.orientation.x = q[0];
            m.pose.orientation.y = q[1];
            m.pose.orientation.z = q[2];
            m.pose.orientation.w = q[3];
            m
        })
        .boxed()
}

fn param_value() -> BoxedStrategy<ParamValue> {
    prop_oneof![
        Just(ParamValue::NotSet),
        any::<bool>().prop_map(ParamValue::Boolean),
        any::<i64>().prop_map(ParamValue::Integer),
        (0i64..5000).prop_map(ParamValue::Integer),
        any_f64().prop_map(ParamValue::Double),
        (0.0f64..0.01).prop_map(ParamValue::Double),
        "[a-z_]{0,12}".prop_map(ParamValue::String),
        proptest::collection::vec(any::<u8>(), 0..4).prop_map(ParamValue::ByteArray),
        proptest::collection::vec(any_f64(), 0..4).prop_map(ParamValue::DoubleArray),
        proptest::collection::vec("[a-z]{0,7}", 0..3).prop_map(ParamValue::StringArray),
    ]
    .boxed()
}

fn param_name() -> BoxedStrategy<String> {
    let names: Vec<String> = adaptive_sph::live::params::PARAMS
        .iter()
        .map(|p| p.name.to_string())
        .chain(["use_sim_time".to_string(), "no_such".to_string()])
        .collect();
    prop_oneof![
        4 => proptest::sample::select(names),
        1 => "[a-z_.]{0,10}",
    ]
    .boxed()
}

fn set_request() -> BoxedStrategy<SetParametersRequest> {
    proptest::collection::vec((param_name(), param_value()), 0..5)
        .prop_map(|ps| SetParametersRequest {
            parameters: ps
                .into_iter()
                .map(|(name, v)| Parameter {
                    name,
                    value: to_msg(&v),
                })
                .collect(),
        })
        .boxed()
}

fn names() -> BoxedStrategy<Vec<String>> {
    proptest::collection::vec(param_name(), 0..4).boxed()
}

/// A valid encoding changed: bytes flipped, cut short, or grown.
fn mutate(valid: Vec<u8>) -> BoxedStrategy<Vec<u8>> {
    let n = valid.len();
    prop_oneof![
        proptest::collection::vec((0..n, any::<u8>()), 1..4).prop_map({
            let v = valid.clone();
            move |flips| {
                let mut w = v.clone();
                for (i, b) in flips {
                    w[i] ^= b | 1;
                }
                w
            }
        }),
        (0..n).prop_map({
            let v = valid.clone();
            move |k| v[..k].to_vec()
        }),
        proptest::collection::vec(any::<u8>(), 1..64).prop_map(move |tail| {
            let mut w = valid.clone();
            w.extend(tail);
            w
        }),
    ]
    .boxed()
}

/// Arbitrary bytes, half of them behind a valid CDR_LE/CDR_BE header so
/// that the decoder itself is reached.
fn arbitrary_wire() -> BoxedStrategy<Vec<u8>> {
    (
        prop_oneof![
            Just(vec![0u8, 1, 0, 0]),
            Just(vec![0u8, 0, 0, 0]),
            Just(vec![])
        ],
        proptest::collection::vec(any::<u8>(), 0..256),
    )
        .prop_map(|(h, b)| [h, b].concat())
        .boxed()
}

fn config() -> ProptestConfig {
    ProptestConfig {
        cases: 1000,
        failure_persistence: None,
        ..ProptestConfig::default()
    }
}

proptest! {
    #![proptest_config(config())]

    /// Any bytes on a pose topic: no panic; what decodes is handled.
    #[test]
    fn pose_arbitrary_bytes(wire in arbitrary_wire()) {
        if let Some(m) = decode_topic::<PoseStamped>(&wire) {
            with_rx(|rx| rx.pose(&m));
        }
    }

    /// Valid PoseStamped encodings with any field values, and mutations
    /// of them: decoded as on the wire, then through the pose intake into
    /// the simulation.
    #[test]
    fn pose_valid_and_mutated(m in pose_msg(), wire in pose_msg().prop_flat_map(|m| mutate(cdr_le(&m)))) {
        let exact = decode_topic::<PoseStamped>(&cdr_le(&m)).expect("a valid encoding decodes");
        prop_assert_eq!(exact.header.stamp.sec, m.header.stamp.sec);
        with_rx(|rx| rx.pose(&exact));
        if let Some(d) = decode_topic::<PoseStamped>(&wire) {
            with_rx(|rx| rx.pose(&d));
        }
    }

    /// SetParameters / SetParametersAtomically requests (one request type
    /// for both): arbitrary bytes, valid requests and mutations of them,
    /// through the node's parameter services.
    #[test]
    fn set_parameters_requests(
        wire in arbitrary_wire(),
        req in set_request(),
        mutated in set_request().prop_flat_map(|r| mutate(cdr_le(&r))),
        atomic in any::<bool>(),
    ) {
        let exact: SetParametersRequest = decode_request(&cdr_le(&req)).expect("decodes");
        prop_assert_eq!(exact.parameters.len(), req.parameters.len());
        for w in [&wire, &mutated] {
            if let Some(r) = decode_request::<SetParametersRequest>(w) {
                with_rx(|rx| rx.set_parameters(&r, atomic));
            }
        }
        with_rx(|rx| rx.set_parameters(&exact, atomic));
    }

    /// The other requests the node serves: decoding must not panic, and
    /// valid ones decode to what was sent.
    #[test]
    fn other_requests(
        wire in arbitrary_wire(),
        ns in names(),
        depth in any::<u64>(),
        which in 0usize..5,
    ) {
        let valid = match which {
            0 => cdr_le(&GetParametersRequest { names: ns.clone() }),
            1 => cdr_le(&GetParameterTypesRequest { names: ns.clone() }),
            2 => cdr_le(&DescribeParametersRequest { names: ns.clone() }),
            3 => cdr_le(&ListParametersRequest { prefixes: ns.clone(), depth }),
            _ => cdr_le(&TriggerRequest {}),
        };
        let mut cut = valid.clone();
        cut.truncate(valid.len() / 2);
        for w in [&wire, &valid, &cut] {
            let _ = decode_request::<GetParametersRequest>(w);
            let _ = decode_request::<GetParameterTypesRequest>(w);
            let _ = decode_request::<DescribeParametersRequest>(w);
            let _ = decode_request::<ListParametersRequest>(w);
            let _ = decode_request::<TriggerIn>(w);
        }
        match which {
            0 => prop_assert_eq!(decode_request::<GetParametersRequest>(&valid).unwrap().names, ns),
            3 => prop_assert_eq!(decode_request::<ListParametersRequest>(&valid).unwrap().depth, depth),
            4 => prop_assert!(decode_request::<TriggerIn>(&valid).is_some()),
            _ => {}
        }
    }
}

/// Hand-picked hostile encodings: a sequence length far beyond the data
/// (must fail, not allocate gigabytes), an empty payload, a header only.
#[test]
fn huge_lengths_and_empty_payloads_are_refused() {
    let mut names_huge = vec![0u8, 1, 0, 0];
    names_huge.extend(u32::MAX.to_le_bytes());
    assert!(decode_request::<GetParametersRequest>(&names_huge).is_none());
    assert!(decode_request::<SetParametersRequest>(&names_huge).is_none());
    // a PoseStamped whose frame_id claims 4 GiB
    let mut pose = vec![0u8, 1, 0, 0];
    pose.extend(1i32.to_le_bytes());
    pose.extend(0u32.to_le_bytes());
    pose.extend(u32::MAX.to_le_bytes());
    assert!(decode_topic::<PoseStamped>(&pose).is_none());
    assert!(decode_topic::<PoseStamped>(&[]).is_none());
    assert!(decode_topic::<PoseStamped>(&[0, 1, 0, 0]).is_none());
    assert!(decode_request::<SetParametersRequest>(&[0, 1]).is_none());
}
