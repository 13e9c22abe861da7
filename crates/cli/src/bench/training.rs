//! `rewag bench train`: where the time of one training step goes.
//!
//! Each timed step renders its examples on the spot (the training loop
//! renders them ahead on a worker thread) and runs the same
//! [`train_step`] as `rewag train`. The reference is one plain matrix
//! product of the step's FLOPs through the `gemm` crate on every core: the
//! ratio says how far the step is from what this machine computes.

use super::{median, rayon_threads};
use anyhow::{bail, Result};
use burn::tensor::Device;
use clap::Args;
use rewag_net::Model;
use rewag_train::config::TrainConfig;
use rewag_train::loss::Temperature;
use rewag_train::mining::Pool;
use rewag_train::sampling::ExampleSource;
use rewag_train::sampling::StepInput;
use rewag_train::step::{forward_flops, StepTimes};
use rewag_train::trainer::{inference_copy, optimizer, train_step};
use std::path::PathBuf;
use std::time::Instant;

#[derive(Args, Debug)]
pub struct TrainBenchArgs {
    /// The training recipe (TOML) whose step to time.
    #[arg(long)]
    config: PathBuf,
    /// Override the recipe's batch size.
    #[arg(long)]
    batch: Option<usize>,
    /// Override the recipe's number of training cities (fewer build faster;
    /// mining then costs more, as each example scores the pool tiles of its
    /// own city and each city holds more of the pool).
    #[arg(long)]
    cities: Option<usize>,
    /// Timed steps (after one untimed warm-up step); the median is reported.
    #[arg(long, default_value_t = 11)]
    steps: usize,
}

/// The CPU's name and the vector extensions the kernels can use.
pub(crate) fn cpu() -> String {
    let name = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|t| {
            t.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.to_string());
    #[cfg(target_arch = "x86_64")]
    let ext = {
        let mut v = Vec::new();
        if std::arch::is_x86_feature_detected!("avx2") {
            v.push("AVX2");
        }
        if std::arch::is_x86_feature_detected!("fma") {
            v.push("FMA");
        }
        if std::arch::is_x86_feature_detected!("avx512f") {
            v.push("AVX-512");
        }
        v.join(", ")
    };
    #[cfg(not(target_arch = "x86_64"))]
    let ext = String::new();
    format!("{name} ({ext})")
}

/// Milliseconds of one n × n by n × n product through `gemm` on every core
/// (median of `runs`).
fn gemm_ms(n: usize, runs: usize) -> f64 {
    let a = vec![1.0f32; n * n];
    let b = vec![0.5f32; n * n];
    let mut c = vec![0.0f32; n * n];
    super::median_ms(runs, || unsafe {
        // SAFETY: a, b and c are n × n row-major buffers that outlive the call.
        gemm::gemm(
            n,
            n,
            n,
            c.as_mut_ptr(),
            1,
            n as isize,
            false,
            a.as_ptr(),
            1,
            n as isize,
            b.as_ptr(),
            1,
            n as isize,
            0.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::Rayon(0),
        );
    })
}

pub fn run(a: TrainBenchArgs) -> Result<()> {
    if a.steps == 0 {
        bail!("--steps must be at least 1");
    }
    // The step a run takes: of the plain network, whatever the file says
    // of how its weights are used (`TrainConfig::as_trained`).
    let mut cfg = crate::train::load_config(&a.config)?.as_trained();
    if let Some(b) = a.batch {
        if b < 2 {
            bail!("--batch must be at least 2 (in-batch negatives)");
        }
        cfg.batch = b;
    }
    if let Some(c) = a.cities {
        cfg.cities = c.max(1);
    }
    println!("cpu: {}, {} threads", cpu(), rayon_threads());
    let t = Instant::now();
    let source = ExampleSource::open(&cfg)?;
    if cfg.orthophotos {
        println!(
            "{} training cities with their orthophotos: {:.1} s",
            cfg.cities,
            t.elapsed().as_secs_f64()
        );
    }
    let device = Device::flex().autodiff();
    let mut model = Model::initialized(cfg.net.clone(), cfg.conv_init, &device, cfg.seed)?;
    let mut opt = optimizer();
    let mut temperature = Temperature::default();
    let pool = match (&source, cfg.mining_pool > 0) {
        (ExampleSource::Cities(cities), true) => {
            let t = Instant::now();
            let pool = Pool::draw(&inference_copy(&model), cities, &cfg, 0);
            println!(
                "mining pool of {} tiles (once per epoch of {} steps): {:.0} ms",
                cfg.mining_pool,
                cfg.epoch_steps,
                t.elapsed().as_secs_f64() * 1e3
            );
            Some(pool)
        }
        _ => None,
    };
    // The timed steps are the recipe's first ones: their loss decides
    // whether the semi-positive tiles are part of the work.
    let semis = cfg.loss_at(1).uses_semis();
    let flops = 3.0 * forward_flops(&cfg.net, cfg.batch, cfg.anywhere_negatives, semis);
    println!(
        "{}: batch {}, {} anywhere tiles, tiles {}×{} px → {:?}, views {:?}",
        a.config.display(),
        cfg.batch,
        cfg.anywhere_negatives,
        cfg.pairs.tile_px,
        cfg.pairs.tile_px,
        cfg.net.sat_size,
        cfg.net.ground_size
    );
    let (mut render, mut parts) = (Vec::new(), Vec::<StepTimes>::new());
    let mut whole = Vec::new();
    for step in 0..=a.steps {
        let t = Instant::now();
        let input = StepInput::render(&cfg, &source, step)?;
        let r = input.render_seconds;
        let (next, loss, _, times) = train_step(
            &cfg,
            &source,
            pool.as_ref(),
            model,
            &mut opt,
            &mut temperature,
            input,
        );
        model = next;
        if !loss.is_finite() {
            bail!("step {step}: the loss is {loss}");
        }
        if step > 0 {
            render.push(r * 1e3);
            parts.push(times);
            whole.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    let part = |f: fn(&StepTimes) -> f64| median(parts.iter().map(|t| f(t) * 1e3).collect());
    let network: Vec<f64> = whole.iter().zip(&render).map(|(w, r)| w - r).collect();
    let net_ms = median(network);
    let whole_ms = median(whole);
    println!("{:<34} {:>10}", "part of a step", "median ms");
    for (name, ms) in [
        ("render examples and tiles", median(render)),
        ("mine (with the ground pass)", part(|t| t.mining)),
        ("images to tensors", part(|t| t.tensors)),
        ("forward (the rest, loss)", part(|t| t.forward)),
        ("backward", part(|t| t.backward)),
        ("optimizer (Adam)", part(|t| t.optimizer)),
    ] {
        println!("{name:<34} {ms:>10.1}");
    }
    println!("{:<34} {whole_ms:>10.1}", "whole step, rendered inline");
    println!("{:<34} {net_ms:>10.1}", "whole step, rendered ahead");
    let gflops = |ms: f64| flops / (ms * 1e-3) / 1e9;
    println!(
        "FLOPs per step ≈ {:.2} G (3 × forward): {:.1} GFLOP/s rendered ahead, {:.1} inline",
        flops / 1e9,
        gflops(net_ms),
        gflops(whole_ms)
    );
    // The reference: a square product of (about) the same FLOPs.
    let n = ((flops / 2.0).cbrt() / 64.0).round().max(1.0) as usize * 64;
    let ref_flops = 2.0 * (n as f64).powi(3);
    let ref_ms = gemm_ms(n, 5) * flops / ref_flops;
    println!(
        "reference: gemm {n}×{n}×{n} scaled to the step's FLOPs: {ref_ms:.1} ms ({:.1} GFLOP/s); step / reference = {:.1}×",
        gflops(ref_ms),
        net_ms / ref_ms
    );
    println!(
        "steps/s: {:.2} rendered ahead, {:.2} inline",
        1e3 / net_ms,
        1e3 / whole_ms
    );
    // The references render every tile: the same recipe without orthophotos.
    let plain = if cfg.orthophotos {
        let plain_cfg = TrainConfig {
            orthophotos: false,
            ..cfg.clone()
        };
        let plain = ExampleSource::open(&plain_cfg)?;
        render_reference((&cfg, &source), (&plain_cfg, &plain), a.steps)?;
        Some(plain)
    } else {
        None
    };
    if let (Some(pool), ExampleSource::Cities(rendering)) =
        (&pool, plain.as_ref().unwrap_or(&source))
    {
        if cfg.net.heading_bins > 0 {
            mining_reference(&cfg, &source, rendering, pool, &model, a.steps)?;
        }
    }
    Ok(())
}

/// A step's examples with tiles cut from the orthophotos against the
/// reference that renders each tile (the same recipe without
/// `orthophotos`), alternately on the same steps.
fn render_reference(
    cut: (&TrainConfig, &ExampleSource),
    rendering: (&TrainConfig, &ExampleSource),
    steps: usize,
) -> Result<()> {
    let (mut cut_ms, mut rendered_ms) = (Vec::new(), Vec::new());
    for step in 0..steps {
        for ((c, s), times) in [(cut, &mut cut_ms), (rendering, &mut rendered_ms)] {
            times.push(StepInput::render(c, s, step)?.render_seconds * 1e3);
        }
    }
    let (cut_ms, rendered_ms) = (median(cut_ms), median(rendered_ms));
    println!(
        "examples, median ms: {cut_ms:.1} with tiles cut from the orthophotos, {rendered_ms:.1} rendering each tile (the reference): {:.2}×",
        rendered_ms / cut_ms
    );
    Ok(())
}

/// Mining as training does it (each turned negative resampled from the
/// pool's wide render) against the reference that renders each one afresh
/// in `rendering` (the cities without orthophotos), alternately on the
/// same steps' examples.
fn mining_reference(
    cfg: &TrainConfig,
    source: &ExampleSource,
    rendering: &[rewag_world::City],
    pool: &Pool,
    model: &Model,
    steps: usize,
) -> Result<()> {
    use rand::SeedableRng;
    let ExampleSource::Cities(cities) = source else {
        bail!("mining needs the synthetic cities");
    };
    let plain = inference_copy(model);
    let each = pool.rendering_each_negative();
    let (mut turned, mut rendered) = (Vec::new(), Vec::new());
    for step in 0..steps {
        let input = StepInput::render(cfg, source, step)?;
        for (p, c, times) in [
            (pool, cities.as_slice(), &mut turned),
            (&each, rendering, &mut rendered),
        ] {
            let mut batch = input.batch.clone();
            let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(step as u64);
            let t = Instant::now();
            p.mine(&plain, c, &mut batch, cfg, &mut rng);
            times.push(t.elapsed().as_secs_f64() * 1e3);
        }
    }
    let (turned, rendered) = (median(turned), median(rendered));
    println!(
        "mining, median ms: {turned:.1} turning each negative from the pool's wide render, {rendered:.1} rendering it afresh (the reference): {:.2}×",
        rendered / turned
    );
    Ok(())
}
