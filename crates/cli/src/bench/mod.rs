//! `rewag bench`: whole-pipeline timings, as medians and as ratios against
//! a reference run in the same process (the criterion benches in each crate
//! time the pieces).

use anyhow::{bail, Result};
use clap::{Args, Subcommand};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rewag_filter::{
    FilterConfig, Initialization, ParticleFilter, ResamplePolicy, Scheme, SimilarityLikelihood,
    SimilarityModel,
};
use rewag_geo::Enu;
use std::hint::black_box;
use std::time::Instant;

mod training;

#[derive(Args, Debug)]
pub struct BenchArgs {
    #[command(subcommand)]
    what: BenchTarget,
}

#[derive(Subcommand, Debug)]
enum BenchTarget {
    /// One full filter step (motion, Gaussian likelihood from precomputed
    /// similarities, normalization, ESS, systematic resampling).
    Filter {
        /// Particle counts to time, comma-separated.
        #[arg(long, value_delimiter = ',', default_value = "30000,1000000")]
        particles: Vec<usize>,
        /// Timed steps per count (the median is reported).
        #[arg(long, default_value_t = 31)]
        steps: usize,
    },
    /// One training step of a recipe, split into its parts (rendering the
    /// examples, mining, tensors, forward, backward, Adam), with its FLOPs
    /// and a reference matrix product of the same FLOPs.
    Train(training::TrainBenchArgs),
}

/// The median of a set of timings.
pub(crate) fn median(mut t: Vec<f64>) -> f64 {
    t.sort_by(f64::total_cmp);
    t[t.len() / 2]
}

/// Median of `runs` timings of `f`, in milliseconds.
pub(crate) fn median_ms(runs: usize, mut f: impl FnMut()) -> f64 {
    f(); // warm-up: buffers allocated, caches filled
    median(
        (0..runs)
            .map(|_| {
                let s = Instant::now();
                f();
                s.elapsed().as_secs_f64() * 1e3
            })
            .collect(),
    )
}

pub fn run(args: BenchArgs) -> Result<()> {
    match args.what {
        BenchTarget::Filter { particles, steps } => bench_filter(&particles, steps),
        BenchTarget::Train(a) => training::run(a),
    }
}

fn bench_filter(counts: &[usize], steps: usize) -> Result<()> {
    if steps == 0 || counts.contains(&0) {
        bail!("--steps and every --particles count must be at least 1");
    }
    println!("threads: {}", rayon_threads());
    println!(
        "{:>10}  {:>12}  {:>16}  {:>8}",
        "particles", "step (ms)", "copy state (ms)", "ratio"
    );
    for &n in counts {
        let mut rng = Pcg64Mcg::seed_from_u64(2);
        let sims: Vec<f32> = (0..n).map(|_| rng.random_range(-0.2..0.9)).collect();
        let config = FilterConfig {
            particles: n,
            resampling: ResamplePolicy {
                scheme: Scheme::Systematic,
                ess_threshold: None,
            },
            seed: 1,
            ..FilterConfig::default()
        };
        let prior = Initialization::Gaussian {
            centre: Enu::new(0.0, 0.0),
            sigma: 900.0,
        };
        let mut pf = ParticleFilter::new(config, prior)?;
        let model = SimilarityModel::Gaussian { sigma: 0.1 };
        let step = median_ms(steps, || {
            pf.predict(Enu::new(20.0, 5.0), 0.0);
            black_box(pf.update(&mut SimilarityLikelihood::new(model, &sims)));
        });
        let copy = median_ms(steps, || {
            black_box(pf.particles().clone());
        });
        println!("{n:>10}  {step:>12.3}  {copy:>16.3}  {:>7.1}×", step / copy);
    }
    Ok(())
}

pub(crate) fn rayon_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get())
}
