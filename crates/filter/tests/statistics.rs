//! Statistical properties of the resamplers.

use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rewag_filter::Scheme;

const SCHEMES: [Scheme; 4] = [
    Scheme::Multinomial,
    Scheme::Stratified,
    Scheme::Systematic,
    Scheme::Residual,
];

fn weights(n: usize, rng: &mut Pcg64Mcg) -> Vec<f64> {
    // Spread over three orders of magnitude, a few exact zeros.
    let raw: Vec<f64> = (0..n)
        .map(|i| {
            if i % 17 == 3 {
                0.0
            } else {
                (rng.random::<f64>() * 7.0).exp()
            }
        })
        .collect();
    let s: f64 = raw.iter().sum();
    raw.iter().map(|w| w / s).collect()
}

/// Mean offspring count of particle i over R runs equals N·wᵢ within five
/// standard errors of the multinomial count, √(N·wᵢ(1−wᵢ)/R) (the largest
/// variance of the four schemes), plus 1e-9.
#[test]
fn every_resampler_is_unbiased() {
    let mut rng = Pcg64Mcg::seed_from_u64(11);
    let n = 40;
    let runs = 20_000;
    let w = weights(n, &mut rng);
    for scheme in SCHEMES {
        let mut counts = vec![0u64; n];
        let mut out = Vec::new();
        for _ in 0..runs {
            scheme.resampler().resample(&w, &mut rng, &mut out);
            assert_eq!(out.len(), n);
            out.iter().for_each(|&a| counts[a as usize] += 1);
        }
        for i in 0..n {
            let mean = counts[i] as f64 / runs as f64;
            let expect = n as f64 * w[i];
            let se = (n as f64 * w[i] * (1.0 - w[i]) / runs as f64).sqrt();
            assert!(
                (mean - expect).abs() <= 5.0 * se + 1e-9,
                "{scheme:?}: particle {i} mean {mean} vs N·w = {expect} (se {se})"
            );
            if w[i] == 0.0 {
                assert_eq!(counts[i], 0, "{scheme:?} chose a zero-weight particle");
            }
        }
    }
}

#[test]
fn systematic_counts_stay_between_floor_and_ceiling() {
    let mut rng = Pcg64Mcg::seed_from_u64(12);
    for n in [7usize, 100, 1000] {
        let w = weights(n, &mut rng);
        let mut out = Vec::new();
        for _ in 0..500 {
            Scheme::Systematic
                .resampler()
                .resample(&w, &mut rng, &mut out);
            let mut counts = vec![0usize; n];
            out.iter().for_each(|&a| counts[a as usize] += 1);
            for i in 0..n {
                let nw = n as f64 * w[i];
                // Round-off in the cumulative sum can move a boundary by an ulp.
                let (lo, hi) = ((nw - 1e-9).floor() as usize, (nw + 1e-9).ceil() as usize);
                assert!(
                    (lo..=hi).contains(&counts[i]),
                    "n={n}: particle {i} has {} offspring, N·w = {nw}",
                    counts[i]
                );
            }
        }
    }
}

#[test]
fn residual_keeps_the_deterministic_copies() {
    let mut rng = Pcg64Mcg::seed_from_u64(13);
    let n = 200;
    let w = weights(n, &mut rng);
    let mut out = Vec::new();
    for _ in 0..200 {
        Scheme::Residual
            .resampler()
            .resample(&w, &mut rng, &mut out);
        let mut counts = vec![0usize; n];
        out.iter().for_each(|&a| counts[a as usize] += 1);
        for i in 0..n {
            assert!(counts[i] >= (n as f64 * w[i]).floor() as usize);
        }
    }
}
