//! The node's parameters, each declared once in [`PARAMS`]: name, type,
//! units, where the default comes from, range or choices, read-only flag,
//! meaning, and how it is read from and written to [`NodeParams`]. The
//! descriptor list, [`NodeParams::values`], the set path (with type and
//! range checks, read-only refusals), the shipped config/adaptive_sph.yaml
//! and the README's parameter table ([`render`]) all come from that table.
//!
//! Pure: no DDS. Values are [`ParamValue`]; the conversion to and from
//! ros2-client's `ParameterValue` is in the `dds` submodule alone.

use crate::adapt::{AdaptParams, ControllerKind, Ramp, Selection};
use crate::compensation::CompensationMode;
use crate::params::SolverParams;
use crate::Scene;
use serde_yaml::Value;

pub mod render;

/// Extra float32 fields the cloud may carry after x, y, z.
pub const CLOUD_FIELD_NAMES: [&str; 2] = ["speed", "density"];

/// Default dead-man timeout [s]: 50 pose periods of a 100 Hz teleop
/// stream, long enough that a few late or lost samples do not trigger it.
pub const DEFAULT_POSE_TIMEOUT: f64 = 0.5;

/// Default low-pass time constant of the filtered wrench [s]: five 1-ms
/// steps, which averages the step-to-step pressure noise of the fluid and
/// adds about 5 ms of delay (README, "Haptics").
pub const DEFAULT_WRENCH_FILTER_TAU: f64 = 0.005;

/// Largest particle count a count parameter takes: far above what fits in
/// memory, and it keeps the conversion from i64 to usize exact.
const MAX_COUNT: i64 = 100_000_000;

/// A parameter value as rcl_interfaces/ParameterValue has it, without DDS.
/// The variant names are ros2-client's, so code reads the same for both.
#[derive(Debug, Clone, PartialEq)]
pub enum ParamValue {
    NotSet,
    Boolean(bool),
    Integer(i64),
    Double(f64),
    String(String),
    ByteArray(Vec<u8>),
    BooleanArray(Vec<bool>),
    IntegerArray(Vec<i64>),
    DoubleArray(Vec<f64>),
    StringArray(Vec<String>),
}

impl ParamValue {
    /// The type as error messages name it ("a double", "not set").
    pub fn type_name(&self) -> &'static str {
        match self {
            ParamValue::NotSet => "not set",
            ParamValue::Boolean(_) => "a bool",
            ParamValue::Integer(_) => "an integer",
            ParamValue::Double(_) => "a double",
            ParamValue::String(_) => "a string",
            ParamValue::ByteArray(_) => "a byte array",
            ParamValue::BooleanArray(_) => "a bool array",
            ParamValue::IntegerArray(_) => "an integer array",
            ParamValue::DoubleArray(_) => "a double array",
            ParamValue::StringArray(_) => "a string array",
        }
    }
}

/// What the set path takes: a [`ParamValue`], or ros2-client's value (the
/// impl is in `dds`), so that the node hands over what ros2-client gives it
/// and the pure callers need not name ros2-client.
pub trait ToParamValue {
    fn to_param_value(&self) -> ParamValue;
}

impl ToParamValue for ParamValue {
    fn to_param_value(&self) -> ParamValue {
        self.clone()
    }
}

/// Where a parameter's default comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// The loaded scene (its `solver`, `adaptation`, `gravity`, `seed`).
    Scene,
    /// The node's own default, set in [`NodeParams::from_scene`].
    Node,
}

/// An interval of finite doubles; an open end excludes its bound, an
/// infinite upper bound means "no upper bound".
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    lo: f64,
    lo_open: bool,
    hi: f64,
    hi_open: bool,
}

impl Range {
    /// [lo, hi]
    const fn closed(lo: f64, hi: f64) -> Range {
        Range {
            lo,
            lo_open: false,
            hi,
            hi_open: false,
        }
    }
    /// (lo, hi]
    const fn left_open(lo: f64, hi: f64) -> Range {
        Range {
            lo_open: true,
            ..Range::closed(lo, hi)
        }
    }
    /// [lo, hi)
    const fn right_open(lo: f64, hi: f64) -> Range {
        Range {
            hi_open: true,
            ..Range::closed(lo, hi)
        }
    }
    /// > lo
    const fn above(lo: f64) -> Range {
        Range::left_open(lo, f64::INFINITY)
    }
    /// >= lo
    const fn at_least(lo: f64) -> Range {
        Range::closed(lo, f64::INFINITY)
    }

    pub fn contains(&self, x: f64) -> bool {
        let above_lo = if self.lo_open {
            x > self.lo
        } else {
            x >= self.lo
        };
        let below_hi = if self.hi_open {
            x < self.hi
        } else {
            x <= self.hi
        };
        x.is_finite() && above_lo && below_hi
    }

    /// `[0, 1)`, `(0, 0.1]`, `> 0`, `>= 0`.
    pub fn text(&self) -> String {
        if self.hi.is_infinite() {
            let op = if self.lo_open { ">" } else { ">=" };
            return format!("{op} {}", self.lo);
        }
        let l = if self.lo_open { '(' } else { '[' };
        let r = if self.hi_open { ')' } else { ']' };
        format!("{l}{}, {}{r}", self.lo, self.hi)
    }

    /// The lower bound (excluded when [`Range::lo_open`]).
    pub fn lo(&self) -> f64 {
        self.lo
    }
    /// The upper bound (excluded when [`Range::hi_open`]); infinite when
    /// there is none.
    pub fn hi(&self) -> f64 {
        self.hi
    }
    pub fn lo_open(&self) -> bool {
        self.lo_open
    }
    pub fn hi_open(&self) -> bool {
        self.hi_open
    }

    /// As it follows "must be" in an error message.
    fn phrase(&self) -> String {
        if self.hi.is_infinite() {
            self.text()
        } else {
            format!("in {}", self.text())
        }
    }
}

/// The type of a parameter together with how it is read from and written
/// to [`NodeParams`] and what values it takes. The setters get values of
/// the right type, already checked against `lo..=hi`, `choices` and the
/// shape of a vector; doubles, texts and names are checked on the whole
/// set by [`NodeParams::validate`] (so that scene values are checked too).
#[derive(Debug, Clone, Copy)]
enum Access {
    Bool {
        get: fn(&NodeParams) -> bool,
        set: fn(&mut NodeParams, bool),
    },
    /// Checked when set: the fields are unsigned.
    Integer {
        lo: i64,
        hi: i64,
        get: fn(&NodeParams) -> i64,
        set: fn(&mut NodeParams, i64),
    },
    Double {
        range: Range,
        get: fn(&NodeParams) -> f64,
        set: fn(&mut NodeParams, f64),
    },
    Text {
        non_empty: bool,
        get: fn(&NodeParams) -> String,
        set: fn(&mut NodeParams, String),
    },
    /// One of `choices()`; `set` returns None for a name it does not know.
    Choice {
        choices: fn() -> Vec<&'static str>,
        get: fn(&NodeParams) -> &'static str,
        set: fn(&mut NodeParams, &str) -> Option<()>,
    },
    /// Three finite doubles; `labels` names them in messages.
    Vector3 {
        labels: &'static str,
        get: fn(&NodeParams) -> [f64; 3],
        set: fn(&mut NodeParams, [f64; 3]),
    },
    /// A list, each entry one of `allowed`.
    Names {
        allowed: &'static [&'static str],
        get: fn(&NodeParams) -> Vec<String>,
        set: fn(&mut NodeParams, Vec<String>),
    },
}

/// The numeric bounds of a parameter, for its descriptor.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Bounds {
    None,
    /// `lo..=hi`; `hi` is `i64::MAX` when there is no upper bound.
    Integer {
        lo: i64,
        hi: i64,
    },
    Double(Range),
}

/// One parameter's declaration: a row of [`PARAMS`].
#[derive(Debug, Clone, Copy)]
pub struct ParamInfo {
    pub name: &'static str,
    /// `-` when dimensionless.
    pub units: &'static str,
    pub default: Source,
    /// One line: the descriptor's text and the YAML comment.
    pub meaning: &'static str,
    /// More for the README's table (Markdown), empty if nothing.
    pub note: &'static str,
    /// Why it cannot change at run time, if it cannot.
    pub read_only: Option<&'static str>,
    access: Access,
}

impl ParamInfo {
    const fn new(
        name: &'static str,
        units: &'static str,
        default: Source,
        meaning: &'static str,
        access: Access,
    ) -> ParamInfo {
        ParamInfo {
            name,
            units,
            default,
            meaning,
            note: "",
            read_only: None,
            access,
        }
    }

    /// Refused at run time with this reason; settable at start-up.
    const fn startup_only(self, why: &'static str) -> ParamInfo {
        ParamInfo {
            read_only: Some(why),
            ..self
        }
    }

    const fn note(self, note: &'static str) -> ParamInfo {
        ParamInfo { note, ..self }
    }

    /// The ROS type name: bool, integer, double, string, double[3], string[].
    pub fn ty(&self) -> &'static str {
        match self.access {
            Access::Bool { .. } => "bool",
            Access::Integer { .. } => "integer",
            Access::Double { .. } => "double",
            Access::Text { .. } | Access::Choice { .. } => "string",
            Access::Vector3 { .. } => "double[3]",
            Access::Names { .. } => "string[]",
        }
    }

    /// The numeric bounds the declaration puts on a value.
    pub fn bounds(&self) -> Bounds {
        match self.access {
            Access::Integer { lo, hi, .. } => Bounds::Integer { lo, hi },
            Access::Double { range, .. } => Bounds::Double(range),
            _ => Bounds::None,
        }
    }

    /// The descriptor's text: what it means, with its units.
    pub fn description(&self) -> String {
        match self.units {
            "-" => self.meaning.to_string(),
            u => format!("{} [{u}]", self.meaning),
        }
    }

    /// Every rule on its values in words, as the descriptor's
    /// `additional_constraints` has them: the range (exact, with open
    /// ends), choices, shape, and why it is read-only at run time.
    pub fn constraints(&self) -> String {
        let mut parts = Vec::new();
        match self.access {
            Access::Integer { lo, hi, .. } if hi == i64::MAX => parts.push(format!(">= {lo}")),
            Access::Integer { lo, hi, .. } => parts.push(format!("in [{lo}, {hi}]")),
            Access::Double { range, .. } => parts.push(range.phrase()),
            Access::Text {
                non_empty: true, ..
            } => parts.push("not empty".into()),
            Access::Choice { choices, .. } => {
                parts.push(format!("one of {}", choices().join(", ")))
            }
            Access::Vector3 { labels, .. } => parts.push(format!("3 finite numbers {labels}")),
            Access::Names { allowed, .. } => {
                parts.push(format!("each one of {}", allowed.join(", ")))
            }
            _ => {}
        }
        if let Some(why) = self.read_only {
            parts.push(format!("read-only at run time: {why}"));
        }
        parts.join("; ")
    }

    /// The value in `p`.
    pub fn get(&self, p: &NodeParams) -> ParamValue {
        use ParamValue as V;
        match self.access {
            Access::Bool { get, .. } => V::Boolean(get(p)),
            Access::Integer { get, .. } => V::Integer(get(p)),
            Access::Double { get, .. } => V::Double(get(p)),
            Access::Text { get, .. } => V::String(get(p)),
            Access::Choice { get, .. } => V::String(get(p).into()),
            Access::Vector3 { get, .. } => V::DoubleArray(get(p).to_vec()),
            Access::Names { get, .. } => V::StringArray(get(p)),
        }
    }

    /// Writes `v` into `p` after the checks of the value on its own (type,
    /// integer range, choice, vector shape). `lenient` (start-up) takes
    /// integers for doubles.
    fn assign(&self, p: &mut NodeParams, v: &ParamValue, lenient: bool) -> Result<(), String> {
        use ParamValue as V;
        let name = self.name;
        let wrong = |want: &str| Err(format!("{name} must be {want}, got {}", v.type_name()));
        match (self.access, v) {
            (Access::Bool { set, .. }, V::Boolean(b)) => set(p, *b),
            (Access::Bool { .. }, _) => return wrong("a bool"),
            (Access::Integer { lo, hi, set, .. }, V::Integer(i)) => {
                if !(lo..=hi).contains(i) {
                    let range = if hi == i64::MAX {
                        format!(">= {lo}")
                    } else {
                        format!("in [{lo}, {hi}]")
                    };
                    return Err(format!("{name} must be {range}, got {i}"));
                }
                set(p, *i)
            }
            (Access::Integer { .. }, _) => return wrong("an integer"),
            (Access::Double { set, .. }, V::Double(x)) => set(p, *x),
            (Access::Double { set, .. }, V::Integer(i)) if lenient => set(p, *i as f64),
            (Access::Double { .. }, _) => return wrong("a double"),
            (Access::Text { set, .. }, V::String(s)) => set(p, s.clone()),
            (Access::Choice { choices, set, .. }, V::String(s)) => {
                if set(p, s).is_none() {
                    let all = choices().join(", ");
                    return Err(format!("{name} must be one of {all}, got `{s}`"));
                }
            }
            (Access::Text { .. } | Access::Choice { .. }, _) => return wrong("a string"),
            (Access::Vector3 { labels, set, .. }, _) => {
                let g: Vec<f64> = match v {
                    V::DoubleArray(a) => a.clone(),
                    V::IntegerArray(a) if lenient => a.iter().map(|&i| i as f64).collect(),
                    _ => return wrong(&format!("a double array {labels}")),
                };
                match g[..] {
                    [x, y, z] if g.iter().all(|c| c.is_finite()) => set(p, [x, y, z]),
                    _ => {
                        let units = self.units;
                        return Err(format!(
                            "{name} must be 3 finite numbers {labels} {units}, got {g:?}"
                        ));
                    }
                }
            }
            (Access::Names { set, .. }, V::StringArray(a)) => set(p, a.clone()),
            (Access::Names { .. }, _) => return wrong("a string array"),
        }
        Ok(())
    }

    /// The checks on the value in a whole set: double ranges, texts that
    /// must not be empty, names that must be known.
    fn check(&self, p: &NodeParams) -> Result<(), String> {
        let name = self.name;
        match self.access {
            Access::Double { range, get, .. } => {
                let x = get(p);
                if !range.contains(x) {
                    let units = match self.units {
                        "-" => String::new(),
                        u => format!(" {u}"),
                    };
                    return Err(format!("{name} must be {}{units}, got {x}", range.phrase()));
                }
            }
            Access::Text {
                non_empty: true,
                get,
                ..
            } if get(p).is_empty() => return Err(format!("{name} must not be empty")),
            Access::Names { allowed, get, .. } => {
                if let Some(f) = get(p).iter().find(|f| !allowed.contains(&f.as_str())) {
                    let known = allowed.join(", ");
                    return Err(format!("{name}: unknown field `{f}`; known: {known}"));
                }
            }
            _ => {}
        }
        Ok(())
    }
}

/// The names of a choice parameter's values, from the type's own list.
fn names_of<T>(all: &[T], name: fn(&T) -> &'static str) -> Vec<&'static str> {
    all.iter().map(name).collect()
}

/// Every parameter the node declares (besides ros2-client's `use_sim_time`),
/// in declaration order. Scene-sourced ranges repeat the checks of
/// `SolverParams::validate` and `AdaptParams::validate` (which run first and
/// give their own messages); `declared_ranges_match_validation` checks that
/// the two agree.
pub const PARAMS: &[ParamInfo] = &[
    ParamInfo::new(
        "scene",
        "-",
        Source::Node,
        "built-in scene name or YAML file",
        Access::Text {
            non_empty: false,
            get: |p| p.scene.clone(),
            set: |p, s| p.scene = s,
        },
    )
    .startup_only("the scene is loaded at start-up; restart the node with --scene or -p scene:=..."),
    ParamInfo::new(
        "adaptive",
        "-",
        Source::Scene,
        "let the controller change the particle count",
        Access::Bool {
            get: |p| p.adapt.enabled,
            set: |p, b| p.adapt.enabled = b,
        },
    ),
    ParamInfo::new(
        "transition_time",
        "s",
        Source::Scene,
        "transition time T_b of a count change",
        Access::Double {
            range: Range::closed(0.0, 600.0),
            get: |p| p.adapt.transition_time,
            set: |p, x| p.adapt.transition_time = x,
        },
    )
    .note("0 = instant; from the next transition"),
    ParamInfo::new(
        "mass_compensation",
        "-",
        Source::Scene,
        "mass-change compensation",
        Access::Choice {
            choices: || names_of(&CompensationMode::ALL, CompensationMode::name),
            get: |p| p.adapt.compensation.name(),
            set: |p, s| CompensationMode::parse(s).map(|m| p.adapt.compensation = m),
        },
    )
    .note("see [compensation](docs/adaptation.md#mass-change-compensation)"),
    ParamInfo::new(
        "ramp",
        "-",
        Source::Scene,
        "shape of the transition ramp",
        Access::Choice {
            choices: || names_of(&Ramp::ALL, Ramp::name),
            get: |p| p.adapt.ramp.name(),
            set: |p, s| Ramp::parse(s).map(|r| p.adapt.ramp = r),
        },
    )
    .note("`linear` is the paper's; from the next transition"),
    ParamInfo::new(
        "selection",
        "-",
        Source::Scene,
        "which particles vanish when the count falls",
        Access::Choice {
            choices: || names_of(&Selection::ALL, Selection::name),
            get: |p| p.adapt.selection.name(),
            set: |p, s| Selection::parse(s).map(|x| p.adapt.selection = x),
        },
    )
    .note("`random` is the paper's, `even` is spatially even"),
    ParamInfo::new(
        "min_particles",
        "particles",
        Source::Scene,
        "smallest count the controller may choose",
        Access::Integer {
            lo: 0,
            hi: MAX_COUNT,
            get: |p| p.adapt.min_particles as i64,
            set: |p, i| p.adapt.min_particles = i as usize,
        },
    )
    .note("at least 1"),
    ParamInfo::new(
        "max_particles",
        "particles",
        Source::Scene,
        "largest count; 0 = the scene's initial count",
        Access::Integer {
            lo: 0,
            hi: MAX_COUNT,
            get: |p| p.adapt.max_particles as i64,
            set: |p, i| p.adapt.max_particles = i as usize,
        },
    ),
    ParamInfo::new(
        "target_particles",
        "particles",
        Source::Node,
        "count requested when adaptive is false; 0 = keep the current count",
        Access::Integer {
            lo: 0,
            hi: MAX_COUNT,
            get: |p| p.target_particles as i64,
            set: |p, i| p.target_particles = i as usize,
        },
    )
    .note("otherwise within [`min_particles`, `max_particles`]"),
    ParamInfo::new(
        "budget",
        "-",
        Source::Scene,
        "fraction of dt the compute time per step may use",
        Access::Double {
            range: Range::closed(0.05, 1.0),
            get: |p| p.adapt.budget,
            set: |p, x| p.adapt.budget = x,
        },
    ),
    ParamInfo::new(
        "decision_period",
        "s",
        Source::Scene,
        "wall time between controller decisions",
        Access::Double {
            range: Range::closed(0.0, 3600.0),
            get: |p| p.adapt.decision_period,
            set: |p, x| p.adapt.decision_period = x,
        },
    ),
    ParamInfo::new(
        "filter_time",
        "s",
        Source::Scene,
        "time constant of the filter on the measured compute time",
        Access::Double {
            range: Range::closed(0.0, 3600.0),
            get: |p| p.adapt.filter_time,
            set: |p, x| p.adapt.filter_time = x,
        },
    )
    .note(
        "in simulated time (every step weighs the same, so the filter is the mean compute \
         time per step)",
    ),
    ParamInfo::new(
        "hysteresis",
        "-",
        Source::Scene,
        "dead band: no change while |n_new/n - 1| is below this",
        Access::Double {
            range: Range::right_open(0.0, 1.0),
            get: |p| p.adapt.hysteresis,
            set: |p, x| p.adapt.hysteresis = x,
        },
    )
    .note(
        "used by the `paper` controller; the `model` controller sizes its band from the \
         measured noise",
    ),
    ParamInfo::new(
        "max_change",
        "-",
        Source::Scene,
        "largest relative change of the count per transition",
        Access::Double {
            range: Range::left_open(0.0, 0.9),
            get: |p| p.adapt.max_change,
            set: |p, x| p.adapt.max_change = x,
        },
    )
    .note("the `model` controller cuts further when real time is lost"),
    ParamInfo::new(
        "controller",
        "-",
        Source::Scene,
        "which controller picks the count: model (cost model) or paper (eq 6)",
        Access::Choice {
            choices: || names_of(&ControllerKind::ALL, ControllerKind::name),
            get: |p| p.adapt.controller.name(),
            set: |p, s| ControllerKind::parse(s).map(|c| p.adapt.controller = c),
        },
    )
    .note(
        "see [real time](#real-time-that-settles); `paper` uses `hysteresis` (the \
         reproduction)",
    ),
    ParamInfo::new(
        "dwell",
        "s",
        Source::Scene,
        "wall time after a transition before the model controller decides again",
        Access::Double {
            range: Range::closed(0.0, 3600.0),
            get: |p| p.adapt.dwell,
            set: |p, x| p.adapt.dwell = x,
        },
    )
    .note("a cut forced by lost real time does not wait, nor does growth back towards the count before such a cut"),
    ParamInfo::new(
        "calibrate",
        "-",
        Source::Scene,
        "with adaptive: time the scene at start-up and build the fluid at the count the budget holds",
        Access::Bool {
            get: |p| p.adapt.calibrate,
            set: |p, b| p.adapt.calibrate = b,
        },
    )
    .startup_only("the calibration runs once at start-up; restart the node with -p calibrate:=...")
    .note("takes about 2 s; `false` starts at the authored count"),
    ParamInfo::new(
        "dt",
        "s",
        Source::Scene,
        "time step",
        Access::Double {
            range: Range::left_open(0.0, 0.1),
            get: |p| p.solver.dt,
            set: |p, x| p.solver.dt = x,
        },
    )
    .note("with `stiffness`, at most `max_substeps` CFL sub-steps per step"),
    ParamInfo::new(
        "stiffness",
        "Pa",
        Source::Scene,
        "stiffness beta of the Tait equation of state",
        Access::Double {
            range: Range::above(0.0),
            get: |p| p.solver.stiffness,
            set: |p, x| p.solver.stiffness = x,
        },
    )
    .note("applied at the end of a running transition"),
    ParamInfo::new(
        "exponent",
        "-",
        Source::Scene,
        "exponent gamma of the Tait equation of state",
        Access::Double {
            range: Range::closed(1.0, 20.0),
            get: |p| p.solver.exponent,
            set: |p, x| p.solver.exponent = x,
        },
    ),
    ParamInfo::new(
        "rest_density",
        "kg/m^3",
        Source::Scene,
        "rest density rho0",
        Access::Double {
            range: Range::above(0.0),
            get: |p| p.solver.rest_density,
            set: |p, x| p.solver.rest_density = x,
        },
    ),
    ParamInfo::new(
        "viscosity",
        "-",
        Source::Scene,
        "viscosity coefficient (alpha, or epsilon for xsph)",
        Access::Double {
            range: Range::at_least(0.0),
            get: |p| p.solver.viscosity,
            set: |p, x| p.solver.viscosity = x,
        },
    )
    .note("at most 1 for XSPH"),
    ParamInfo::new(
        "h_factor",
        "-",
        Source::Scene,
        "kernel support radius in particle spacings",
        Access::Double {
            range: Range::closed(1.0, 5.0),
            get: |p| p.solver.h_factor,
            set: |p, x| p.solver.h_factor = x,
        },
    )
    .startup_only("it fixes the scene's resolution; set it in the scene file"),
    ParamInfo::new(
        "gravity",
        "m/s^2",
        Source::Scene,
        "gravity vector",
        Access::Vector3 {
            labels: "[gx, gy, gz]",
            get: |p| p.gravity,
            set: |p, g| p.gravity = g,
        },
    ),
    ParamInfo::new(
        "threads",
        "-",
        Source::Scene,
        "solver worker threads; 0 = auto",
        Access::Integer {
            lo: 0,
            hi: 1024,
            get: |p| p.solver.threads as i64,
            set: |p, i| p.solver.threads = i as usize,
        },
    )
    .note(
        "auto: with the `model` controller, all cores or one, whichever measures faster now \
         (short probes; another process on a core makes one thread faster), else all cores. \
         While a step runs, every thread is busy: the idle ones poll for work instead of \
         sleeping (spinning, and yielding the CPU only where that would hold up the step or \
         after 0.5 ms without work); give a core to a haptic loop with `threads:=1`. \
         More than the cores available run one worker per core (logged as a WARN)",
    ),
    ParamInfo::new(
        "tick_rate",
        "Hz",
        Source::Node,
        "simulation thread wake-ups per second; 0 = one per step, paced at dt",
        Access::Double {
            range: Range::closed(0.0, 2000.0),
            get: |p| p.tick_rate,
            set: |p, x| p.tick_rate = x,
        },
    )
    .note(
        "0 (paced): each step starts when its dt of wall time is due, with the newest poses; \
         > 0: the owed steps run in bursts, tick_rate times a second",
    ),
    ParamInfo::new(
        "max_lag",
        "s",
        Source::Node,
        "largest simulated-time debt kept; beyond it time is dropped",
        Access::Double {
            range: Range::closed(0.0, 10.0),
            get: |p| p.max_lag,
            set: |p, x| p.max_lag = x,
        },
    ),
    ParamInfo::new(
        "publish_rate",
        "Hz",
        Source::Node,
        "rate of the cloud and the scalar topics",
        Access::Double {
            range: Range::closed(0.1, 200.0),
            get: |p| p.publish_rate,
            set: |p, x| p.publish_rate = x,
        },
    ),
    ParamInfo::new(
        "frame_id",
        "-",
        Source::Node,
        "frame of the cloud, the wrenches and the state",
        Access::Text {
            non_empty: true,
            get: |p| p.frame_id.clone(),
            set: |p, s| p.frame_id = s,
        },
    )
    .note("and the parent frame of the tools' TF"),
    ParamInfo::new(
        "cloud_fields",
        "-",
        Source::Node,
        "extra float32 cloud fields after x,y,z",
        Access::Names {
            allowed: &CLOUD_FIELD_NAMES,
            get: |p| p.cloud_fields.clone(),
            set: |p, a| p.cloud_fields = a,
        },
    ),
    ParamInfo::new(
        "cloud_reliable",
        "-",
        Source::Node,
        "publish ~/particles reliable instead of best effort",
        Access::Bool {
            get: |p| p.cloud_reliable,
            set: |p, b| p.cloud_reliable = b,
        },
    )
    .startup_only("QoS is fixed when the publisher is created; set it at start-up"),
    ParamInfo::new(
        "seed",
        "-",
        Source::Scene,
        "seed of every random choice",
        Access::Integer {
            lo: 0,
            hi: i64::MAX,
            get: |p| p.seed as i64,
            set: |p, i| p.seed = i as u64,
        },
    )
    .startup_only("it seeds the run at start-up; set it with -p seed:=N or in the scene"),
    ParamInfo::new(
        "pose_margin",
        "m",
        Source::Node,
        "tool poses farther than this outside the container are dropped",
        Access::Double {
            range: Range::closed(0.0, 1000.0),
            get: |p| p.pose_margin,
            set: |p, x| p.pose_margin = x,
        },
    ),
    ParamInfo::new(
        "wrench_every",
        "-",
        Source::Node,
        "publish each tool's wrench and state every k-th step",
        Access::Integer {
            lo: 1,
            hi: 1_000_000,
            get: |p| p.wrench_every as i64,
            set: |p, i| p.wrench_every = i as u64,
        },
    ),
    ParamInfo::new(
        "wrench_filter_tau",
        "s",
        Source::Node,
        "time constant of the low-pass on each tool's wrench_filtered; 0 = none",
        Access::Double {
            range: Range::closed(0.0, 1.0),
            get: |p| p.wrench_filter_tau,
            set: |p, x| p.wrench_filter_tau = x,
        },
    )
    .note("it delays the force by about its value"),
    ParamInfo::new(
        "max_force",
        "N",
        Source::Node,
        "saturation of the published tool force norm; 0 = none",
        Access::Double {
            range: Range::at_least(0.0),
            get: |p| p.max_force,
            set: |p, x| p.max_force = x,
        },
    ),
    ParamInfo::new(
        "max_torque",
        "N*m",
        Source::Node,
        "saturation of the published tool torque norm; 0 = none",
        Access::Double {
            range: Range::at_least(0.0),
            get: |p| p.max_torque,
            set: |p, x| p.max_torque = x,
        },
    ),
    ParamInfo::new(
        "wrench_reliable",
        "-",
        Source::Node,
        "publish the wrenches and tool states reliable instead of best effort",
        Access::Bool {
            get: |p| p.wrench_reliable,
            set: |p, b| p.wrench_reliable = b,
        },
    )
    .startup_only("QoS is fixed when the publisher is created; set it at start-up"),
    ParamInfo::new(
        "pose_timeout",
        "s",
        Source::Node,
        "dead-man: a tool with no accepted pose for this long holds still; 0 = never",
        Access::Double {
            range: Range::closed(0.0, 3600.0),
            get: |p| p.pose_timeout,
            set: |p, x| p.pose_timeout = x,
        },
    ),
    ParamInfo::new(
        "record",
        "-",
        Source::Node,
        "record a ROS 2 bag (MCAP) of what the node publishes and the poses it takes to this file; empty = off",
        Access::Text {
            non_empty: false,
            get: |p| p.record.clone(),
            set: |p, s| p.record = s,
        },
    )
    .startup_only("the bag is opened at start-up; restart the node with -p record:=PATH")
    .note("files that reach record_max_size_mb continue in PATH_1, PATH_2, ..."),
    ParamInfo::new(
        "record_max_size_mb",
        "MB",
        Source::Node,
        "size at which the bag continues in a new file",
        Access::Integer {
            lo: 1,
            hi: 1_000_000,
            get: |p| p.record_max_size_mb as i64,
            set: |p, i| p.record_max_size_mb = i as u64,
        },
    )
    .startup_only("the bag is opened at start-up; set it with -p record_max_size_mb:=N"),
];

/// The declaration of a parameter.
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
    /// Publish the tools' wrench and state every k-th step (≥ 1).
    pub wrench_every: u64,
    /// Low-pass time constant of `wrench_filtered` [s]; 0 = none.
    pub wrench_filter_tau: f64,
    /// Saturation of the published force norm [N]; 0 = none.
    pub max_force: f64,
    /// Saturation of the published torque norm [N·m]; 0 = none.
    pub max_torque: f64,
    /// Wrench and tool-state QoS reliable (default best effort, keep last 1).
    pub wrench_reliable: bool,
    /// Path of the node's bag; empty = no recording.
    pub record: String,
    /// Bag file size cap [MB of message records].
    pub record_max_size_mb: u64,
    /// The scene's initial particle count.
    pub n0: usize,
    /// The scene's initial particle spacing [m].
    pub spacing: f64,
}

pub fn ramp_name(r: Ramp) -> &'static str {
    r.name()
}

pub fn selection_name(s: Selection) -> &'static str {
    s.name()
}

impl NodeParams {
    /// Defaults: the scene's values, and the node's own defaults (the
    /// parameters declared with [`Source::Node`]).
    pub fn from_scene(scene: &Scene, scene_arg: &str) -> NodeParams {
        NodeParams {
            scene: scene_arg.to_string(),
            adapt: scene.adaptation.clone(),
            target_particles: 0,
            solver: scene.solver.clone(),
            gravity: scene.gravity,
            tick_rate: 0.0,
            max_lag: 0.25,
            publish_rate: 30.0,
            frame_id: "world".into(),
            cloud_fields: vec![],
            cloud_reliable: false,
            seed: scene.seed,
            pose_margin: 0.5,
            pose_timeout: DEFAULT_POSE_TIMEOUT,
            wrench_every: 1,
            wrench_filter_tau: DEFAULT_WRENCH_FILTER_TAU,
            max_force: 0.0,
            max_torque: 0.0,
            wrench_reliable: false,
            record: String::new(),
            record_max_size_mb: 1024,
            n0: scene.particle_count(),
            spacing: scene.fluid.spacing,
        }
    }

    /// The parameter values to declare, in table order.
    pub fn values(&self) -> Vec<(&'static str, ParamValue)> {
        PARAMS.iter().map(|p| (p.name, p.get(self))).collect()
    }

    /// A run-time change (parameter service): strict types, read-only
    /// parameters refused. Returns the new parameter set; `self` is unchanged.
    pub fn with_change(&self, name: &str, value: &impl ToParamValue) -> Result<NodeParams, String> {
        let n = self.with_change_unchecked(name, value)?;
        n.validate()?;
        Ok(n)
    }

    /// A run-time change checked on its own (name, type, read-only, parse),
    /// without the range and cross-field checks of [`NodeParams::validate`].
    pub fn with_change_unchecked(
        &self,
        name: &str,
        value: &impl ToParamValue,
    ) -> Result<NodeParams, String> {
        if let Some(why) = info(name).and_then(|i| i.read_only) {
            return Err(format!("{name} is read-only at run time: {why}"));
        }
        self.parse_value(name, &value.to_param_value(), false)
    }

    /// A start-up override (`-p`, params file): read-only parameters allowed,
    /// integers accepted for doubles.
    pub fn with_override(
        &self,
        name: &str,
        value: &impl ToParamValue,
    ) -> Result<NodeParams, String> {
        let n = self.parse_value(name, &value.to_param_value(), true)?;
        n.validate()?;
        Ok(n)
    }

    fn parse_value(&self, name: &str, v: &ParamValue, lenient: bool) -> Result<NodeParams, String> {
        let p = info(name).ok_or_else(|| format!("unknown parameter `{name}`"))?;
        let mut n = self.clone();
        p.assign(&mut n, v, lenient)?;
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
        for p in PARAMS {
            p.check(self)?;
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

/// The node's parameter set behind its parameter services: every set is
/// all-or-nothing, an atomic set of several names too. Each value is
/// checked on its own (name, type, read-only, parse) on top of the ones
/// before it, then the whole set (ranges and cross-field checks); a refused
/// set leaves the committed one as it was.
#[derive(Debug, Clone)]
pub struct ParamGate {
    current: NodeParams,
    /// Sets refused since start.
    pub rejected: u64,
}

impl ParamGate {
    pub fn new(p: NodeParams) -> ParamGate {
        ParamGate {
            current: p,
            rejected: 0,
        }
    }

    /// The committed parameter set.
    pub fn current(&self) -> &NodeParams {
        &self.current
    }

    /// Applies `changes` as one: returns the new committed set, or the
    /// reason of the first refusal (the set then counts as rejected and
    /// nothing changes).
    pub fn set(&mut self, changes: &[(&str, &dyn ToParamValue)]) -> Result<NodeParams, String> {
        let staged = changes
            .iter()
            .try_fold(self.current.clone(), |p, (name, value)| {
                p.with_change_unchecked(name, &value.to_param_value())
            })
            .and_then(|p| p.validate().map(|_| p));
        match staged {
            Ok(n) => {
                self.current = n.clone();
                Ok(n)
            }
            Err(e) => {
                self.rejected += 1;
                Err(e)
            }
        }
    }
}

// ---- values written as YAML text (`-p name:=value`, params files, `sph realtime --set`) ----

/// A `-p name:=value` (or `--set NAME=VALUE`) value, read as YAML like rcl
/// does.
pub fn parse_param_value(s: &str) -> Result<ParamValue, String> {
    let v: Value =
        serde_yaml::from_str(s).map_err(|e| format!("cannot parse parameter value `{s}`: {e}"))?;
    yaml_to_param(&v).map_err(|e| format!("parameter value `{s}`: {e}"))
}

/// A YAML value as a parameter value.
pub fn yaml_to_param(v: &Value) -> Result<ParamValue, String> {
    Ok(match v {
        Value::Bool(b) => ParamValue::Boolean(*b),
        Value::Number(n) => match n.as_i64() {
            Some(i) => ParamValue::Integer(i),
            None => ParamValue::Double(n.as_f64().ok_or("number out of range")?),
        },
        Value::String(s) => ParamValue::String(s.clone()),
        Value::Sequence(items) => {
            if items.is_empty() {
                ParamValue::StringArray(vec![])
            } else if items.iter().all(|x| x.is_bool()) {
                ParamValue::BooleanArray(items.iter().filter_map(|x| x.as_bool()).collect())
            } else if items.iter().all(|x| x.is_i64()) {
                ParamValue::IntegerArray(items.iter().filter_map(|x| x.as_i64()).collect())
            } else if items.iter().all(|x| x.is_number()) {
                ParamValue::DoubleArray(items.iter().filter_map(|x| x.as_f64()).collect())
            } else if items.iter().all(|x| x.is_string()) {
                ParamValue::StringArray(
                    items
                        .iter()
                        .filter_map(|x| x.as_str().map(String::from))
                        .collect(),
                )
            } else {
                return Err("arrays must hold one type (bool, integer, double or string)".into());
            }
        }
        Value::Null => return Err("empty value".into()),
        Value::Mapping(_) => return Err("a mapping is not a parameter value".into()),
        Value::Tagged(t) => return yaml_to_param(&t.value),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use ParamValue as V;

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
        for r in Ramp::ALL.map(|r| r.name()) {
            let n = d.with_change("ramp", &V::String(r.into())).unwrap();
            assert_eq!(ramp_name(n.adapt.ramp), r);
        }
        for x in Selection::ALL.map(|s| s.name()) {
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

    /// The declared double ranges (what the README and the YAML show) are
    /// the ones enforced, including those `SolverParams::validate` and
    /// `AdaptParams::validate` check first: each bound is probed just inside
    /// and just outside. A value inside may still fail the CFL cross-check,
    /// which runs after every range check.
    #[test]
    fn declared_ranges_match_validation() {
        let d = defaults();
        let mut probed = 0;
        for p in PARAMS {
            let Access::Double { range, .. } = p.access else {
                continue;
            };
            let step = |x: f64| 1e-9 * x.abs().max(1.0);
            let (mut inside, mut outside) = (vec![], vec![]);
            if range.lo_open {
                inside.push(range.lo + step(range.lo));
                outside.push(range.lo);
            } else {
                inside.push(range.lo);
                outside.push(range.lo - step(range.lo));
            }
            if range.hi.is_finite() {
                if range.hi_open {
                    inside.push(range.hi - step(range.hi));
                    outside.push(range.hi);
                } else {
                    inside.push(range.hi);
                    outside.push(range.hi + step(range.hi));
                }
            }
            outside.push(f64::NAN);
            for x in inside {
                if let Err(e) = d.with_override(p.name, &V::Double(x)) {
                    assert!(
                        e.contains("CFL sub-steps"),
                        "{} = {x} is inside its declared {} but refused: {e}",
                        p.name,
                        range.text()
                    );
                }
            }
            for x in outside {
                let e = d.with_override(p.name, &V::Double(x)).unwrap_err();
                assert!(e.contains(p.name), "{} = {x}: {e}", p.name);
            }
            probed += 1;
        }
        assert!(probed >= 15, "{probed}");
    }

    /// `wrench_every`: an integer ≥ 1; 0, negative, a double (even 2.0 at
    /// run time) or a string are refused with a reason, the old value kept.
    #[test]
    fn wrench_every_is_a_positive_integer() {
        let d = defaults();
        assert_eq!(d.wrench_every, 1);
        let n = d.with_change("wrench_every", &V::Integer(4)).unwrap();
        assert_eq!(n.wrench_every, 4);
        for bad in [
            V::Integer(0),
            V::Integer(-3),
            V::Double(1.5),
            V::Double(2.0),
            V::String("2".into()),
        ] {
            let e = n.with_change("wrench_every", &bad).unwrap_err();
            assert!(e.contains("wrench_every"), "{bad:?}: {e}");
        }
        assert_eq!(n.wrench_every, 4);
        for (name, bad) in [
            ("wrench_filter_tau", -0.001),
            ("wrench_filter_tau", 2.0),
            ("max_force", -1.0),
            ("max_torque", f64::NAN),
            ("tick_rate", -1.0),
        ] {
            let e = d.with_change(name, &V::Double(bad)).unwrap_err();
            assert!(e.contains(name), "{name} = {bad}: {e}");
        }
        let e = d
            .with_change("wrench_reliable", &V::Boolean(true))
            .unwrap_err();
        assert!(e.contains("read-only"), "{e}");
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
        for name in [
            "scene",
            "h_factor",
            "seed",
            "cloud_reliable",
            "record",
            "record_max_size_mb",
        ] {
            let v = d.values().into_iter().find(|(n, _)| *n == name).unwrap().1;
            let e = d.with_change(name, &v).unwrap_err();
            assert!(e.contains("read-only"), "{e}");
        }
        // a run-time request to start a recording is refused with the way to do it
        let e = d
            .with_change("record", &V::String("/tmp/x.mcap".into()))
            .unwrap_err();
        assert!(e.contains("-p record:="), "{e}");
        let n = d.with_override("seed", &V::Integer(9)).unwrap();
        assert_eq!(n.seed, 9);
        let n = d
            .with_override("record", &V::String("/tmp/x.mcap".into()))
            .unwrap();
        assert_eq!(n.record, "/tmp/x.mcap");
        assert!(d
            .with_override("record_max_size_mb", &V::Integer(0))
            .is_err());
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

    fn store_set_atomically(g: &mut ParamGate, ps: &[(&str, V)]) -> Result<(), String> {
        let refs: Vec<(&str, &dyn ToParamValue)> = ps
            .iter()
            .map(|(n, v)| (*n, v as &dyn ToParamValue))
            .collect();
        g.set(&refs).map(|_| ())
    }

    fn store_set(g: &mut ParamGate, n: &str, v: &V) -> Result<(), String> {
        g.set(&[(n, v)]).map(|_| ())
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
        store_set_atomically(&mut g, &ps).unwrap();
        let n = g.current().clone();
        assert_eq!(
            (
                n.adapt.max_particles,
                n.adapt.min_particles,
                n.target_particles,
                n.adapt.enabled
            ),
            (400, 100, 300, false)
        );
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
}
