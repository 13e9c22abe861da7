use crate::{FilterError, Particles};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// What the filter asks of a measurement: one log-likelihood per particle
/// (up to a shared constant). NaN and +∞ are treated as invalid by the
/// filter (counted, and given zero weight); −∞ means "impossible".
pub trait MeasurementModel {
    fn log_likelihoods(&mut self, particles: &Particles, out: &mut [f64]);
}

/// How a descriptor similarity s ∈ [−1, 1] becomes a log-likelihood.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum SimilarityModel {
    /// WAG's model: log w = −(s_max − s)²/(2σ²), with s_max the best
    /// similarity among this frame's particles (paper: σ = 0.1).
    Gaussian { sigma: f64 },
    /// The model of earlier work: log w = −λ·d with d = √(2 − 2s), the
    /// Euclidean distance between unit descriptors.
    Exponential { lambda: f64 },
}

impl Default for SimilarityModel {
    fn default() -> Self {
        Self::Gaussian {
            sigma: Self::PAPER_SIGMA,
        }
    }
}

impl SimilarityModel {
    /// The paper's σ of the Gaussian model, the default.
    pub const PAPER_SIGMA: f64 = 0.1;

    /// Refuses a σ or λ that would make every likelihood NaN or flat
    /// (zero, negative, NaN or infinite).
    pub fn validate(&self) -> Result<(), FilterError> {
        let (field, v) = match *self {
            Self::Gaussian { sigma } => ("similarity.sigma", sigma),
            Self::Exponential { lambda } => ("similarity.lambda", lambda),
        };
        if v.is_finite() && v > 0.0 {
            Ok(())
        } else {
            Err(FilterError::Config {
                field,
                why: format!("{v} is not a positive number"),
            })
        }
    }

    /// Log-likelihoods from similarities. A NaN similarity marks a particle
    /// outside the database area: it is scored as `outside`, the similarity
    /// of the worst possible match (−1) unless configured otherwise.
    pub fn log_likelihoods(&self, similarities: &[f32], outside: f32, out: &mut [f64]) {
        let score = |s: f32| if s.is_nan() { outside } else { s } as f64;
        match *self {
            Self::Gaussian { sigma } => {
                let s_max = similarities
                    .iter()
                    .fold(f32::NEG_INFINITY, |m, &s| if s > m { s } else { m });
                let s_max = if s_max.is_finite() {
                    s_max as f64
                } else {
                    outside as f64
                };
                let k = 1.0 / (2.0 * sigma * sigma);
                map(similarities, out, |s| {
                    let d = s_max - score(s);
                    -d * d * k
                });
            }
            Self::Exponential { lambda } => map(similarities, out, |s| {
                -lambda * (2.0 - 2.0 * score(s)).max(0.0).sqrt()
            }),
        }
    }
}

fn map(sims: &[f32], out: &mut [f64], f: impl Fn(f32) -> f64 + Sync) {
    const CHUNK: usize = 16_384;
    if sims.len() >= 4 * CHUNK {
        out.par_chunks_mut(CHUNK)
            .zip(sims.par_chunks(CHUNK))
            .for_each(|(o, s)| o.iter_mut().zip(s).for_each(|(o, &s)| *o = f(s)));
    } else {
        out.iter_mut().zip(sims).for_each(|(o, &s)| *o = f(s));
    }
}

/// A measurement from per-particle similarities computed elsewhere (by the
/// network's per-particle shortcut against the tile database).
#[derive(Debug, Clone, Copy)]
pub struct SimilarityLikelihood<'a> {
    pub model: SimilarityModel,
    /// One similarity per particle; NaN outside the database.
    pub similarities: &'a [f32],
    /// The similarity a particle outside the database is scored as.
    pub outside: f32,
}

impl<'a> SimilarityLikelihood<'a> {
    pub fn new(model: SimilarityModel, similarities: &'a [f32]) -> Self {
        Self {
            model,
            similarities,
            outside: -1.0,
        }
    }
}

impl MeasurementModel for SimilarityLikelihood<'_> {
    fn log_likelihoods(&mut self, particles: &Particles, out: &mut [f64]) {
        assert_eq!(
            self.similarities.len(),
            particles.len(),
            "one similarity per particle"
        );
        self.model
            .log_likelihoods(self.similarities, self.outside, out);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gaussian_is_relative_to_the_best_particle() {
        let mut out = [0.0; 4];
        SimilarityModel::Gaussian { sigma: 0.1 }.log_likelihoods(
            &[0.9, 0.8, f32::NAN, 0.5],
            -1.0,
            &mut out,
        );
        assert_eq!(out[0], 0.0);
        assert!((out[1] - (-0.5)).abs() < 1e-5, "{out:?}");
        // Outside: as bad as a similarity of −1.
        assert!((out[2] - (-(1.9f64.powi(2)) * 50.0)).abs() < 1e-3);
        assert!((out[3] - (-8.0)).abs() < 1e-4);
    }

    #[test]
    fn only_positive_finite_scales_are_accepted() {
        assert!(SimilarityModel::Gaussian { sigma: 0.1 }.validate().is_ok());
        assert!(SimilarityModel::Exponential { lambda: 3.0 }
            .validate()
            .is_ok());
        for bad in [0.0, -0.1, f64::NAN, f64::INFINITY] {
            let err = SimilarityModel::Gaussian { sigma: bad }
                .validate()
                .unwrap_err();
            assert!(err.to_string().contains("similarity.sigma"), "{err}");
            let err = SimilarityModel::Exponential { lambda: bad }
                .validate()
                .unwrap_err();
            assert!(err.to_string().contains("similarity.lambda"), "{err}");
        }
    }

    #[test]
    fn exponential_uses_descriptor_distance() {
        let mut out = [0.0; 3];
        SimilarityModel::Exponential { lambda: 2.0 }.log_likelihoods(
            &[1.0, 0.0, -1.0],
            -1.0,
            &mut out,
        );
        assert_eq!(out[0], 0.0);
        assert!((out[1] + 2.0 * 2f64.sqrt()).abs() < 1e-12);
        assert!((out[2] + 4.0).abs() < 1e-12);
    }
}
