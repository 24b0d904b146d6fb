//! The node's services — the six parameter services and `~/reset` — on
//! its own layer over rustdds, so that each request is answered in the
//! form it came in: the bare Fast DDS form (rmw_fastrtps, ros2-client) or
//! the Cyclone form with rmw_cyclonedds' request header ([`wire`]).
//! ros2-client 0.12.1's own servers answer in one fixed mapping.
//!
//! One thread serves them all ([`spawn`]); it owns the endpoints and
//! shares the parameter gate with the I/O loop. Accepted changes go to the
//! simulation, to `/parameter_events` and to the log; refused requests
//! (undecodable, truncated, a bad header) are dropped and counted
//! ([`ServiceStats`], in /diagnostics).

pub mod endpoint;
pub mod params;
pub mod wire;

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use anyhow::anyhow;
use ros2_client::Publisher as RosPublisher;
use ros2_interfaces_jazzy_serde as m;
use rustdds::{DomainParticipant, QosPolicyBuilder, RepresentationIdentifier};
use serde::Serialize;

use m::builtin_interfaces::msg::Time;
use m::rcl_interfaces::msg::ParameterEvent;
use m::rcl_interfaces::srv::{
    DescribeParametersRequest, GetParameterTypesRequest, GetParametersRequest,
    ListParametersRequest, SetParametersRequest,
};
use m::std_srvs::srv::TriggerResponse;

use crate::live::params::{NodeParams, ParamGate};
use crate::live::sim_thread::Command;
use endpoint::{RawServer, Taken};
use params::{Accepted, ParamServices};
use wire::{Body, Form};

/// What the services have seen since start.
#[derive(Debug, Default)]
pub struct ServiceStats {
    pub fastdds: AtomicU64,
    pub cyclone: AtomicU64,
    /// Dropped unanswered: undecodable in both forms, truncated, a bad
    /// header or encoding.
    pub dropped: AtomicU64,
}

/// A snapshot of [`ServiceStats`].
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct ServiceCounts {
    pub fastdds: u64,
    pub cyclone: u64,
    pub dropped: u64,
}

impl ServiceStats {
    pub fn counts(&self) -> ServiceCounts {
        ServiceCounts {
            fastdds: self.fastdds.load(Ordering::Relaxed),
            cyclone: self.cyclone.load(Ordering::Relaxed),
            dropped: self.dropped.load(Ordering::Relaxed),
        }
    }
}

/// std_srvs/Trigger's request: no fields, which rosidl serialises as one
/// `uint8` (`structure_needs_at_least_one_member`); an empty payload is
/// taken too.
pub struct TriggerIn;

impl Body for TriggerIn {
    fn decode(bytes: &[u8], _: RepresentationIdentifier) -> Option<(Self, usize)> {
        Some((TriggerIn, bytes.len().min(1)))
    }
}

/// The servers, by the DDS names of the node `fqn` and its reset service.
pub struct Servers {
    get: RawServer,
    types: RawServer,
    set: RawServer,
    atomic: RawServer,
    list: RawServer,
    describe: RawServer,
    reset: RawServer,
}

impl Servers {
    /// `fqn`: the node's absolute name; `reset`: the resolved `~/reset`.
    pub fn new(dp: &DomainParticipant, fqn: &str, reset: &str) -> anyhow::Result<Servers> {
        let qos = QosPolicyBuilder::new().build();
        let sub = dp
            .create_subscriber(&qos)
            .map_err(|e| anyhow!("services subscriber: {e:?}"))?;
        let publ = dp
            .create_publisher(&qos)
            .map_err(|e| anyhow!("services publisher: {e:?}"))?;
        let s = |name: &str, ty: &str| {
            RawServer::new(
                dp,
                &sub,
                &publ,
                &format!("{fqn}/{name}"),
                ("rcl_interfaces", ty),
            )
        };
        Ok(Servers {
            get: s("get_parameters", "GetParameters")?,
            types: s("get_parameter_types", "GetParameterTypes")?,
            set: s("set_parameters", "SetParameters")?,
            atomic: s("set_parameters_atomically", "SetParametersAtomically")?,
            list: s("list_parameters", "ListParameters")?,
            describe: s("describe_parameters", "DescribeParameters")?,
            reset: RawServer::new(dp, &sub, &publ, reset, ("std_srvs", "Trigger"))?,
        })
    }
}

/// What the service thread works with besides its servers.
pub struct Wiring {
    pub gate: Arc<Mutex<ParamGate>>,
    /// The parameters in force, as the I/O loop reads them.
    pub current: Arc<Mutex<NodeParams>>,
    pub cmd_tx: mpsc::Sender<Command>,
    /// Lines for the I/O loop to log, with their level (it owns the node
    /// and rosout).
    pub log_tx: mpsc::Sender<(log::Level, String)>,
    pub events: RosPublisher<ParameterEvent>,
    pub fqn: String,
    pub stats: Arc<ServiceStats>,
}

/// Starts the service thread; it stops when `stop` is set.
pub fn spawn(
    servers: Servers,
    wiring: Wiring,
    stop: Arc<AtomicBool>,
) -> anyhow::Result<JoinHandle<()>> {
    let mut layer = Layer {
        s: servers,
        w: wiring,
        use_sim_time: false,
    };
    Ok(std::thread::Builder::new()
        .name("ros_services".into())
        .spawn(move || {
            while !stop.load(Ordering::SeqCst) {
                layer.pass();
                std::thread::sleep(Duration::from_millis(2));
            }
        })?)
}

struct Layer {
    s: Servers,
    w: Wiring,
    use_sim_time: bool,
}

fn now() -> Time {
    let d = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .unwrap_or_default();
    Time {
        sec: d.as_secs() as i32,
        nanosec: d.subsec_nanos(),
    }
}

/// Takes every waiting request of `srv`, answers each with `f` in its
/// form; counts forms and refusals.
fn serve<B: Body, R: Serialize>(
    srv: &mut RawServer,
    stats: &ServiceStats,
    mut f: impl FnMut(B) -> R,
) {
    while let Some(t) = srv.take::<B>() {
        match t {
            Taken::Request(id, req) => {
                match id.form() {
                    Form::FastDds => stats.fastdds.fetch_add(1, Ordering::Relaxed),
                    Form::Cyclone => stats.cyclone.fetch_add(1, Ordering::Relaxed),
                };
                let reply = f(req);
                if let Err(e) = srv.reply(&id, &reply) {
                    log::warn!("{e}");
                }
            }
            Taken::Refused(why) => {
                let n = stats.dropped.fetch_add(1, Ordering::Relaxed) + 1;
                log::warn!("{}: dropped {why} (dropped {n} so far)", srv.name);
            }
        }
    }
}

impl Layer {
    fn pass(&mut self) {
        let Layer { s, w, use_sim_time } = self;
        let stats = &*w.stats;
        {
            let mut gate = w.gate.lock().unwrap();
            let ps = ParamServices {
                gate: &mut gate,
                use_sim_time,
            };
            serve(&mut s.get, stats, |r: GetParametersRequest| ps.get(&r));
            serve(&mut s.types, stats, |r: GetParameterTypesRequest| {
                ps.types(&r)
            });
            serve(&mut s.list, stats, |r: ListParametersRequest| ps.list(&r));
            serve(&mut s.describe, stats, |r: DescribeParametersRequest| {
                ps.describe(&r)
            });
        }
        let mut accepted = Vec::new();
        {
            let mut gate = w.gate.lock().unwrap();
            let mut ps = ParamServices {
                gate: &mut gate,
                use_sim_time,
            };
            serve(&mut s.set, stats, |r: SetParametersRequest| {
                let (resp, acc) = ps.set(&r);
                accepted.extend(acc);
                resp
            });
            // the atomic request has the same layout as SetParameters'
            serve(&mut s.atomic, stats, |r: SetParametersRequest| {
                let (resp, acc) = ps.set_atomically(&r);
                accepted.extend(acc);
                resp
            });
        }
        for a in accepted {
            self.publish(a);
        }
        let (cmd_tx, log_tx, current) = (&self.w.cmd_tx, &self.w.log_tx, &self.w.current);
        serve(&mut self.s.reset, &self.w.stats, |_: TriggerIn| {
            let scene = current.lock().unwrap().scene.clone();
            let _ = cmd_tx.send(Command::Reset);
            let _ = log_tx.send((
                log::Level::Warn,
                format!("reset requested: restarting scene `{scene}`"),
            ));
            TriggerResponse {
                success: true,
                message: format!("scene `{scene}` restarted"),
            }
        });
    }

    /// An accepted change: to the simulation, /parameter_events, the log.
    fn publish(&self, a: Accepted) {
        if let Some(next) = a.params {
            *self.w.current.lock().unwrap() = next.clone();
            let _ = self.w.cmd_tx.send(Command::Params(Box::new(next)));
        }
        for p in &a.changed {
            let _ = self.w.log_tx.send((
                log::Level::Info,
                format!(
                    "parameter {} set to {:?}",
                    p.name,
                    params::from_msg(&p.value)
                ),
            ));
        }
        let ev = ParameterEvent {
            stamp: now(),
            node: self.w.fqn.clone(),
            new_parameters: vec![],
            changed_parameters: a.changed,
            deleted_parameters: vec![],
        };
        if let Err(e) = self.w.events.publish(ev) {
            log::warn!("/parameter_events: {e:?}");
        }
    }
}
