//! Resampling: multinomial, systematic, stratified and residual.
//!
//! Every scheme is the same inverse-CDF lookup, "the first particle whose
//! cumulative weight exceeds u", applied to uniforms drawn in a different
//! way (after the `particles` library):
//!
//! | scheme      | uniforms                                  |
//! |-------------|-------------------------------------------|
//! | multinomial | N independent draws                       |
//! | stratified  | one draw in each of the N strata [k/N, (k+1)/N) |
//! | systematic  | one draw u, then (u + k)/N                |
//! | residual    | ⌊N·wᵢ⌋ copies of each, multinomial for the rest |
//!
//! [`Resampler::resample_with`] takes the raw draws a scheme consumes, in
//! the order FilterPy consumes them, so the schemes can be checked against
//! FilterPy index for index. Zero-weight particles are never chosen.

use rand::{Rng, RngCore};
use serde::{Deserialize, Serialize};

/// Cumulative weights, with the tail from the last positive weight forced to
/// exactly 1 so that round-off can neither run past the end nor pick a
/// trailing zero-weight particle.
pub fn cumulative(weights: &[f64], out: &mut Vec<f64>) {
    out.clear();
    let mut acc = 0.0;
    out.extend(weights.iter().map(|w| {
        acc += w;
        acc
    }));
    if let Some(last) = weights.iter().rposition(|&w| w > 0.0) {
        out[last..].iter_mut().for_each(|c| *c = 1.0);
    }
}

/// The last index a lookup may return: the first whose cumulative weight
/// is 1 (of [`cumulative`]'s output: the last positive weight, or one that
/// round-off brought to 1, whose weight is positive as well). A uniform
/// that rounds up to 1 — (u + N − 1)/N with u = 1 − 2⁻⁵³ does — must stop
/// there, not walk on into the zero-weight tail.
fn last_positive(cdf: &[f64]) -> usize {
    cdf.partition_point(|&c| c < 1.0).min(cdf.len() - 1)
}

/// The inverse-CDF rule for one uniform: the first index whose cumulative
/// weight is greater than `u` (binary search).
pub fn inverse_cdf(cdf: &[f64], u: f64) -> u32 {
    cdf.partition_point(|&c| c <= u).min(last_positive(cdf)) as u32
}

/// The same rule for sorted uniforms, as one merge walk (O(N)).
pub fn inverse_cdf_sorted(cdf: &[f64], sorted: &[f64], out: &mut Vec<u32>) {
    let last = last_positive(cdf);
    let mut j = 0;
    out.extend(sorted.iter().map(|&u| {
        while j < last && cdf[j] <= u {
            j += 1;
        }
        j as u32
    }));
}

/// A resampling scheme: normalized weights in, ancestor indices out.
pub trait Resampler: Sync {
    fn name(&self) -> &'static str;

    /// How many uniform draws the scheme consumes for these weights.
    fn draws_needed(&self, weights: &[f64]) -> usize;

    /// Ancestor indices (as many as weights) from raw uniform draws in [0, 1).
    fn resample_with(&self, weights: &[f64], draws: &[f64], out: &mut Vec<u32>);

    /// Ancestor indices with draws from `rng`.
    fn resample(&self, weights: &[f64], rng: &mut dyn RngCore, out: &mut Vec<u32>) {
        let draws: Vec<f64> = (0..self.draws_needed(weights))
            .map(|_| rng.random::<f64>())
            .collect();
        self.resample_with(weights, &draws, out);
    }
}

/// Independent draws (ReWAG's original scheme).
pub struct Multinomial;
/// One uniform per stratum.
pub struct Stratified;
/// One uniform, shifted by 1/N (ReWAG*'s scheme).
pub struct Systematic;
/// Deterministic copies, then multinomial on the remainders.
pub struct Residual;

impl Resampler for Multinomial {
    fn name(&self) -> &'static str {
        "multinomial"
    }
    fn draws_needed(&self, weights: &[f64]) -> usize {
        weights.len()
    }
    fn resample_with(&self, weights: &[f64], draws: &[f64], out: &mut Vec<u32>) {
        out.clear();
        if weights.is_empty() {
            return;
        }
        let mut cdf = Vec::new();
        cumulative(weights, &mut cdf);
        out.extend(draws.iter().map(|&u| inverse_cdf(&cdf, u)));
    }
}

fn strata(weights: &[f64], positions: impl Iterator<Item = f64>, out: &mut Vec<u32>) {
    out.clear();
    if weights.is_empty() {
        return;
    }
    let mut cdf = Vec::new();
    cumulative(weights, &mut cdf);
    let sorted: Vec<f64> = positions.collect();
    inverse_cdf_sorted(&cdf, &sorted, out);
}

impl Resampler for Stratified {
    fn name(&self) -> &'static str {
        "stratified"
    }
    fn draws_needed(&self, weights: &[f64]) -> usize {
        weights.len()
    }
    fn resample_with(&self, weights: &[f64], draws: &[f64], out: &mut Vec<u32>) {
        let n = weights.len() as f64;
        let pos = draws.iter().enumerate().map(|(k, u)| (u + k as f64) / n);
        strata(weights, pos, out);
    }
}

impl Resampler for Systematic {
    fn name(&self) -> &'static str {
        "systematic"
    }
    fn draws_needed(&self, _weights: &[f64]) -> usize {
        1
    }
    fn resample_with(&self, weights: &[f64], draws: &[f64], out: &mut Vec<u32>) {
        let n = weights.len();
        let u = draws.first().copied().unwrap_or(0.5);
        let pos = (0..n).map(|k| (u + k as f64) / n as f64);
        strata(weights, pos, out);
    }
}

impl Residual {
    /// ⌊N·wᵢ⌋ for each particle and the number of particles left to draw.
    fn copies(weights: &[f64]) -> (Vec<usize>, usize) {
        let n = weights.len() as f64;
        let copies: Vec<usize> = weights.iter().map(|w| (n * w).floor() as usize).collect();
        let taken: usize = copies.iter().sum();
        (copies, weights.len().saturating_sub(taken))
    }
}

impl Resampler for Residual {
    fn name(&self) -> &'static str {
        "residual"
    }
    fn draws_needed(&self, weights: &[f64]) -> usize {
        Self::copies(weights).1
    }
    fn resample_with(&self, weights: &[f64], draws: &[f64], out: &mut Vec<u32>) {
        out.clear();
        let n = weights.len();
        let (copies, rest) = Self::copies(weights);
        for (i, &c) in copies.iter().enumerate() {
            out.extend(std::iter::repeat_n(i as u32, c));
        }
        out.truncate(n);
        if rest == 0 {
            return;
        }
        let residual: Vec<f64> = weights
            .iter()
            .zip(&copies)
            .map(|(w, &c)| (n as f64 * w - c as f64).max(0.0))
            .collect();
        let total: f64 = residual.iter().sum();
        let mut cdf = Vec::new();
        if total > 0.0 {
            let normalized: Vec<f64> = residual.iter().map(|r| r / total).collect();
            cumulative(&normalized, &mut cdf);
        } else {
            // Nothing left over (round-off): draw from the weights themselves.
            cumulative(weights, &mut cdf);
        }
        out.extend(draws.iter().take(rest).map(|&u| inverse_cdf(&cdf, u)));
    }
}

/// The schemes by name, for configuration files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Scheme {
    Multinomial,
    Stratified,
    #[default]
    Systematic,
    Residual,
}

impl Scheme {
    pub fn resampler(self) -> &'static dyn Resampler {
        match self {
            Self::Multinomial => &Multinomial,
            Self::Stratified => &Stratified,
            Self::Systematic => &Systematic,
            Self::Residual => &Residual,
        }
    }
}

/// When and how to resample.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ResamplePolicy {
    pub scheme: Scheme,
    /// Resample only when ESS < β·N; `None` resamples at every update.
    pub ess_threshold: Option<f64>,
}

impl Default for ResamplePolicy {
    /// ReWAG*: systematic when ESS < 0.98·N.
    fn default() -> Self {
        Self {
            scheme: Scheme::Systematic,
            ess_threshold: Some(0.98),
        }
    }
}

impl ResamplePolicy {
    /// ReWAG's original policy: multinomial at every step.
    pub fn rewag() -> Self {
        Self {
            scheme: Scheme::Multinomial,
            ess_threshold: None,
        }
    }

    pub fn should_resample(&self, ess: f64, n: usize) -> bool {
        match self.ess_threshold {
            None => true,
            Some(beta) => ess < beta * n as f64,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zero_weights_are_never_chosen() {
        let w = [0.0, 0.5, 0.0, 0.5, 0.0];
        for s in [
            Scheme::Multinomial,
            Scheme::Stratified,
            Scheme::Systematic,
            Scheme::Residual,
        ] {
            let r = s.resampler();
            for draws in [vec![0.0; 5], vec![0.999_999_999; 5], vec![0.5; 5]] {
                let mut out = Vec::new();
                r.resample_with(&w, &draws, &mut out);
                assert_eq!(out.len(), 5, "{}", r.name());
                assert!(
                    out.iter().all(|&i| i == 1 || i == 3),
                    "{}: {out:?}",
                    r.name()
                );
            }
        }
    }

    #[test]
    fn a_uniform_that_rounds_up_to_one_stops_at_the_last_positive_weight() {
        // Issue #22's inputs: (u + N − 1)/N with u = 1 − 2⁻⁵³ (which `rand`
        // can draw) rounds to exactly 1.0.
        let u = 1.0 - f64::EPSILON / 2.0;
        let mut out = Vec::new();
        Systematic.resample_with(&[0.0, 0.5, 0.0, 0.5, 0.0], &[u], &mut out);
        assert_eq!(out, vec![1, 1, 3, 3, 3]);
        Systematic.resample_with(&[1.0, 0.0, 0.0], &[u], &mut out);
        assert_eq!(out, vec![0, 0, 0]);
        Stratified.resample_with(&[1.0, 0.0, 0.0], &[u; 3], &mut out);
        assert_eq!(out, vec![0, 0, 0]);
        Stratified.resample_with(&[0.0, 0.5, 0.0, 0.5, 0.0], &[u; 5], &mut out);
        assert_eq!(out, vec![1, 1, 3, 3, 3]);
        let mut cdf = Vec::new();
        cumulative(&[0.0, 0.5, 0.0, 0.5, 0.0], &mut cdf);
        assert_eq!(inverse_cdf(&cdf, 1.0), 3);
    }

    #[test]
    fn weights_short_of_one_do_not_run_off_the_end() {
        // Sum is 1 − 1e-12: a draw above it must still land on a real particle.
        let w = [0.25, 0.25, 0.5 - 1e-12];
        let mut out = Vec::new();
        Multinomial.resample_with(&w, &[0.999_999_999_999_9; 3], &mut out);
        assert_eq!(out, vec![2, 2, 2]);
    }
}
