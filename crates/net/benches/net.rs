//! (a) The per-particle shortcut against the direct per-particle SAFA head
//! at 30,000 particles spread over 300 tiles, VIGOR architecture (VGG-16
//! channels, 8 heads, 4096-d descriptors); the ratio of the two medians is
//! the speed-up. (b) Backbone forward passes: a 1×3×320×160 ground crop and
//! a 1×3×320×320 tile through VGG-16 and through the small backbone.
//! (c) Training's layers on the small backbone's first feature map of a
//! training batch (32 tiles × 16 channels × 64 × 64): forward and backward
//! of the 2 × 2 max-pool, of the 3 × 3 convolution that makes it (from the
//! 32 × 3 × 64 × 64 input, with its ReLU), and of a ReLU alone (the
//! reference: one element-wise pass each way).

use burn::tensor::{Device, Tensor, TensorData};
use criterion::{criterion_group, criterion_main, Criterion};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use rewag_net::backbone::ConvStack;
use rewag_net::shortcut::{similarities, FrameScorer, Headings, ParticlePoses, TileCache};
use rewag_net::{Backbone, ConvInit, Model, NetConfig};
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
        features: noise([c_, p], &mut rng, &device).clamp_min(0.0),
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
        for (what, h, w) in [("ground-320x160", 320, 160), ("tile-320x320", 320, 320)] {
            let x = noise([1, 3, h, w], &mut rng, &device);
            g.bench_function(format!("{name}/{what}"), |b| {
                b.iter(|| black_box(stack.forward(x.clone()).into_data()))
            });
        }
    }
    g.finish();
}

fn training_layers(c: &mut Criterion) {
    use burn::tensor::activation::relu;
    use burn::tensor::module::max_pool2d;
    use burn::tensor::ops::MaxPoolOptions;
    let device = Device::flex().autodiff();
    let mut rng = Pcg64Mcg::seed_from_u64(5);
    let x = noise([32, 16, 64, 64], &mut rng, &device);
    let conv = ConvStack::new(
        &[rewag_net::config::Layer::Conv(16)],
        ConvInit::Torch,
        &device,
        &mut rng,
    );
    let input = noise([32, 3, 64, 64], &mut rng, &device);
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
        "max-pool-2x2/forward+backward",
        &|x| max_pool2d(x, MaxPoolOptions::new([2, 2])),
        &x,
    );
    run(
        "conv-3x3-3-to-16+relu/forward+backward",
        &|x| conv.forward(x),
        &input,
    );
    g.finish();
}

criterion_group!(benches, shortcut_vs_direct, backbones, training_layers);
criterion_main!(benches);
