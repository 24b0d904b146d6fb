//! What the examples share.
// Each example compiles its own copy of this module and uses a part of it.
#![allow(dead_code)]

/// Positional argument `k` (1 = the first after the program) as a number,
/// `default` when absent; panics on one that is not a number.
pub fn arg(k: usize, default: f64) -> f64 {
    std::env::args()
        .nth(k)
        .map(|s| s.parse().expect("a number"))
        .unwrap_or(default)
}

/// The comma-separated values after `key` in `args` (`default` when the
/// key is absent).
pub fn list(args: &[String], key: &str, default: &str) -> Vec<String> {
    args.iter()
        .position(|a| a == key)
        .and_then(|i| args.get(i + 1))
        .map(|s| s.as_str())
        .unwrap_or(default)
        .split(',')
        .map(str::to_string)
        .collect()
}

/// `list` as numbers; panics on one that is not a number.
pub fn num(args: &[String], key: &str, default: &str) -> Vec<f64> {
    list(args, key, default)
        .iter()
        .map(|s| s.parse().expect("a number"))
        .collect()
}
