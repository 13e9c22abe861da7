//! (a) The per-particle shortcut against the direct per-particle SAFA head
//! at 30,000 particles spread over 300 tiles, VIGOR architecture (VGG-16
//! channels, 8 heads, 4096-d descriptors); the ratio of the two medians is
//! the speed-up. (b) Backbone forward passes: a 1×3×320×160 ground crop and
//! a 1×3×320×320 tile through VGG-16 and through the small backbone.
//! (c) The small backbone's first block on a training batch (32 tiles,
//! 3 → 16 channels at 64 × 64, 3 × 3 convolution, 2 × 2 max-pool, ReLU),
//! forward and backward: burn's own operations against the fused block
//! (`conv_block`), with a ReLU alone on its 32 × 16 × 64 × 64 feature map
//! as the reference (one element-wise pass each way). (d) The same for
//! inference on VGG-16's second block on a 320 × 160 crop. (e) A training
//! step's tile-branch input with `tile_sector_deg = 60`: 256 tiles of
//! 64 × 64 resampled to 32 × 64 sectors and batched, by
//! `preprocess::tiles` against the same resampling one tile after another.

use burn::tensor::{Device, Tensor, TensorData};
use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rewag_net::backbone::ConvStack;
use rewag_net::conv_block::conv_block;
use rewag_net::preprocess;
use rewag_net::shortcut::{similarities, FrameScorer, Headings, ParticlePoses, TileCache};
use rewag_net::{Backbone, ConvInit, Model, NetConfig, Normalization};
use std::hint::black_box;

fn noise<const D: usize>(shape: [usize; D], rng: &mut Pcg64Mcg, device: &Device) -> Tensor<D> {
    let n: usize = shape.iter().product();
    let v: Vec<f32> = (0..n).map(|_| rng.random_range(-1.7..1.7)).collect();
    Tensor::from_data(TensorData::new(v, shape), device)
}

fn shortcut_vs_direct(c: &mut Criterion) {
    let device = Device::flex();
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    let model = Model::new(NetConfig::vigor(), &device, 1).unwrap();
    let dim = model.config.descriptor_dim();
    let (_, p) = model.config.positions();
    let c_ = model.config.backbone.channels();
    // A frame's features and 300 unit tile descriptors, random.
    let frame = rewag_net::GroundFrame {
        mirrored: Vec::new(),
        features: vec![noise([c_, p], &mut rng, &device).clamp_min(0.0)],
        fov_codes: vec![None],
    };
    let mut tiles: Vec<f32> = (0..300 * dim).map(|_| rng.random_range(0.0..1.0)).collect();
    for t in tiles.chunks_mut(dim) {
        let n = t.iter().map(|v| v * v).sum::<f32>().sqrt();
        t.iter_mut().for_each(|v| *v /= n);
    }
    let n = 30_000;
    let tile_of: Vec<Option<u32>> = (0..n).map(|_| Some(rng.random_range(0..300))).collect();
    let offsets: Vec<[f32; 2]> = (0..n)
        .map(|_| [rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5)])
        .collect();
    let heading = 1.2f32;
    let poses = ParticlePoses {
        tiles: &tile_of,
        offsets: &offsets,
        headings: Headings::Shared(heading),
    };

    let mut g = c.benchmark_group("scoring-30000-particles-300-tiles");
    g.sample_size(10);
    let mut cache = TileCache::default();
    let mut out = vec![0.0f32; n];
    g.bench_function("shortcut/frame-basis", |b| {
        b.iter(|| black_box(FrameScorer::new(model.pose_basis(&frame))))
    });
    let scorer = FrameScorer::new(model.pose_basis(&frame));
    g.bench_function("shortcut/score", |b| {
        b.iter(|| {
            // Per tile: coefficients; per particle: O(d²).
            similarities(
                &scorer,
                &|t| Some(&tiles[t as usize * dim..(t as usize + 1) * dim]),
                &poses,
                &mut cache,
                &mut out,
            );
            black_box(out[0])
        })
    });
    g.bench_function("shortcut", |b| {
        b.iter(|| {
            // Per frame: basis and scorer; per tile: coefficients; per particle: O(d²).
            let scorer = FrameScorer::new(model.pose_basis(&frame));
            similarities(
                &scorer,
                &|t| Some(&tiles[t as usize * dim..(t as usize + 1) * dim]),
                &poses,
                &mut cache,
                &mut out,
            );
            black_box(out[0])
        })
    });
    let enc = model.config.pose;
    g.bench_function("direct", |b| {
        b.iter(|| {
            let mut total = 0.0f32;
            for start in (0..n).step_by(2048) {
                let end = (start + 2048).min(n);
                let u: Vec<[f32; 4]> = (start..end)
                    .map(|i| enc.encode(heading, offsets[i][0], offsets[i][1]))
                    .collect();
                let gd = model
                    .ground_at_poses(&frame, model.pose_tensor(&u))
                    .into_data();
                let gd = gd.as_slice::<f32>().unwrap();
                for (k, i) in (start..end).enumerate() {
                    let t = tile_of[i].unwrap() as usize;
                    total += gd[k * dim..(k + 1) * dim]
                        .iter()
                        .zip(&tiles[t * dim..(t + 1) * dim])
                        .map(|(a, b)| a * b)
                        .sum::<f32>();
                }
            }
            black_box(total)
        })
    });
    g.finish();
}

fn backbones(c: &mut Criterion) {
    let device = Device::flex();
    let mut rng = Pcg64Mcg::seed_from_u64(4);
    let mut g = c.benchmark_group("backbone");
    g.sample_size(10);
    for (name, backbone) in [("vgg16", Backbone::Vgg16), ("small", Backbone::small())] {
        let stack = ConvStack::new(&backbone.layers(), ConvInit::Torch, &device, &mut rng);
        let unfused: Vec<_> = stack.blocks().collect();
        for (what, h, w) in [
            ("ground-128x64", 64, 128),
            ("ground-320x160", 320, 160),
            ("tile-320x320", 320, 320),
        ] {
            let x = noise([1, 3, h, w], &mut rng, &device);
            g.bench_function(format!("{name}/{what}"), |b| {
                b.iter(|| black_box(stack.forward(x.clone()).into_data()))
            });
            // The same weights through burn's own operations (before the fused block).
            g.bench_function(format!("{name}/{what}/burn-ops"), |b| {
                b.iter(|| {
                    let y = unfused.iter().fold(x.clone(), |x, (w, bias, pool)| {
                        burn_block(x, w.clone(), bias.clone(), *pool)
                    });
                    black_box(y.into_data())
                })
            });
        }
    }
    g.finish();
}

/// burn's own conv2d (padding 1) + bias → max-pool 2×2 (when `pool`) →
/// ReLU: what the fused [`conv_block`] replaces.
fn burn_block(x: Tensor<4>, weight: Tensor<4>, bias: Tensor<1>, pool: bool) -> Tensor<4> {
    use burn::tensor::activation::relu;
    use burn::tensor::module::{conv2d, max_pool2d};
    use burn::tensor::ops::{ConvOptions, MaxPoolOptions};
    let options = ConvOptions::new([1, 1], [1, 1], [1, 1], 1);
    let y = conv2d(x, weight, Some(bias), options);
    relu(if pool {
        max_pool2d(y, MaxPoolOptions::new([2, 2]))
    } else {
        y
    })
}

fn training_layers(c: &mut Criterion) {
    use burn::tensor::activation::relu;
    let device = Device::flex().autodiff();
    let mut rng = Pcg64Mcg::seed_from_u64(5);
    let x = noise([32, 16, 64, 64], &mut rng, &device);
    let input = noise([32, 3, 64, 64], &mut rng, &device);
    let weight = noise([16, 3, 3, 3], &mut rng, &device).require_grad();
    let bias = noise([16], &mut rng, &device).require_grad();
    let mut g = c.benchmark_group("training-layer-32x16x64x64");
    g.sample_size(10);
    let mut run = |name: &str, f: &dyn Fn(Tensor<4>) -> Tensor<4>, x: &Tensor<4>| {
        g.bench_function(name, |b| {
            b.iter(|| {
                let x = x.clone().detach().require_grad();
                let y = f(x.clone());
                let grads = y.sum().backward();
                black_box(x.grad(&grads).map(|g| g.into_data()))
            })
        });
    };
    run("relu/forward+backward", &|x| relu(x), &x);
    run(
        "conv-3x3-3-to-16+pool+relu-burn/forward+backward",
        &|x| burn_block(x, weight.clone(), bias.clone(), true),
        &input,
    );
    run(
        "conv-3x3-3-to-16+pool+relu-fused/forward+backward",
        &|x| conv_block(x, weight.clone(), bias.clone(), true),
        &input,
    );
    g.finish();
}

/// VGG-16's second block (64 → 64 channels, then its first pool) on a
/// 320 × 160 ground crop, inference: burn's operations against the fused block.
fn inference_block(c: &mut Criterion) {
    let device = Device::flex();
    let mut rng = Pcg64Mcg::seed_from_u64(6);
    let x = noise([1, 64, 320, 160], &mut rng, &device);
    let weight = noise([64, 64, 3, 3], &mut rng, &device).mul_scalar(0.05);
    let bias = noise([64], &mut rng, &device);
    let mut g = c.benchmark_group("inference-block-1x64x320x160");
    g.sample_size(10);
    g.bench_function("conv-64-to-64+pool+relu-burn", |b| {
        b.iter(|| black_box(burn_block(x.clone(), weight.clone(), bias.clone(), true).into_data()))
    });
    g.bench_function("conv-64-to-64+pool+relu-fused", |b| {
        b.iter(|| black_box(conv_block(x.clone(), weight.clone(), bias.clone(), true).into_data()))
    });
    g.finish();
}

/// The sector recipe's tile-branch input for one training step.
fn tile_sectors(c: &mut Criterion) {
    let device = Device::flex();
    let mut rng = Pcg64Mcg::seed_from_u64(7);
    let tiles: Vec<image::RgbImage> = (0..256)
        .map(|_| image::RgbImage::from_fn(64, 64, |_, _| image::Rgb(rng.random())))
        .collect();
    let refs: Vec<&image::RgbImage> = tiles.iter().collect();
    let config = NetConfig {
        sat_size: [32, 64],
        tile_sector_deg: 60.0,
        heading_bins: 16,
        normalization: Normalization::PerImage,
        ..NetConfig::small()
    };
    let mut g = c.benchmark_group("tile-sectors-256x64px");
    g.sample_size(20);
    g.bench_function("one-after-another", |b| {
        b.iter(|| {
            let sectors: Vec<image::RgbImage> = refs
                .iter()
                .map(|t| preprocess::sector(t, 60.0, config.sat_size))
                .collect();
            let sectors: Vec<&image::RgbImage> = sectors.iter().collect();
            black_box(
                preprocess::batch(&sectors, config.sat_size, config.normalization, &device)
                    .into_data(),
            )
        })
    });
    g.bench_function("preprocess-tiles", |b| {
        b.iter(|| black_box(preprocess::tiles(&refs, &config, &device).into_data()))
    });
    g.finish();
}

criterion_group!(
    benches,
    shortcut_vs_direct,
    backbones,
    training_layers,
    inference_block,
    tile_sectors
);
criterion_main!(benches);
