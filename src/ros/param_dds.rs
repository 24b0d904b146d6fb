//! ros2-client's `ParameterValue` to and from [`ParamValue`], so that the
//! parameter module meets no DDS type and can stay outside the `ros`
//! feature (the rcl_interfaces messages of the services are converted in
//! `services::params`).

use crate::live::params::{ParamValue as P, ToParamValue};
use ros2_client::ParameterValue as R;

impl From<R> for P {
    fn from(v: R) -> P {
        match v {
            R::NotSet => P::NotSet,
            R::Boolean(b) => P::Boolean(b),
            R::Integer(i) => P::Integer(i),
            R::Double(x) => P::Double(x),
            R::String(s) => P::String(s),
            R::ByteArray(a) => P::ByteArray(a),
            R::BooleanArray(a) => P::BooleanArray(a),
            R::IntegerArray(a) => P::IntegerArray(a),
            R::DoubleArray(a) => P::DoubleArray(a),
            R::StringArray(a) => P::StringArray(a),
        }
    }
}

/// ros2-client's values (the tests' peers use them) go to the parameter
/// checks as they are.
impl ToParamValue for R {
    fn to_param_value(&self) -> P {
        self.clone().into()
    }
}

impl From<P> for R {
    fn from(v: P) -> R {
        match v {
            P::NotSet => R::NotSet,
            P::Boolean(b) => R::Boolean(b),
            P::Integer(i) => R::Integer(i),
            P::Double(x) => R::Double(x),
            P::String(s) => R::String(s),
            P::ByteArray(a) => R::ByteArray(a),
            P::BooleanArray(a) => R::BooleanArray(a),
            P::IntegerArray(a) => R::IntegerArray(a),
            P::DoubleArray(a) => R::DoubleArray(a),
            P::StringArray(a) => R::StringArray(a),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_variant_round_trips() {
        let all = [
            P::NotSet,
            P::Boolean(true),
            P::Integer(-3),
            P::Double(0.5),
            P::String("x".into()),
            P::ByteArray(vec![1, 2]),
            P::BooleanArray(vec![false]),
            P::IntegerArray(vec![4]),
            P::DoubleArray(vec![1.5, -2.0]),
            P::StringArray(vec!["speed".into()]),
        ];
        for v in all {
            let r = R::from(v.clone());
            assert_eq!(r.to_param_value(), v);
            assert_eq!(P::from(r), v);
        }
    }
}
