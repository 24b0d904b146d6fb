//! The six rcl_interfaces parameter services on the node's one parameter
//! declaration ([`crate::live::params::PARAMS`]) and its [`ParamGate`]:
//! what each request is answered with, without DDS.

use ros2_interfaces_jazzy_serde::rcl_interfaces::msg::{
    FloatingPointRange, IntegerRange, ListParametersResult, Parameter, ParameterDescriptor,
    ParameterType, ParameterValue, SetParametersResult,
};
use ros2_interfaces_jazzy_serde::rcl_interfaces::srv::{
    DescribeParametersRequest, DescribeParametersResponse, GetParameterTypesRequest,
    GetParameterTypesResponse, GetParametersRequest, GetParametersResponse, ListParametersRequest,
    ListParametersResponse, SetParametersAtomicallyResponse, SetParametersRequest,
    SetParametersResponse,
};

use crate::live::params::{
    self, Bounds, NodeParams, ParamGate, ParamInfo, ParamValue, ToParamValue,
};

/// ROS's own parameter every node has; here it only holds its value (the
/// simulation keeps its own clock).
pub const USE_SIM_TIME: &str = "use_sim_time";

/// ParamValue as rcl_interfaces/ParameterValue.
pub fn to_msg(v: &ParamValue) -> ParameterValue {
    use ParamValue as V;
    let mut m = ParameterValue::default();
    match v {
        V::NotSet => m.type_ = ParameterType::PARAMETER_NOT_SET,
        V::Boolean(b) => (m.type_, m.bool_value) = (ParameterType::PARAMETER_BOOL, *b),
        V::Integer(i) => (m.type_, m.integer_value) = (ParameterType::PARAMETER_INTEGER, *i),
        V::Double(x) => (m.type_, m.double_value) = (ParameterType::PARAMETER_DOUBLE, *x),
        V::String(s) => (m.type_, m.string_value) = (ParameterType::PARAMETER_STRING, s.clone()),
        V::ByteArray(a) => {
            (m.type_, m.byte_array_value) = (ParameterType::PARAMETER_BYTE_ARRAY, a.clone())
        }
        V::BooleanArray(a) => {
            (m.type_, m.bool_array_value) = (ParameterType::PARAMETER_BOOL_ARRAY, a.clone())
        }
        V::IntegerArray(a) => {
            (m.type_, m.integer_array_value) = (ParameterType::PARAMETER_INTEGER_ARRAY, a.clone())
        }
        V::DoubleArray(a) => {
            (m.type_, m.double_array_value) = (ParameterType::PARAMETER_DOUBLE_ARRAY, a.clone())
        }
        V::StringArray(a) => {
            (m.type_, m.string_array_value) = (ParameterType::PARAMETER_STRING_ARRAY, a.clone())
        }
    }
    m
}

/// rcl_interfaces/ParameterValue as ParamValue (by its `type`; an unknown
/// type is NotSet, which every parameter refuses).
pub fn from_msg(m: &ParameterValue) -> ParamValue {
    use ParamValue as V;
    match m.type_ {
        ParameterType::PARAMETER_BOOL => V::Boolean(m.bool_value),
        ParameterType::PARAMETER_INTEGER => V::Integer(m.integer_value),
        ParameterType::PARAMETER_DOUBLE => V::Double(m.double_value),
        ParameterType::PARAMETER_STRING => V::String(m.string_value.clone()),
        ParameterType::PARAMETER_BYTE_ARRAY => V::ByteArray(m.byte_array_value.clone()),
        ParameterType::PARAMETER_BOOL_ARRAY => V::BooleanArray(m.bool_array_value.clone()),
        ParameterType::PARAMETER_INTEGER_ARRAY => V::IntegerArray(m.integer_array_value.clone()),
        ParameterType::PARAMETER_DOUBLE_ARRAY => V::DoubleArray(m.double_array_value.clone()),
        ParameterType::PARAMETER_STRING_ARRAY => V::StringArray(m.string_array_value.clone()),
        _ => V::NotSet,
    }
}

fn type_of(info: &ParamInfo) -> u8 {
    match info.ty() {
        "bool" => ParameterType::PARAMETER_BOOL,
        "integer" => ParameterType::PARAMETER_INTEGER,
        "double" => ParameterType::PARAMETER_DOUBLE,
        "string" => ParameterType::PARAMETER_STRING,
        "double[3]" => ParameterType::PARAMETER_DOUBLE_ARRAY,
        "string[]" => ParameterType::PARAMETER_STRING_ARRAY,
        other => unreachable!("parameter type {other} has no rcl type"),
    }
}

/// The descriptor of a declared parameter, from its declaration.
pub fn descriptor(info: &ParamInfo) -> ParameterDescriptor {
    let mut d = ParameterDescriptor {
        name: info.name.into(),
        type_: type_of(info),
        description: info.description(),
        additional_constraints: info.constraints(),
        read_only: info.read_only.is_some(),
        ..Default::default()
    };
    match info.bounds() {
        Bounds::Integer { lo, hi } => d.integer_range.push(IntegerRange {
            from_value: lo,
            to_value: hi,
            step: 0,
        }),
        // rcl ranges are closed and finite; an open end or a missing upper
        // bound is exact in `additional_constraints`
        Bounds::Double(r) => d.floating_point_range.push(FloatingPointRange {
            from_value: r.lo(),
            to_value: if r.hi().is_finite() { r.hi() } else { f64::MAX },
            step: 0.0,
        }),
        Bounds::None => {}
    }
    d
}

/// An accepted change, for /parameter_events and the simulation.
#[derive(Debug, Clone, PartialEq)]
pub struct Accepted {
    pub changed: Vec<Parameter>,
    /// The new parameter set, when the simulation's changed.
    pub params: Option<NodeParams>,
}

/// The parameter services' state: the gate and `use_sim_time`.
pub struct ParamServices<'a> {
    pub gate: &'a mut ParamGate,
    pub use_sim_time: &'a mut bool,
}

impl ParamServices<'_> {
    fn value(&self, name: &str) -> ParamValue {
        if name == USE_SIM_TIME {
            return ParamValue::Boolean(*self.use_sim_time);
        }
        params::info(name)
            .map(|i| i.get(self.gate.current()))
            .unwrap_or(ParamValue::NotSet)
    }

    pub fn get(&self, req: &GetParametersRequest) -> GetParametersResponse {
        GetParametersResponse {
            values: req.names.iter().map(|n| to_msg(&self.value(n))).collect(),
        }
    }

    pub fn types(&self, req: &GetParameterTypesRequest) -> GetParameterTypesResponse {
        GetParameterTypesResponse {
            types: req
                .names
                .iter()
                .map(|n| match n.as_str() {
                    USE_SIM_TIME => ParameterType::PARAMETER_BOOL,
                    _ => params::info(n).map_or(ParameterType::PARAMETER_NOT_SET, type_of),
                })
                .collect(),
        }
    }

    /// Every declared name with `use_sim_time`, selected as rclcpp's
    /// `list_parameters` does: by prefix (the name itself or `prefix.`)
    /// and by depth (the number of `.`-separated levels below it; 0 = all).
    pub fn list(&self, req: &ListParametersRequest) -> ListParametersResponse {
        let names = params::PARAMS.iter().map(|p| p.name).chain([USE_SIM_TIME]);
        let depth = req.depth as usize;
        let dots = |s: &str| s.matches('.').count();
        let mut result = ListParametersResult::default();
        for name in names {
            let all = req.prefixes.is_empty() && (depth == 0 || dots(name) < depth);
            let by_prefix = req.prefixes.iter().any(|p| {
                name == p
                    || (name.starts_with(&format!("{p}."))
                        && (depth == 0 || dots(&name[p.len()..]) < depth))
            });
            if !(all || by_prefix) {
                continue;
            }
            result.names.push(name.to_string());
            if let Some(i) = name.rfind('.') {
                let prefix = name[..i].to_string();
                if !result.prefixes.contains(&prefix) {
                    result.prefixes.push(prefix);
                }
            }
        }
        ListParametersResponse { result }
    }

    /// Declared names get their descriptor; an unknown name an empty one
    /// with its name (type not set), as rclcpp answers with undeclared
    /// parameters allowed.
    pub fn describe(&self, req: &DescribeParametersRequest) -> DescribeParametersResponse {
        DescribeParametersResponse {
            descriptors: req
                .names
                .iter()
                .map(|n| match (n.as_str(), params::info(n)) {
                    (_, Some(i)) => descriptor(i),
                    (USE_SIM_TIME, None) => ParameterDescriptor {
                        name: USE_SIM_TIME.into(),
                        type_: ParameterType::PARAMETER_BOOL,
                        description: "use the /clock topic for ROS time".into(),
                        additional_constraints: "held only: the simulation keeps its own clock"
                            .into(),
                        ..Default::default()
                    },
                    (_, None) => ParameterDescriptor {
                        name: n.clone(),
                        ..Default::default()
                    },
                })
                .collect(),
        }
    }

    /// Applies `ps` all or nothing.
    fn apply(&mut self, ps: &[Parameter]) -> Result<Accepted, String> {
        let values: Vec<ParamValue> = ps.iter().map(|p| from_msg(&p.value)).collect();
        let mut sim_time = None;
        let mut node: Vec<(&str, &dyn ToParamValue)> = Vec::new();
        for (p, v) in ps.iter().zip(&values) {
            if p.name == USE_SIM_TIME {
                match v {
                    ParamValue::Boolean(b) => sim_time = Some(*b),
                    other => {
                        self.gate.rejected += 1;
                        return Err(format!(
                            "use_sim_time must be Boolean, got {}",
                            other.type_name()
                        ));
                    }
                }
            } else {
                node.push((p.name.as_str(), v));
            }
        }
        let params = if node.is_empty() {
            None
        } else {
            Some(self.gate.set(&node)?)
        };
        if let Some(b) = sim_time {
            *self.use_sim_time = b;
        }
        Ok(Accepted {
            changed: ps.to_vec(),
            params,
        })
    }

    /// Each parameter on its own, in order.
    pub fn set(&mut self, req: &SetParametersRequest) -> (SetParametersResponse, Vec<Accepted>) {
        let mut accepted = Vec::new();
        let results = req
            .parameters
            .iter()
            .map(|p| match self.apply(std::slice::from_ref(p)) {
                Ok(a) => {
                    accepted.push(a);
                    SetParametersResult {
                        successful: true,
                        reason: String::new(),
                    }
                }
                Err(reason) => SetParametersResult {
                    successful: false,
                    reason,
                },
            })
            .collect();
        (SetParametersResponse { results }, accepted)
    }

    /// All of them or none.
    pub fn set_atomically(
        &mut self,
        req: &SetParametersRequest,
    ) -> (SetParametersAtomicallyResponse, Option<Accepted>) {
        match self.apply(&req.parameters) {
            Ok(a) => (
                SetParametersAtomicallyResponse {
                    result: SetParametersResult {
                        successful: true,
                        reason: String::new(),
                    },
                },
                Some(a),
            ),
            Err(reason) => (
                SetParametersAtomicallyResponse {
                    result: SetParametersResult {
                        successful: false,
                        reason,
                    },
                },
                None,
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Scene;

    fn gate() -> ParamGate {
        ParamGate::new(NodeParams::from_scene(&Scene::default_scene(), "default"))
    }

    fn param(name: &str, v: ParamValue) -> Parameter {
        Parameter {
            name: name.into(),
            value: to_msg(&v),
        }
    }

    #[test]
    fn values_round_trip_through_the_message() {
        use ParamValue as V;
        for v in [
            V::NotSet,
            V::Boolean(true),
            V::Integer(-3),
            V::Double(0.5),
            V::String("x".into()),
            V::ByteArray(vec![1, 2]),
            V::BooleanArray(vec![false]),
            V::IntegerArray(vec![4]),
            V::DoubleArray(vec![1.5, -2.0]),
            V::StringArray(vec!["speed".into()]),
        ] {
            assert_eq!(from_msg(&to_msg(&v)), v);
        }
    }

    /// Descriptors come from the declaration: dt's range (0, 0.1] (its
    /// row in PARAMS), min_particles' integer range, scene read-only.
    #[test]
    fn descriptors_carry_ranges_flags_and_text() {
        let dt = descriptor(params::info("dt").unwrap());
        assert_eq!(dt.type_, ParameterType::PARAMETER_DOUBLE);
        let params::Bounds::Double(r) = params::info("dt").unwrap().bounds() else {
            panic!("dt is a double")
        };
        assert_eq!(
            (
                dt.floating_point_range[0].from_value,
                dt.floating_point_range[0].to_value
            ),
            (r.lo(), r.hi())
        );
        assert!(dt.additional_constraints.contains(&r.text()), "{dt:?}");
        assert!(!dt.read_only && !dt.description.is_empty());
        let minp = descriptor(params::info("min_particles").unwrap());
        assert_eq!(
            (
                minp.integer_range[0].from_value,
                minp.integer_range[0].to_value
            ),
            (0, 100_000_000)
        );
        let scene = descriptor(params::info("scene").unwrap());
        assert!(scene.read_only && scene.additional_constraints.contains("read-only"));
        assert!(scene.floating_point_range.is_empty() && scene.integer_range.is_empty());
        // every declared parameter has a descriptor of its own type
        for p in params::PARAMS {
            let d = descriptor(p);
            assert_eq!(d.name, p.name);
            assert_ne!(d.type_, ParameterType::PARAMETER_NOT_SET);
        }
    }

    #[test]
    fn sets_are_refused_with_reason_or_applied_whole() {
        let (mut g, mut st) = (gate(), false);
        let mut s = ParamServices {
            gate: &mut g,
            use_sim_time: &mut st,
        };
        let (r, acc) = s.set(&SetParametersRequest {
            parameters: vec![
                param("viscosity", ParamValue::Double(0.03)),
                param("viscosity", ParamValue::Double(-1.0)),
                param("use_sim_time", ParamValue::Integer(1)),
                param("use_sim_time", ParamValue::Boolean(true)),
            ],
        });
        let ok: Vec<bool> = r.results.iter().map(|x| x.successful).collect();
        assert_eq!(ok, [true, false, false, true]);
        assert!(r.results[2].reason.contains("must be Boolean"));
        assert_eq!(acc.len(), 2);
        assert_eq!(acc[0].params.as_ref().unwrap().solver.viscosity, 0.03);
        assert!(
            acc[1].params.is_none(),
            "use_sim_time is not the simulation's"
        );
        assert!(*s.use_sim_time);
        // atomic: a bad member refuses all
        let before = s.gate.current().clone();
        let (r, acc) = s.set_atomically(&SetParametersRequest {
            parameters: vec![
                param("viscosity", ParamValue::Double(0.04)),
                param("dt", ParamValue::Integer(1)),
            ],
        });
        assert!(!r.result.successful && r.result.reason.contains("dt must be a double"));
        assert!(acc.is_none());
        assert_eq!(*s.gate.current(), before);
        assert_eq!(s.gate.rejected, 3);
        let g = s.get(&GetParametersRequest {
            names: vec!["viscosity".into(), "nope".into(), "use_sim_time".into()],
        });
        let vals: Vec<ParamValue> = g.values.iter().map(from_msg).collect();
        assert_eq!(
            vals,
            [
                ParamValue::Double(0.03),
                ParamValue::NotSet,
                ParamValue::Boolean(true)
            ]
        );
    }

    #[test]
    fn list_and_types_cover_every_declared_name() {
        let (mut g, mut st) = (gate(), false);
        let s = ParamServices {
            gate: &mut g,
            use_sim_time: &mut st,
        };
        let all = s.list(&ListParametersRequest::default()).result;
        assert_eq!(all.names.len(), params::PARAMS.len() + 1);
        assert!(all.prefixes.is_empty());
        let some = s.list(&ListParametersRequest {
            prefixes: vec!["dt".into(), "nothing".into()],
            depth: 0,
        });
        assert_eq!(some.result.names, ["dt"]);
        let t = s.types(&GetParameterTypesRequest {
            names: vec!["dt".into(), "gravity".into(), "no".into()],
        });
        assert_eq!(t.types, [3, 8, 0]);
    }
}
