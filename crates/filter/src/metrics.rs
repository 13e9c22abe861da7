use rewag_geo::Enu;
use serde::{Deserialize, Serialize};

/// The filter's belief after a step.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    /// Weighted mean position.
    pub mean: Enu,
    /// Weighted RMS distance of the particles from the mean (the paper's
    /// "standard deviation"), metres.
    pub spread: f64,
    /// Effective sample size before any resampling of this step.
    pub ess: f64,
    /// Weighted circular mean of the particles' headings (radians), when
    /// they carry their own.
    #[serde(default)]
    pub heading: Option<f64>,
    /// Circular standard deviation √(−2 ln R) of those headings, radians.
    #[serde(default)]
    pub heading_spread: Option<f64>,
}

/// One step's record when the truth is known.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct StepMetrics {
    pub estimate: Estimate,
    pub truth: Enu,
    /// Distance from the estimate to the truth, metres.
    pub error: f64,
    /// Weighted RMS distance of the particles from the truth, metres.
    pub particle_rmse: f64,
}

/// Distance below which a run counts as converged: the particle RMSE for
/// [`RunSummary`], the spread where the truth is unknown. The paper's 60 m
/// tile side (`DESIGN.md` §4), fixed rather than read from the database so
/// that models of other tilings compare: a 120 m tile of a 60 m cell would
/// otherwise loosen it twofold.
pub const CONVERGED_WITHIN: f64 = 60.0;

/// A run in the paper's table columns (`DESIGN.md` §4).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct RunSummary {
    pub steps: usize,
    pub final_error: f64,
    pub final_spread: f64,
    pub average_error: f64,
    /// First step (0-based) from which the particle RMSE stays below
    /// [`CONVERGED_WITHIN`] to the end; `None` ("–") if never.
    pub convergence_step: Option<usize>,
}

impl RunSummary {
    /// Summarizes a run; `None` for an empty one.
    pub fn from_steps(steps: &[StepMetrics]) -> Option<Self> {
        let last = steps.last()?;
        let converged_from = steps
            .iter()
            .rposition(|s| s.particle_rmse.is_nan() || s.particle_rmse >= CONVERGED_WITHIN)
            .map_or(Some(0), |k| (k + 1 < steps.len()).then_some(k + 1));
        Some(Self {
            steps: steps.len(),
            final_error: last.error,
            final_spread: last.estimate.spread,
            average_error: steps.iter().map(|s| s.error).sum::<f64>() / steps.len() as f64,
            convergence_step: converged_from,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(rmse: f64, error: f64) -> StepMetrics {
        StepMetrics {
            estimate: Estimate {
                mean: Enu::default(),
                spread: 5.0,
                ess: 1.0,
                heading: None,
                heading_spread: None,
            },
            truth: Enu::default(),
            error,
            particle_rmse: rmse,
        }
    }

    #[test]
    fn convergence_is_the_first_step_that_stays_below() {
        let run: Vec<_> = [900.0, 50.0, 70.0, 40.0, 30.0]
            .iter()
            .map(|&r| step(r, r / 2.0))
            .collect();
        let s = RunSummary::from_steps(&run).unwrap();
        assert_eq!(s.convergence_step, Some(3));
        assert_eq!(s.final_error, 15.0);
        assert!((s.average_error - 109.0).abs() < 1e-12);
        // Ending above the threshold: never converged.
        let run: Vec<_> = [30.0, 90.0].iter().map(|&r| step(r, r)).collect();
        assert_eq!(RunSummary::from_steps(&run).unwrap().convergence_step, None);
        // A NaN RMSE counts as not converged.
        let run: Vec<_> = [30.0, f64::NAN, 30.0].iter().map(|&r| step(r, r)).collect();
        assert_eq!(
            RunSummary::from_steps(&run).unwrap().convergence_step,
            Some(2)
        );
        assert!(RunSummary::from_steps(&[]).is_none());
    }
}
