//! One training step of the 128-px north-up recipe
//! (`configs/synthetic-small.toml`, shipped until session 24 and the one
//! docs/performance.md times, on one training city), in parts: rendering
//! a step's examples, and the step itself (mining, forward, backward,
//! Adam) on examples rendered before; `rewag bench train` prints the finer
//! split and the reference.

use burn::tensor::Device;
use criterion::{criterion_group, criterion_main, Criterion};
use rewag_net::Model;
use rewag_train::config::TrainConfig;
use rewag_train::loss::Temperature;
use rewag_train::mining::Pool;
use rewag_train::sampling::ExampleSource;
use rewag_train::sampling::StepInput;
use rewag_train::trainer::{inference_copy, optimizer, train_step};

fn north_up() -> TrainConfig {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/synthetic-small.toml"
    );
    let text = std::fs::read_to_string(path).expect("the north-up recipe");
    let mut cfg: TrainConfig = toml::from_str(&text).expect("the north-up recipe parses");
    cfg.cities = 1;
    cfg
}

fn step(c: &mut Criterion) {
    let cfg = north_up();
    let source = ExampleSource::open(&cfg).unwrap();
    let ExampleSource::Cities(cities) = &source else {
        unreachable!("the shipped recipe trains on synthetic cities")
    };
    let mut model = Some(Model::new(cfg.net.clone(), &Device::flex().autodiff(), 1).unwrap());
    let pool = Pool::draw(&inference_copy(model.as_ref().unwrap()), cities, &cfg, 0);
    let mut opt = optimizer();
    let mut temperature = Temperature::default();
    let mut group = c.benchmark_group("train-step");
    group.sample_size(10);
    let mut s = 0;
    group.bench_function("render-b16", |b| {
        b.iter(|| {
            s += 1;
            StepInput::render(&cfg, &source, s).unwrap()
        })
    });
    group.bench_function("shipped-b16", |b| {
        b.iter_batched(
            || {
                s += 1;
                StepInput::render(&cfg, &source, s).unwrap()
            },
            |input| {
                let m = model.take().unwrap();
                let (m, loss, _, _) = train_step(
                    &cfg,
                    &source,
                    Some(&pool),
                    m,
                    &mut opt,
                    &mut temperature,
                    input,
                );
                model = Some(m);
                loss
            },
            criterion::BatchSize::PerIteration,
        )
    });
    group.finish();
}

criterion_group!(benches, step);
criterion_main!(benches);
