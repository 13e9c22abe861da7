//! The statistics an experiment's table reports beyond the paper's columns.

use rewag_filter::RunSummary;

/// Column means of runs; the convergence time only when every run converged.
pub fn mean_of(rows: &[RunSummary]) -> RunSummary {
    let n = rows.len().max(1) as f64;
    let converged: Vec<usize> = rows.iter().filter_map(|r| r.convergence_step).collect();
    RunSummary {
        steps: rows.first().map_or(0, |r| r.steps),
        final_error: rows.iter().map(|r| r.final_error).sum::<f64>() / n,
        final_spread: rows.iter().map(|r| r.final_spread).sum::<f64>() / n,
        average_error: rows.iter().map(|r| r.average_error).sum::<f64>() / n,
        convergence_step: (converged.len() == rows.len() && !rows.is_empty())
            .then(|| converged.iter().sum::<usize>() / converged.len()),
    }
}

/// The Wilson score interval (95%) of a rate seen as `k` of `n`: how far a
/// count of converged drives pins down the rate (19 and 20 of 20 are not
/// told apart).
pub fn wilson_interval(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (z, n) = (1.96f64, n as f64);
    let p = k as f64 / n;
    let denom = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denom;
    let half = z / denom * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// Final heading errors (degrees) of drives, each with whether it converged.
pub struct HeadingErrors(pub Vec<(f64, bool)>);

impl std::fmt::Display for HeadingErrors {
    /// "final heading error: median 1.2°, 9 of 10 within 5°; …" over all
    /// drives, then over the converged ones.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let median = |v: &mut Vec<f64>| {
            v.sort_by(f64::total_cmp);
            v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
        };
        let mut all: Vec<f64> = self.0.iter().map(|e| e.0).collect();
        let mut conv: Vec<f64> = self.0.iter().filter(|e| e.1).map(|e| e.0).collect();
        let within = all.iter().filter(|e| **e <= 5.0).count();
        write!(
            f,
            "final heading error: median {:.1}°, {within} of {} within 5°; over the {} converged: median {:.1}°, {} within 5°",
            median(&mut all),
            all.len(),
            conv.len(),
            median(&mut conv),
            conv.iter().filter(|e| **e <= 5.0).count()
        )
    }
}

#[cfg(test)]
mod tests {
    use super::{mean_of, wilson_interval};
    use rewag_filter::RunSummary;

    fn run(final_error: f64, convergence_step: Option<usize>) -> RunSummary {
        RunSummary {
            steps: 10,
            final_error,
            final_spread: 2.0 * final_error,
            average_error: 3.0 * final_error,
            convergence_step,
        }
    }

    #[test]
    fn wilson_interval_by_hand() {
        // 19 of 20: p 0.95, z² / n 0.19208; centre 1.04604 / 1.19208,
        // half 1.64418 · √(0.002375 + 0.002401).
        let (lo, hi) = wilson_interval(19, 20);
        assert!(
            (lo - 0.7639).abs() < 1e-3 && (hi - 0.9911).abs() < 1e-3,
            "{lo} {hi}"
        );
        // 20 of 20: the upper end is 1, the lower 0.839.
        let (lo, hi) = wilson_interval(20, 20);
        assert!((lo - 0.8389).abs() < 1e-3 && hi == 1.0, "{lo} {hi}");
        assert_eq!(wilson_interval(0, 0), (0.0, 1.0));
    }

    #[test]
    fn means_and_convergence_only_when_all_converged() {
        let rows = [run(10.0, Some(4)), run(20.0, Some(8)), run(300.0, None)];
        let all = mean_of(&rows);
        assert_eq!(all.final_error, 110.0);
        assert_eq!(all.final_spread, 220.0);
        assert_eq!(all.average_error, 330.0);
        assert_eq!(all.convergence_step, None);
        let converged = mean_of(&rows[..2]);
        assert_eq!(converged.final_error, 15.0);
        assert_eq!(converged.convergence_step, Some(6));
        assert_eq!(mean_of(&[]).convergence_step, None);
    }
}
