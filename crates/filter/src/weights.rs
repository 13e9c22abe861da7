//! Log-space weight arithmetic and weighted moments, as free functions.
//!
//! Sums over large clouds are taken in fixed blocks and the block partials
//! added in order, so results do not depend on the number of threads.

use crate::motion::BLOCK;
use rayon::prelude::*;
use rewag_geo::Enu;

/// Below this many particles the work is done on one thread: from two
/// blocks up the blocks go to rayon (the paper's 30,000 particles are
/// four, a frame's weight sums then run on both of this machine's cores).
const PARALLEL_MIN: usize = 2 * BLOCK;

/// f over each fixed block of 0..n, combined with `add` in block order
/// from `zero`: deterministic for any thread count.
fn block_fold<T: Copy + Send>(
    n: usize,
    f: impl Fn(std::ops::Range<usize>) -> T + Sync,
    zero: T,
    add: impl Fn(T, T) -> T,
) -> T {
    let blocks = n.div_ceil(BLOCK);
    let range = |b: usize| b * BLOCK..((b + 1) * BLOCK).min(n);
    if n < PARALLEL_MIN {
        (0..blocks).map(|b| f(range(b))).fold(zero, add)
    } else {
        let partials: Vec<T> = (0..blocks).into_par_iter().map(|b| f(range(b))).collect();
        partials.into_iter().fold(zero, add)
    }
}

/// Σ f(i) over 0..n, in fixed blocks (−0.0, the identity of addition,
/// as the start).
pub(crate) fn block_sum(n: usize, f: impl Fn(std::ops::Range<usize>) -> f64 + Sync) -> f64 {
    block_fold(n, f, -0.0, |a, b| a + b)
}

/// ESS 1/Σwᵢ² of the weights ∝ exp(vᵢ), unnormalized log weights, without
/// writing them: (Σ e^{vᵢ−m})² / Σ e^{2(vᵢ−m)}; 0 when every weight is 0.
pub fn ess_unnormalized(values: impl Fn(usize) -> f64 + Sync, n: usize) -> f64 {
    let m = (0..n).map(&values).fold(f64::NEG_INFINITY, f64::max);
    if m == f64::NEG_INFINITY {
        return 0.0;
    }
    let (s1, s2) = block_fold(
        n,
        |r| {
            r.fold((0.0, 0.0), |(a, b), i| {
                let e = (values(i) - m).exp();
                (a + e, b + e * e)
            })
        },
        (0.0, 0.0),
        |a, b| (a.0 + b.0, a.1 + b.1),
    );
    s1 * s1 / s2
}

/// Largest value, ignoring NaN; −∞ for an empty slice.
pub fn max(values: &[f64]) -> f64 {
    values
        .iter()
        .fold(f64::NEG_INFINITY, |m, &v| if v > m { v } else { m })
}

/// log Σ exp(vᵢ), stable for any dynamic range; −∞ when every value is −∞
/// (or the slice is empty). Inputs must not be NaN or +∞.
pub fn log_sum_exp(values: &[f64]) -> f64 {
    let m = max(values);
    if m == f64::NEG_INFINITY {
        return m;
    }
    let s = block_sum(values.len(), |r| {
        values[r].iter().map(|&v| (v - m).exp()).sum()
    });
    m + s.ln()
}

/// Normalizes log weights in place so that Σ exp = 1; returns the
/// log-normalizer, or `None` (leaving the input as it was) when every weight
/// is zero or one is NaN or +∞.
///
/// The largest weight is taken out first and the normalizer of what is
/// left after it: at large magnitudes (−1e16, where one ulp is 2) the
/// log-normalizer itself is not representable, but the differences are.
pub fn normalize(log_weights: &mut [f64]) -> Option<f64> {
    let m = max(log_weights);
    if !m.is_finite() {
        return None;
    }
    // ln Σ exp(w − m), in [0, ln N] (NaN when a weight is NaN).
    let rest = block_sum(log_weights.len(), |r| {
        log_weights[r].iter().map(|&w| (w - m).exp()).sum()
    })
    .ln();
    if !rest.is_finite() {
        return None;
    }
    let shift = |w: &mut f64| *w = (*w - m) - rest;
    if log_weights.len() >= PARALLEL_MIN {
        log_weights.par_iter_mut().for_each(shift);
    } else {
        log_weights.iter_mut().for_each(shift);
    }
    Some(m + rest)
}

/// Effective sample size 1/Σwᵢ² of normalized log weights.
pub fn ess(log_weights: &[f64]) -> f64 {
    let s = block_sum(log_weights.len(), |r| {
        log_weights[r].iter().map(|&lw| (2.0 * lw).exp()).sum()
    });
    1.0 / s
}

/// Weighted mean position.
pub fn mean(x: &[f64], y: &[f64], log_weights: &[f64]) -> Enu {
    // One pass for both sums (a weight per particle).
    let (mx, my) = block_fold(
        x.len(),
        |r| {
            r.fold((-0.0, -0.0), |(mx, my), i| {
                let w = log_weights[i].exp();
                (mx + w * x[i], my + w * y[i])
            })
        },
        (-0.0, -0.0),
        |a, b| (a.0 + b.0, a.1 + b.1),
    );
    Enu::new(mx, my)
}

/// Weighted RMS distance of the particles from `centre`, metres.
pub fn rms_distance(x: &[f64], y: &[f64], log_weights: &[f64], centre: Enu) -> f64 {
    let s = block_sum(x.len(), |r| {
        r.map(|i| {
            let (dx, dy) = (x[i] - centre.x, y[i] - centre.y);
            log_weights[i].exp() * (dx * dx + dy * dy)
        })
        .sum()
    });
    s.max(0.0).sqrt()
}

/// Weighted circular mean of angles (radians) and their circular standard
/// deviation √(−2 ln R), R the mean resultant length: (mean, spread).
/// The spread is ∞ when the angles cancel out (R = 0).
pub fn circular_mean(angles: &[f64], log_weights: &[f64]) -> (f64, f64) {
    // One pass for both sums (a weight and a sine-cosine per particle).
    let (s, c) = block_fold(
        angles.len(),
        |r| {
            r.fold((0.0, 0.0), |(s, c), i| {
                let w = log_weights[i].exp();
                let (sin, cos) = angles[i].sin_cos();
                (s + w * sin, c + w * cos)
            })
        },
        (-0.0, -0.0),
        |a, b| (a.0 + b.0, a.1 + b.1),
    );
    let r = s.hypot(c).min(1.0);
    let spread = if r > 0.0 {
        (-2.0 * r.ln()).max(0.0).sqrt()
    } else {
        f64::INFINITY
    };
    (rewag_geo::heading::wrap_rad(s.atan2(c)), spread)
}

/// Weighted covariance [[xx, xy], [xy, yy]] about the weighted mean.
pub fn covariance(x: &[f64], y: &[f64], log_weights: &[f64]) -> [[f64; 2]; 2] {
    let m = mean(x, y, log_weights);
    let n = x.len();
    let term = |f: &(dyn Fn(f64, f64) -> f64 + Sync)| {
        block_sum(n, |r| {
            r.map(|i| log_weights[i].exp() * f(x[i] - m.x, y[i] - m.y))
                .sum()
        })
    };
    let xx = term(&|a, _| a * a);
    let xy = term(&|a, b| a * b);
    let yy = term(&|_, b| b * b);
    [[xx, xy], [xy, yy]]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_sum_exp_survives_any_range() {
        assert_eq!(log_sum_exp(&[]), f64::NEG_INFINITY);
        assert_eq!(log_sum_exp(&[f64::NEG_INFINITY; 3]), f64::NEG_INFINITY);
        let v = log_sum_exp(&[-1e308, 0.0, -1e308]);
        assert_eq!(v, 0.0);
        let v = log_sum_exp(&[1000.0, 1000.0]);
        assert!((v - (1000.0 + 2f64.ln())).abs() < 1e-12);
    }

    #[test]
    fn normalize_and_ess() {
        let mut lw = vec![0.0, 0.0, f64::NEG_INFINITY, 0.0];
        normalize(&mut lw).unwrap();
        assert!((ess(&lw) - 3.0).abs() < 1e-12);
        let mut dead = vec![f64::NEG_INFINITY; 4];
        assert_eq!(normalize(&mut dead), None);
        assert!(dead.iter().all(|w| *w == f64::NEG_INFINITY));
    }

    #[test]
    fn normalize_holds_at_any_magnitude() {
        // Issue #22's inputs: the log-normalizer −1e16 + ln 4 is not
        // representable, and −1e308 · 5 summed naively overflows nothing but
        // leaves weights that do not sum to 1.
        for (v, n) in [(-1e16, 4usize), (-1e308, 5), (1e300, 3), (-745.0, 7)] {
            let mut lw = vec![v; n];
            normalize(&mut lw).unwrap();
            let total: f64 = lw.iter().map(|w| w.exp()).sum();
            assert!(
                (total - 1.0).abs() < 1e-12,
                "{v} × {n}: weights sum to {total}"
            );
            assert!(
                (ess(&lw) - n as f64).abs() < 1e-9,
                "{v} × {n}: ESS {}",
                ess(&lw)
            );
        }
        let mut mixed = vec![-1e16, -1e16 - 4.0, f64::NEG_INFINITY];
        normalize(&mut mixed).unwrap();
        let w: Vec<f64> = mixed.iter().map(|w| w.exp()).collect();
        let e4 = (-4.0f64).exp();
        assert!(
            (w[0] - 1.0 / (1.0 + e4)).abs() < 1e-12 && w[2] == 0.0,
            "{w:?}"
        );
        let mut nan = vec![0.0, f64::NAN];
        assert_eq!(normalize(&mut nan), None);
        assert_eq!(normalize(&mut [f64::INFINITY, 0.0]), None);
    }

    #[test]
    fn circular_mean_wraps_through_north() {
        // 350° and 10°, equally weighted: north, not south.
        let lw = [0.5f64.ln(); 2];
        let (m, spread) = circular_mean(&[350f64.to_radians(), 10f64.to_radians()], &lw);
        assert!(rewag_geo::heading::diff_rad(m, 0.0).abs() < 1e-12, "{m}");
        // R = cos 10°: √(−2 ln cos 10°) = 0.17498 rad, close to the 10° spread.
        assert!((spread - 0.174_98).abs() < 1e-5, "{spread}");
        let (_, flat) = circular_mean(&[0.0, std::f64::consts::PI], &lw);
        assert!(flat > 5.0, "opposite headings: {flat}");
    }

    #[test]
    fn block_sum_is_the_same_serial_and_parallel() {
        let n = 3 * PARALLEL_MIN + 17;
        let v: Vec<f64> = (0..n).map(|i| ((i * 7919) % 1000) as f64 * 1e-3).collect();
        let serial: f64 = (0..n.div_ceil(BLOCK))
            .map(|b| v[b * BLOCK..((b + 1) * BLOCK).min(n)].iter().sum::<f64>())
            .sum();
        assert_eq!(block_sum(n, |r| v[r].iter().sum()), serial);
    }
}
