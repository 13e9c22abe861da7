//! One full filter step — motion, likelihood from precomputed per-particle
//! similarities (WAG's Gaussian model), log-sum-exp normalization, ESS and
//! resampling — at the paper's 30,000 particles and at 1,000,000.
//!
//! `systematic+tempering` adds `FilterConfig::tempering_ess` at its worst
//! case. `reference/copy-state` copies the particle state once: the memory floor a
//! step is compared against (the README quotes the ratio).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rewag_filter::{
    FilterConfig, Initialization, ParticleFilter, ResamplePolicy, Scheme, SimilarityLikelihood,
    SimilarityModel,
};
use rewag_geo::Enu;
use std::hint::black_box;

fn filter(n: usize, policy: ResamplePolicy, tempering_ess: Option<f64>) -> ParticleFilter {
    let config = FilterConfig {
        particles: n,
        resampling: policy,
        tempering_ess,
        seed: 1,
        ..FilterConfig::default()
    };
    let prior = Initialization::Gaussian {
        centre: Enu::new(0.0, 0.0),
        sigma: 900.0,
    };
    ParticleFilter::new(config, prior).unwrap()
}

fn bench_step(c: &mut Criterion) {
    let mut group = c.benchmark_group("filter-step");
    group.sample_size(30);
    for n in [30_000usize, 1_000_000] {
        let mut rng = Pcg64Mcg::seed_from_u64(2);
        let sims: Vec<f32> = (0..n).map(|_| rng.random_range(-0.2..0.9)).collect();
        let model = SimilarityModel::Gaussian { sigma: 0.1 };
        let systematic = ResamplePolicy {
            scheme: Scheme::Systematic,
            ess_threshold: None,
        };
        // These similarities are so spread (σ = 0.1) that tempering to an
        // ESS of 50% runs its root search at every step: its worst case.
        for (name, policy, tempering) in [
            ("systematic", systematic, None),
            ("multinomial", ResamplePolicy::rewag(), None),
            ("systematic+tempering", systematic, Some(0.5)),
        ] {
            let mut pf = filter(n, policy, tempering);
            group.bench_with_input(BenchmarkId::new(name, n), &n, |b, _| {
                b.iter(|| {
                    pf.predict(Enu::new(20.0, 5.0), 0.0);
                    let report = pf.update(&mut SimilarityLikelihood::new(model, &sims));
                    black_box(report)
                })
            });
        }
        let pf = filter(n, ResamplePolicy::default(), None);
        group.bench_with_input(BenchmarkId::new("reference/copy-state", n), &n, |b, _| {
            b.iter(|| black_box(pf.particles().clone()))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
