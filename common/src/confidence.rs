//! Confidence intervals for sampled success rates, printed beside figures that come from
//! rollouts rather than the exact solver.

/// The Wilson score interval of `successes` in `runs` at `z` standard deviations (1.96 for
/// 95%), as (low, high). Unlike the normal approximation it stays inside [0, 1] and is not
/// empty at 0 or `runs` successes. No runs: the whole of [0, 1].
pub fn wilson(successes: usize, runs: usize, z: f64) -> (f64, f64) {
    if runs == 0 {
        return (0.0, 1.0);
    }
    let n = runs as f64;
    let p = successes as f64 / n;
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

#[cfg(test)]
mod tests {
    use super::wilson;

    #[test]
    fn wilson_intervals_match_published_values_and_stay_in_the_unit_interval() {
        // 81 of 263 at 95%: (0.2553, 0.3662) (Wilson 1927, as tabulated by Newcombe 1998).
        let (lo, hi) = wilson(81, 263, 1.96);
        assert!((lo - 0.2553).abs() < 5e-4 && (hi - 0.3662).abs() < 5e-4, "{lo} {hi}");
        let (lo, hi) = wilson(0, 10, 1.96);
        assert_eq!(lo, 0.0);
        assert!((hi - 0.2775).abs() < 5e-4, "{hi}");
        let (lo, hi) = wilson(10, 10, 1.96);
        assert!((lo - 0.7225).abs() < 5e-4 && hi == 1.0, "{lo} {hi}");
        assert_eq!(wilson(0, 0, 1.96), (0.0, 1.0));
    }
}
