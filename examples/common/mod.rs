//! What the examples share.

/// Positional argument `k` (1 = the first after the program) as a number,
/// `default` when absent; panics on one that is not a number.
pub fn arg(k: usize, default: f64) -> f64 {
    std::env::args()
        .nth(k)
        .map(|s| s.parse().expect("a number"))
        .unwrap_or(default)
}
