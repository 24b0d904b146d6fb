//! The node's parameters: declarations (type, default, units, meaning),
//! validation by type and range with a reason, read-only refusals, and the
//! mapping onto the solver and adaptation parameters. Pure: no DDS.

use crate::adapt::{AdaptParams, ControllerKind, Ramp, Selection};
use crate::compensation::CompensationMode;
use crate::params::SolverParams;
use crate::Scene;
use ros2_client::ParameterValue;

/// Extra float32 fields the cloud may carry after x, y, z.
pub const CLOUD_FIELD_NAMES: [&str; 2] = ["speed", "density"];

/// Default dead-man timeout [s]: 50 pose periods of a 100 Hz teleop
/// stream, long enough that a few late or lost samples do not trigger it.
pub const DEFAULT_POSE_TIMEOUT: f64 = 0.5;

/// One row of the parameter table (docs/node.md lists the same).
#[derive(Debug, Clone, Copy)]
pub struct ParamInfo {
    pub name: &'static str,
    pub ty: &'static str,
    pub units: &'static str,
    pub meaning: &'static str,
    /// Why it cannot change at run time, if it cannot.
    pub read_only: Option<&'static str>,
}

const fn p(
    name: &'static str,
    ty: &'static str,
    units: &'static str,
    meaning: &'static str,
) -> ParamInfo {
    ParamInfo {
        name,
        ty,
        units,
        meaning,
        read_only: None,
    }
}

const fn ro(
    name: &'static str,
    ty: &'static str,
    units: &'static str,
    meaning: &'static str,
    why: &'static str,
) -> ParamInfo {
    ParamInfo {
        name,
        ty,
        units,
        meaning,
        read_only: Some(why),
    }
}

/// Every parameter the node declares (besides ros2-client's `use_sim_time`).
pub const PARAMS: &[ParamInfo] = &[
    ro(
        "scene",
        "string",
        "-",
        "built-in scene name or YAML file",
        "the scene is loaded at start-up; restart the node with --scene or -p scene:=...",
    ),
    p(
        "adaptive",
        "bool",
        "-",
        "let the controller change the particle count",
    ),
    p(
        "transition_time",
        "double",
        "s",
        "transition time T_b of a count change",
    ),
    p(
        "mass_compensation",
        "string",
        "-",
        "mass-change compensation: off, paper, paper_all, paper_viscous, kernel",
    ),
    p(
        "ramp",
        "string",
        "-",
        "shape of the transition ramp: linear, smoothstep, smootherstep",
    ),
    p(
        "selection",
        "string",
        "-",
        "which particles vanish when the count falls: random, even",
    ),
    p(
        "min_particles",
        "integer",
        "particles",
        "smallest count the controller may choose",
    ),
    p(
        "max_particles",
        "integer",
        "particles",
        "largest count; 0 = the scene's initial count",
    ),
    p(
        "target_particles",
        "integer",
        "particles",
        "count requested when adaptive is false; 0 = keep the current count",
    ),
    p(
        "budget",
        "double",
        "-",
        "fraction of dt the compute time per step may use",
    ),
    p(
        "decision_period",
        "double",
        "s",
        "wall time between controller decisions",
    ),
    p(
        "filter_time",
        "double",
        "s",
        "time constant of the filter on the measured compute time",
    ),
    p(
        "hysteresis",
        "double",
        "-",
        "dead band: no change while |n_new/n - 1| is below this",
    ),
    p(
        "max_change",
        "double",
        "-",
        "largest relative change of the count per transition",
    ),
    p(
        "controller",
        "string",
        "-",
        "which controller picks the count: model (cost model, default) or paper (eq 6)",
    ),
    p(
        "dwell",
        "double",
        "s",
        "wall time after a transition before the model controller decides again",
    ),
    ro(
        "calibrate",
        "bool",
        "-",
        "with adaptive: time the scene at start-up and build the fluid at the count the budget holds",
        "the calibration runs once at start-up; restart the node with -p calibrate:=...",
    ),
    p("dt", "double", "s", "time step"),
    p(
        "stiffness",
        "double",
        "Pa",
        "stiffness beta of the Tait equation of state",
    ),
    p(
        "exponent",
        "double",
        "-",
        "exponent gamma of the Tait equation of state",
    ),
    p("rest_density", "double", "kg/m^3", "rest density rho0"),
    p(
        "viscosity",
        "double",
        "-",
        "viscosity coefficient (alpha, or epsilon for xsph)",
    ),
    ro(
        "h_factor",
        "double",
        "-",
        "kernel support radius in particle spacings",
        "it fixes the scene's resolution; set it in the scene file",
    ),
    p("gravity", "double[3]", "m/s^2", "gravity vector"),
    p(
        "threads",
        "integer",
        "-",
        "solver worker threads; 0 = all cores",
    ),
    p(
        "tick_rate",
        "double",
        "Hz",
        "simulation thread ticks per second of wall time",
    ),
    p(
        "max_lag",
        "double",
        "s",
        "largest simulated-time debt kept; beyond it time is dropped",
    ),
    p(
        "publish_rate",
        "double",
        "Hz",
        "rate of the cloud and the scalar topics",
    ),
    p(
        "frame_id",
        "string",
        "-",
        "frame of the cloud, the wrenches and the state",
    ),
    p(
        "cloud_fields",
        "string[]",
        "-",
        "extra float32 cloud fields after x,y,z: speed, density",
    ),
    ro(
        "cloud_reliable",
        "bool",
        "-",
        "publish ~/particles reliable instead of best effort",
        "QoS is fixed when the publisher is created; set it at start-up",
    ),
    ro(
        "seed",
        "integer",
        "-",
        "seed of every random choice",
        "it seeds the run at start-up; set it with -p seed:=N or in the scene",
    ),
    p(
        "pose_margin",
        "double",
        "m",
        "tool poses farther than this outside the container are dropped",
    ),
    p(
        "pose_timeout",
        "double",
        "s",
        "dead-man: a tool with no accepted pose for this long holds still; 0 = never",
    ),
];

/// The info row of a parameter.
pub fn info(name: &str) -> Option<&'static ParamInfo> {
    PARAMS.iter().find(|p| p.name == name)
}

/// The node's parameter values plus the scene facts they are checked against.
#[derive(Debug, Clone, PartialEq)]
pub struct NodeParams {
    pub scene: String,
    pub adapt: AdaptParams,
    pub target_particles: usize,
    pub solver: SolverParams,
    pub gravity: [f64; 3],
    pub tick_rate: f64,
    pub max_lag: f64,
    pub publish_rate: f64,
    pub frame_id: String,
    pub cloud_fields: Vec<String>,
    pub cloud_reliable: bool,
    pub seed: u64,
    pub pose_margin: f64,
    /// Dead-man timeout [s]: a tool whose poses stop holds still; 0 = never.
    pub pose_timeout: f64,
    /// The scene's initial particle count.
    pub n0: usize,
    /// The scene's initial particle spacing [m].
    pub spacing: f64,
}

fn want_f64(name: &str, v: &ParameterValue, lenient: bool) -> Result<f64, String> {
    match v {
        ParameterValue::Double(x) => Ok(*x),
        ParameterValue::Integer(i) if lenient => Ok(*i as f64),
        _ => Err(format!("{name} must be a double, got {}", type_name(v))),
    }
}

fn want_int(name: &str, v: &ParameterValue) -> Result<i64, String> {
    match v {
        ParameterValue::Integer(i) => Ok(*i),
        _ => Err(format!("{name} must be an integer, got {}", type_name(v))),
    }
}

fn want_count(name: &str, v: &ParameterValue) -> Result<usize, String> {
    let i = want_int(name, v)?;
    if !(0..=100_000_000).contains(&i) {
        return Err(format!("{name} must be in [0, 100000000], got {i}"));
    }
    Ok(i as usize)
}

fn want_bool(name: &str, v: &ParameterValue) -> Result<bool, String> {
    match v {
        ParameterValue::Boolean(b) => Ok(*b),
        _ => Err(format!("{name} must be a bool, got {}", type_name(v))),
    }
}

fn want_string(name: &str, v: &ParameterValue) -> Result<String, String> {
    match v {
        ParameterValue::String(s) => Ok(s.clone()),
        _ => Err(format!("{name} must be a string, got {}", type_name(v))),
    }
}

/// Names of the ramp shapes, as the `ramp` parameter takes them.
pub const RAMP_NAMES: [&str; 3] = ["linear", "smoothstep", "smootherstep"];
/// Names of the selections, as the `selection` parameter takes them.
pub const SELECTION_NAMES: [&str; 2] = ["random", "even"];

pub fn ramp_name(r: Ramp) -> &'static str {
    r.name()
}

pub fn parse_ramp(s: &str) -> Option<Ramp> {
    Ramp::parse(s)
}

pub fn selection_name(s: Selection) -> &'static str {
    s.name()
}

pub fn parse_selection(s: &str) -> Option<Selection> {
    Selection::parse(s)
}

fn one_of<T>(name: &str, s: &str, parsed: Option<T>, all: &[&str]) -> Result<T, String> {
    parsed.ok_or_else(|| format!("{name} must be one of {}, got `{s}`", all.join(", ")))
}

fn type_name(v: &ParameterValue) -> &'static str {
    match v {
        ParameterValue::NotSet => "not set",
        ParameterValue::Boolean(_) => "a bool",
        ParameterValue::Integer(_) => "an integer",
        ParameterValue::Double(_) => "a double",
        ParameterValue::String(_) => "a string",
        ParameterValue::ByteArray(_) => "a byte array",
        ParameterValue::BooleanArray(_) => "a bool array",
        ParameterValue::IntegerArray(_) => "an integer array",
        ParameterValue::DoubleArray(_) => "a double array",
        ParameterValue::StringArray(_) => "a string array",
    }
}

fn in_range(name: &str, x: f64, lo: f64, hi: f64, units: &str) -> Result<(), String> {
    if !x.is_finite() || x < lo || x > hi {
        return Err(format!("{name} must be in [{lo}, {hi}] {units}, got {x}"));
    }
    Ok(())
}

impl NodeParams {
    /// Defaults: the scene's values, and the node's own defaults.
    pub fn from_scene(scene: &Scene, scene_arg: &str) -> NodeParams {
        NodeParams {
            scene: scene_arg.to_string(),
            adapt: scene.adaptation.clone(),
            target_particles: 0,
            solver: scene.solver.clone(),
            gravity: scene.gravity,
            tick_rate: 100.0,
            max_lag: 0.25,
            publish_rate: 30.0,
            frame_id: "world".into(),
            cloud_fields: vec![],
            cloud_reliable: false,
            seed: scene.seed,
            pose_margin: 0.5,
            pose_timeout: DEFAULT_POSE_TIMEOUT,
            n0: scene.particle_count(),
            spacing: scene.fluid.spacing,
        }
    }

    /// The parameter values to declare, in table order.
    pub fn values(&self) -> Vec<(&'static str, ParameterValue)> {
        use ParameterValue as V;
        let s = &self.solver;
        vec![
            ("scene", V::String(self.scene.clone())),
            ("adaptive", V::Boolean(self.adapt.enabled)),
            ("transition_time", V::Double(self.adapt.transition_time)),
            (
                "mass_compensation",
                V::String(self.adapt.compensation.name().into()),
            ),
            ("ramp", V::String(ramp_name(self.adapt.ramp).into())),
            (
                "selection",
                V::String(selection_name(self.adapt.selection).into()),
            ),
            ("min_particles", V::Integer(self.adapt.min_particles as i64)),
            ("max_particles", V::Integer(self.adapt.max_particles as i64)),
            ("target_particles", V::Integer(self.target_particles as i64)),
            ("budget", V::Double(self.adapt.budget)),
            ("decision_period", V::Double(self.adapt.decision_period)),
            ("filter_time", V::Double(self.adapt.filter_time)),
            ("hysteresis", V::Double(self.adapt.hysteresis)),
            ("max_change", V::Double(self.adapt.max_change)),
            ("controller", V::String(self.adapt.controller.name().into())),
            ("dwell", V::Double(self.adapt.dwell)),
            ("calibrate", V::Boolean(self.adapt.calibrate)),
            ("dt", V::Double(s.dt)),
            ("stiffness", V::Double(s.stiffness)),
            ("exponent", V::Double(s.exponent)),
            ("rest_density", V::Double(s.rest_density)),
            ("viscosity", V::Double(s.viscosity)),
            ("h_factor", V::Double(s.h_factor)),
            ("gravity", V::DoubleArray(self.gravity.to_vec())),
            ("threads", V::Integer(s.threads as i64)),
            ("tick_rate", V::Double(self.tick_rate)),
            ("max_lag", V::Double(self.max_lag)),
            ("publish_rate", V::Double(self.publish_rate)),
            ("frame_id", V::String(self.frame_id.clone())),
            ("cloud_fields", V::StringArray(self.cloud_fields.clone())),
            ("cloud_reliable", V::Boolean(self.cloud_reliable)),
            ("seed", V::Integer(self.seed as i64)),
            ("pose_margin", V::Double(self.pose_margin)),
            ("pose_timeout", V::Double(self.pose_timeout)),
        ]
    }

    /// A run-time change (parameter service): strict types, read-only
    /// parameters refused. Returns the new parameter set; `self` is unchanged.
    pub fn with_change(&self, name: &str, value: &ParameterValue) -> Result<NodeParams, String> {
        let n = self.with_change_unchecked(name, value)?;
        n.validate()?;
        Ok(n)
    }

    /// A run-time change checked on its own (name, type, read-only, parse),
    /// without the range and cross-field checks of [`NodeParams::validate`].
    pub fn with_change_unchecked(
        &self,
        name: &str,
        value: &ParameterValue,
    ) -> Result<NodeParams, String> {
        if let Some(why) = info(name).and_then(|i| i.read_only) {
            return Err(format!("{name} is read-only at run time: {why}"));
        }
        self.parse_value(name, value, false)
    }

    /// A start-up override (`-p`, params file): read-only parameters allowed,
    /// integers accepted for doubles.
    pub fn with_override(&self, name: &str, value: &ParameterValue) -> Result<NodeParams, String> {
        let n = self.parse_value(name, value, true)?;
        n.validate()?;
        Ok(n)
    }

    fn parse_value(
        &self,
        name: &str,
        v: &ParameterValue,
        lenient: bool,
    ) -> Result<NodeParams, String> {
        let mut n = self.clone();
        let f = |v: &ParameterValue| want_f64(name, v, lenient);
        match name {
            "scene" => n.scene = want_string(name, v)?,
            "adaptive" => n.adapt.enabled = want_bool(name, v)?,
            "transition_time" => n.adapt.transition_time = f(v)?,
            "mass_compensation" => {
                let s = want_string(name, v)?;
                let all: Vec<&str> = CompensationMode::ALL.iter().map(|m| m.name()).collect();
                n.adapt.compensation = one_of(name, &s, CompensationMode::parse(&s), &all)?;
            }
            "ramp" => {
                let s = want_string(name, v)?;
                n.adapt.ramp = one_of(name, &s, parse_ramp(&s), &RAMP_NAMES)?;
            }
            "selection" => {
                let s = want_string(name, v)?;
                n.adapt.selection = one_of(name, &s, parse_selection(&s), &SELECTION_NAMES)?;
            }
            "min_particles" => n.adapt.min_particles = want_count(name, v)?,
            "max_particles" => n.adapt.max_particles = want_count(name, v)?,
            "target_particles" => n.target_particles = want_count(name, v)?,
            "budget" => n.adapt.budget = f(v)?,
            "decision_period" => n.adapt.decision_period = f(v)?,
            "filter_time" => n.adapt.filter_time = f(v)?,
            "hysteresis" => n.adapt.hysteresis = f(v)?,
            "max_change" => n.adapt.max_change = f(v)?,
            "controller" => {
                let s = want_string(name, v)?;
                let all: Vec<&str> = ControllerKind::ALL.iter().map(|c| c.name()).collect();
                n.adapt.controller = one_of(name, &s, ControllerKind::parse(&s), &all)?;
            }
            "dwell" => n.adapt.dwell = f(v)?,
            "calibrate" => n.adapt.calibrate = want_bool(name, v)?,
            "dt" => n.solver.dt = f(v)?,
            "stiffness" => n.solver.stiffness = f(v)?,
            "exponent" => n.solver.exponent = f(v)?,
            "rest_density" => n.solver.rest_density = f(v)?,
            "viscosity" => n.solver.viscosity = f(v)?,
            "h_factor" => n.solver.h_factor = f(v)?,
            "gravity" => {
                let g: Vec<f64> = match v {
                    ParameterValue::DoubleArray(a) => a.clone(),
                    ParameterValue::IntegerArray(a) if lenient => {
                        a.iter().map(|&i| i as f64).collect()
                    }
                    _ => {
                        return Err(format!(
                            "gravity must be a double array [gx, gy, gz], got {}",
                            type_name(v)
                        ))
                    }
                };
                if g.len() != 3 || !g.iter().all(|x| x.is_finite()) {
                    return Err(format!(
                        "gravity must be 3 finite numbers [gx, gy, gz] m/s^2, got {g:?}"
                    ));
                }
                n.gravity = [g[0], g[1], g[2]];
            }
            "threads" => {
                let t = want_int(name, v)?;
                if !(0..=1024).contains(&t) {
                    return Err(format!("threads must be in [0, 1024], got {t}"));
                }
                n.solver.threads = t as usize;
            }
            "tick_rate" => n.tick_rate = f(v)?,
            "max_lag" => n.max_lag = f(v)?,
            "publish_rate" => n.publish_rate = f(v)?,
            "frame_id" => n.frame_id = want_string(name, v)?,
            "cloud_fields" => match v {
                ParameterValue::StringArray(a) => n.cloud_fields = a.clone(),
                _ => {
                    return Err(format!(
                        "cloud_fields must be a string array, got {}",
                        type_name(v)
                    ))
                }
            },
            "cloud_reliable" => n.cloud_reliable = want_bool(name, v)?,
            "seed" => {
                let s = want_int(name, v)?;
                if s < 0 {
                    return Err(format!("seed must be >= 0, got {s}"));
                }
                n.seed = s as u64;
            }
            "pose_margin" => n.pose_margin = f(v)?,
            "pose_timeout" => n.pose_timeout = f(v)?,
            _ => return Err(format!("unknown parameter `{name}`")),
        }
        Ok(n)
    }

    /// Checks the whole set; the reason names the parameter.
    pub fn validate(&self) -> Result<(), String> {
        self.solver
            .validate()
            .map_err(|e| format!("{}: {}", e.field, e.reason))?;
        self.adapt
            .validate(self.n0)
            .map_err(|e| format!("{}: {}", e.field, e.reason))?;
        if self.target_particles != 0 {
            let (lo, hi) = (
                self.adapt.min_particles,
                self.adapt.max_particles_for(self.n0),
            );
            if self.target_particles < lo || self.target_particles > hi {
                return Err(format!(
                    "target_particles must be 0 or in [min_particles, max_particles] = [{lo}, {hi}], got {}",
                    self.target_particles
                ));
            }
        }
        in_range("tick_rate", self.tick_rate, 1.0, 2000.0, "Hz")?;
        in_range("max_lag", self.max_lag, 0.0, 10.0, "s")?;
        in_range("publish_rate", self.publish_rate, 0.1, 200.0, "Hz")?;
        in_range("pose_margin", self.pose_margin, 0.0, 1000.0, "m")?;
        in_range("pose_timeout", self.pose_timeout, 0.0, 3600.0, "s")?;
        in_range(
            "decision_period",
            self.adapt.decision_period,
            0.0,
            3600.0,
            "s",
        )?;
        in_range("filter_time", self.adapt.filter_time, 0.0, 3600.0, "s")?;
        in_range("dwell", self.adapt.dwell, 0.0, 3600.0, "s")?;
        if self.frame_id.is_empty() {
            return Err("frame_id must not be empty".into());
        }
        for f in &self.cloud_fields {
            if !CLOUD_FIELD_NAMES.contains(&f.as_str()) {
                return Err(format!(
                    "cloud_fields: unknown field `{f}`; known: {}",
                    CLOUD_FIELD_NAMES.join(", ")
                ));
            }
        }
        // CFL at rest for the scene's resolution: more sub-steps than allowed
        // would make every step fail.
        let h = self.solver.h_factor * self.spacing;
        let c = self.solver.sound_speed(self.solver.stiffness);
        let needed = (self.solver.dt * c / h / self.solver.cfl_max).ceil();
        if needed > self.solver.max_substeps as f64 {
            return Err(format!(
                "dt = {} s with stiffness {} Pa needs {needed} CFL sub-steps per step, more than max_substeps = {}; lower dt or stiffness",
                self.solver.dt, self.solver.stiffness, self.solver.max_substeps
            ));
        }
        Ok(())
    }
}

/// Longest pause between two validator calls of one atomic batch. ros2-client
/// validates a batch in one loop, so values staged longer ago belong to a
/// batch it refused by itself (a non-bool `use_sim_time`, which never
/// reaches the validator) and are discarded.
pub const BATCH_GAP: std::time::Duration = std::time::Duration::from_millis(100);

/// The node's parameter validator and set action as one state machine, so
/// that every set is all-or-nothing, including atomic sets.
///
/// ros2-client 0.12.1 (with `allow_undeclared_parameters(true)`, so that
/// every name except `use_sim_time` reaches us) calls, for
/// `set_parameters`, per parameter `validate(p)` then `apply(p)`; for
/// `set_parameters_atomically` `validate(p1) .. validate(pn)` and then
/// `apply(p1) .. apply(pn)`, stopping at the first error. The validator
/// checks each value on its own (name, type, read-only, parse) and stages it
/// on top of the values staged before it. The first apply of a batch checks
/// the whole staged set (ranges and cross-field checks) and commits it at
/// once; the applies after it only acknowledge. An error discards the
/// staged values, so nothing of a failed batch is applied.
#[derive(Debug, Clone)]
pub struct ParamGate {
    current: NodeParams,
    staged: NodeParams,
    /// Names validated and staged, not yet committed.
    pending: std::collections::VecDeque<String>,
    last_validate: Option<std::time::Instant>,
    /// Names committed with an earlier member of their batch, still to be
    /// acknowledged by their apply.
    committed: std::collections::VecDeque<String>,
    /// Sets refused since start (by the validator or at commit).
    pub rejected: u64,
}

impl ParamGate {
    pub fn new(p: NodeParams) -> ParamGate {
        ParamGate {
            current: p.clone(),
            staged: p,
            pending: Default::default(),
            last_validate: None,
            committed: Default::default(),
            rejected: 0,
        }
    }

    /// The committed parameter set.
    pub fn current(&self) -> &NodeParams {
        &self.current
    }

    fn discard(&mut self) {
        self.pending.clear();
        self.committed.clear();
        self.staged = self.current.clone();
    }

    /// The validator: checks `value` on its own and stages it.
    pub fn validate(&mut self, name: &str, value: &ParameterValue) -> Result<(), String> {
        let now = std::time::Instant::now();
        if self
            .last_validate
            .is_some_and(|t| now.duration_since(t) > BATCH_GAP)
            || !self.committed.is_empty()
        {
            self.discard();
        }
        self.last_validate = Some(now);
        match self.staged.with_change_unchecked(name, value) {
            Ok(n) => {
                self.staged = n;
                self.pending.push_back(name.to_string());
                Ok(())
            }
            Err(e) => {
                self.discard();
                self.rejected += 1;
                Err(e)
            }
        }
    }

    /// The set action. Returns the newly committed set when this apply
    /// committed a batch (None when it acknowledged one committed before).
    pub fn apply(
        &mut self,
        name: &str,
        value: &ParameterValue,
    ) -> Result<Option<NodeParams>, String> {
        if self.committed.front().map(String::as_str) == Some(name) {
            self.committed.pop_front();
            return Ok(None);
        }
        let staged_here = self.pending.front().map(String::as_str) == Some(name);
        let result = if staged_here {
            self.staged.validate().map(|_| self.staged.clone())
        } else {
            // not staged through `validate` (a local set, or staging
            // discarded after a pause): checked alone
            self.current.with_change(name, value)
        };
        match result {
            Ok(n) => {
                if staged_here {
                    self.pending.pop_front();
                    self.committed = std::mem::take(&mut self.pending);
                } else {
                    self.pending.clear();
                    self.committed.clear();
                }
                self.current = n.clone();
                self.staged = n.clone();
                Ok(Some(n))
            }
            Err(e) => {
                self.discard();
                self.rejected += 1;
                Err(e)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ParameterValue as V;

    fn defaults() -> NodeParams {
        NodeParams::from_scene(&Scene::default_scene(), "default")
    }

    #[test]
    fn defaults_are_valid_and_complete() {
        let d = defaults();
        d.validate().unwrap();
        let names: Vec<&str> = d.values().iter().map(|(n, _)| *n).collect();
        let table: Vec<&str> = PARAMS.iter().map(|p| p.name).collect();
        assert_eq!(names, table);
        for (name, value) in d.values() {
            // every default round-trips through the startup path
            assert_eq!(d.with_override(name, &value).unwrap(), d, "{name}");
        }
    }

    #[test]
    fn changes_are_validated_with_a_reason() {
        let d = defaults();
        let n = d.with_change("transition_time", &V::Double(0.5)).unwrap();
        assert_eq!(n.adapt.transition_time, 0.5);
        assert_eq!(d.adapt.transition_time, 2.0);
        let e = d
            .with_change("transition_time", &V::Double(-1.0))
            .unwrap_err();
        assert!(e.contains("transition_time"), "{e}");
        let e = d.with_change("stiffness", &V::Double(-5.0)).unwrap_err();
        assert!(e.contains("stiffness"), "{e}");
        let e = d.with_change("dt", &V::Integer(1)).unwrap_err();
        assert!(e.contains("double"), "{e}");
        let e = d.with_change("dt", &V::Double(0.05)).unwrap_err();
        assert!(e.contains("sub-steps"), "{e}");
        let e = d
            .with_change("mass_compensation", &V::String("magic".into()))
            .unwrap_err();
        assert!(e.contains("paper_viscous"), "{e}");
        let n = d
            .with_change("mass_compensation", &V::String("kernel".into()))
            .unwrap();
        assert_eq!(n.adapt.compensation, CompensationMode::Kernel);
        for m in CompensationMode::ALL {
            let n = d
                .with_change("mass_compensation", &V::String(m.name().into()))
                .unwrap();
            assert_eq!(n.adapt.compensation, m);
        }
        for r in RAMP_NAMES {
            let n = d.with_change("ramp", &V::String(r.into())).unwrap();
            assert_eq!(ramp_name(n.adapt.ramp), r);
        }
        for x in SELECTION_NAMES {
            let n = d.with_change("selection", &V::String(x.into())).unwrap();
            assert_eq!(selection_name(n.adapt.selection), x);
        }
        let e = d
            .with_change("ramp", &V::String("cubic".into()))
            .unwrap_err();
        assert!(e.contains("smootherstep"), "{e}");
        let e = d
            .with_change("selection", &V::String("worst".into()))
            .unwrap_err();
        assert!(e.contains("random, even"), "{e}");
        let e = d
            .with_change("mass_compensation", &V::Integer(1))
            .unwrap_err();
        assert!(e.contains("string"), "{e}");
        let e = d
            .with_change("gravity", &V::DoubleArray(vec![0.0, 1.0]))
            .unwrap_err();
        assert!(e.contains("gravity"), "{e}");
        let e = d
            .with_change("cloud_fields", &V::StringArray(vec!["colour".into()]))
            .unwrap_err();
        assert!(e.contains("colour"), "{e}");
        let e = d
            .with_change("min_particles", &V::Integer(1_000_000))
            .unwrap_err();
        assert!(e.contains("max_particles"), "{e}");
        let e = d
            .with_change("target_particles", &V::Integer(10))
            .unwrap_err();
        assert!(e.contains("target_particles"), "{e}");
        let e = d.with_change("publish_rate", &V::Double(0.0)).unwrap_err();
        assert!(e.contains("publish_rate"), "{e}");
    }

    /// The controller's finer knobs and the dead-man timeout: accepted in
    /// range, refused outside it with the parameter's name, old value kept.
    #[test]
    fn controller_knobs_and_pose_timeout_are_validated() {
        let d = defaults();
        let ok = [
            ("decision_period", 0.25),
            ("filter_time", 0.1),
            ("hysteresis", 0.05),
            ("max_change", 0.75),
            ("pose_timeout", 0.0),
            ("pose_timeout", 2.0),
        ];
        for (name, x) in ok {
            let n = d.with_change(name, &V::Double(x)).unwrap();
            let got = n.values().into_iter().find(|(k, _)| *k == name).unwrap().1;
            assert_eq!(got, V::Double(x), "{name}");
        }
        let bad = [
            ("decision_period", -1.0),
            ("decision_period", f64::NAN),
            ("decision_period", 4000.0),
            ("filter_time", -0.1),
            ("hysteresis", 1.0),
            ("max_change", 0.0),
            ("max_change", 0.95),
            ("pose_timeout", -0.5),
            ("pose_timeout", f64::INFINITY),
            ("pose_timeout", 4000.0),
        ];
        for (name, x) in bad {
            let e = d.with_change(name, &V::Double(x)).unwrap_err();
            assert!(e.contains(name), "{name} = {x}: {e}");
        }
        assert!(d
            .with_change("pose_timeout", &V::Integer(1))
            .unwrap_err()
            .contains("double"));
        assert_eq!(d.pose_timeout, DEFAULT_POSE_TIMEOUT);
        assert_eq!(d.adapt.decision_period, 1.0);
    }

    #[test]
    fn read_only_at_run_time_but_not_at_start_up() {
        let d = defaults();
        for name in ["scene", "h_factor", "seed", "cloud_reliable"] {
            let v = d.values().into_iter().find(|(n, _)| *n == name).unwrap().1;
            let e = d.with_change(name, &v).unwrap_err();
            assert!(e.contains("read-only"), "{e}");
        }
        let n = d.with_override("seed", &V::Integer(9)).unwrap();
        assert_eq!(n.seed, 9);
        // lenient integer for a double at start-up only
        assert!(d
            .with_override("dt", &V::Integer(0))
            .unwrap_err()
            .contains("dt"));
        assert_eq!(
            d.with_override("publish_rate", &V::Integer(10))
                .unwrap()
                .publish_rate,
            10.0
        );
    }

    /// ros2-client 0.12.1's `set_parameters_atomically` with undeclared
    /// names allowed: validate every parameter, then apply every one, stop
    /// at the first error (parameters.rs, `ParameterStore::set_atomically`).
    fn store_set_atomically(g: &mut ParamGate, ps: &[(&str, V)]) -> Result<(), String> {
        for (n, v) in ps {
            g.validate(n, v)?;
        }
        for (n, v) in ps {
            g.apply(n, v)?;
        }
        Ok(())
    }

    /// `set_parameters`: each parameter validated then applied on its own.
    fn store_set(g: &mut ParamGate, n: &str, v: &V) -> Result<(), String> {
        g.validate(n, v)?;
        g.apply(n, v).map(|_| ())
    }

    /// Regression: an atomic set whose values each pass but which together
    /// fail a cross-field check (min_particles above max_particles) used to
    /// be applied in part (min_particles stayed 3000).
    #[test]
    fn atomic_set_failing_cross_field_check_applies_nothing() {
        let d = defaults();
        assert_eq!((d.adapt.min_particles, d.n0), (500, 4000));
        let mut g = ParamGate::new(d.clone());
        let e = store_set_atomically(
            &mut g,
            &[
                ("min_particles", V::Integer(3000)),
                ("max_particles", V::Integer(2000)),
            ],
        )
        .unwrap_err();
        assert!(
            e.contains("min_particles") || e.contains("max_particles"),
            "{e}"
        );
        assert_eq!(*g.current(), d, "nothing applied");
        assert_eq!(g.rejected, 1);
        // a bad value after good ones: nothing applied either
        let e = store_set_atomically(
            &mut g,
            &[("transition_time", V::Double(0.5)), ("dt", V::Integer(1))],
        )
        .unwrap_err();
        assert!(e.contains("dt must be a double"), "{e}");
        assert_eq!(*g.current(), d);
        // unknown and read-only names are refused with a reason
        for (n, v, why) in [
            ("no_such", V::Double(1.0), "unknown parameter"),
            ("seed", V::Integer(3), "read-only"),
        ] {
            let e =
                store_set_atomically(&mut g, &[("budget", V::Double(0.5)), (n, v)]).unwrap_err();
            assert!(e.contains(why), "{e}");
            assert_eq!(*g.current(), d);
        }
        // the staged values of refused batches do not leak into later sets
        store_set(&mut g, "viscosity", &V::Double(0.03)).unwrap();
        assert_eq!(g.current().solver.viscosity, 0.03);
        assert_eq!(g.current().adapt.transition_time, d.adapt.transition_time);
        assert_eq!(g.current().adapt.budget, d.adapt.budget);
        assert_eq!(g.current().adapt.min_particles, 500);
    }

    /// Atomic sets are checked as a whole: the order of the members does
    /// not matter, and a valid set is applied in full, in one commit.
    #[test]
    fn atomic_set_is_checked_as_a_whole() {
        let d = defaults();
        let mut g = ParamGate::new(d.clone());
        // max_particles 400 alone is below min_particles 500; together valid
        let ps = [
            ("max_particles", V::Integer(400)),
            ("min_particles", V::Integer(100)),
            ("adaptive", V::Boolean(false)),
            ("target_particles", V::Integer(300)),
        ];
        g.validate(ps[0].0, &ps[0].1).unwrap();
        g.validate(ps[1].0, &ps[1].1).unwrap();
        g.validate(ps[2].0, &ps[2].1).unwrap();
        g.validate(ps[3].0, &ps[3].1).unwrap();
        let n = g.apply(ps[0].0, &ps[0].1).unwrap().expect("one commit");
        assert_eq!(
            (
                n.adapt.max_particles,
                n.adapt.min_particles,
                n.target_particles
            ),
            (400, 100, 300)
        );
        for (name, v) in &ps[1..] {
            assert_eq!(g.apply(name, v).unwrap(), None, "acknowledged only");
        }
        assert_eq!(g.current(), &n);
        assert_eq!(g.rejected, 0);
        // plain sets: each alone, a bad one refused, the others applied
        assert!(store_set(&mut g, "stiffness", &V::Double(-1.0)).is_err());
        assert!(store_set(&mut g, "exponent", &V::Double(3.0)).is_ok());
        assert!(store_set(&mut g, "min_particles", &V::Integer(500)).is_err());
        assert_eq!(g.current().solver.stiffness, d.solver.stiffness);
        assert_eq!(g.current().solver.exponent, 3.0);
        assert_eq!(g.current().adapt.min_particles, 100);
        assert_eq!(g.rejected, 2);
    }

    /// Staged values of a batch ros2-client refused on its own (no apply
    /// follows) are dropped after BATCH_GAP; a batch interrupted by a pause
    /// longer than BATCH_GAP falls back to checking each member alone.
    #[test]
    fn staging_is_discarded_after_a_pause() {
        let d = defaults();
        let mut g = ParamGate::new(d.clone());
        let pause = || std::thread::sleep(BATCH_GAP + std::time::Duration::from_millis(50));
        g.validate("budget", &V::Double(0.5)).unwrap(); // then refused by ros2-client
        pause();
        store_set(&mut g, "viscosity", &V::Double(0.03)).unwrap();
        assert_eq!(
            g.current().adapt.budget,
            d.adapt.budget,
            "refused value not applied"
        );
        assert_eq!(g.current().solver.viscosity, 0.03);
        // an atomic batch paused in the middle: members checked one by one
        g.validate("exponent", &V::Double(3.0)).unwrap();
        pause();
        g.validate("rest_density", &V::Double(900.0)).unwrap();
        assert!(g.apply("exponent", &V::Double(3.0)).unwrap().is_some());
        assert!(g
            .apply("rest_density", &V::Double(900.0))
            .unwrap()
            .is_some());
        assert_eq!(
            (g.current().solver.exponent, g.current().solver.rest_density),
            (3.0, 900.0)
        );
        g.current().validate().unwrap();
    }
}
