//! Per-frame latency of localization at the paper's 30,000 particles,
//! split as `DESIGN.md` §8 budgets it: the ground backbone (once per
//! frame), the shortcut (tile lookup and a dot product per particle) and
//! the filter (motion, weights, resampling, estimate), plus the whole
//! `Localizer::step`. The shipped model (`models/synthetic-bins16-120m.safetensors`,
//! or the model file `REWAG_BENCH_MODEL` names, to compare two in one
//! session) over a 1.8 km synthetic city, on the tiles the model was
//! trained on (the shipped one's: 120 m every 60 m, 900 tiles).
//!
//! `shortcut/half-stride` scores the same particles against a database of
//! the same tiles centred every half stride (four times the tiles:
//! `TileGrid::with_stride`).
//!
//! `shortcut/per-particle-headings` and `whole-step/no-compass` are the
//! same with a heading per particle (`--no-compass`): each particle's pose
//! encoding takes its own sine and cosine. `…/default-particles` runs on
//! the cloud `localize --no-compass` gives the model by default
//! (`Compass::default_particles`: 60,000 for a heading-bins model).
//!
//! `reference/copy-particles` copies the particle state once: the memory
//! floor the README's ratios are taken against.
//!
//! The model is used as its file says: mirrored, and with its turns
//! blended (`NetConfig::turn_blend`) when it asks for them.

use burn::tensor::Device;
use criterion::{criterion_group, criterion_main, Criterion};
use rewag_data::sources::CitySource;
use rewag_db::{build, BuildOptions};
use rewag_filter::{
    FilterConfig, Initialization, MeasurementModel, ParticleFilter, SimilarityLikelihood,
    SimilarityModel,
};
use rewag_geo::{Enu, Odometry, TileGrid, VehicleMotion};
use rewag_localize::{Buffers, Compass, FrameInput, Localizer, LocalizerConfig, TileMeasurement};
use rewag_net::Model;
use rewag_world::{Camera, City, CityConfig, Condition, Style};
use std::hint::black_box;
use std::path::Path;

const PARTICLES: usize = 30_000;

fn bench_frame(c: &mut Criterion) {
    let path = std::env::var_os("REWAG_BENCH_MODEL").map_or_else(
        || {
            Path::new(env!("CARGO_MANIFEST_DIR"))
                .join("../../models/synthetic-bins16-120m.safetensors")
        },
        std::path::PathBuf::from,
    );
    let model = Model::load(&path, None, &Device::flex())
        .unwrap_or_else(|e| panic!("the bench needs a model, {}: {e}", path.display()));
    let city = City::new(CityConfig {
        seed: 7,
        style: Style::Grid,
        size: 1800.0,
        origin: None,
    })
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    // The tiles the model was trained on (the shipped one: 120 m every
    // 60 m), every stride metres.
    let tiling = model.tiling_or_paper();
    let database = |stride: f64, name: &str| {
        build(
            &dir.path().join(name),
            &model,
            &mut CitySource { city: &city },
            TileGrid::with_stride(*city.area(), tiling.side, stride).unwrap(),
            BuildOptions {
                tile_px: model.config.tile_px(),
                batch: 64,
            },
            |_| {},
        )
        .unwrap()
    };
    let db = database(tiling.stride, "db.safetensors");
    let half_stride = database(tiling.stride / 2.0, "half-stride.safetensors");
    let [h, w] = model.config.ground_size;
    let image = city.view(
        &Camera::street(Enu::new(0.0, 0.0), 0.3, 90.0, w as u32, h as u32),
        Condition::Sunny,
    );
    let config = LocalizerConfig {
        filter: FilterConfig {
            particles: PARTICLES,
            seed: 1,
            ..FilterConfig::default()
        },
        ..LocalizerConfig::default()
    };
    let prior = Initialization::Gaussian {
        centre: Enu::new(0.0, 0.0),
        sigma: 400.0,
    };
    let mut loc = Localizer::new(&model, &db, &config, prior.clone()).unwrap();
    let scorer = loc.scorer(&image);

    let mut group = c.benchmark_group("frame");
    group.sample_size(30);
    group.bench_function("backbone", |b| b.iter(|| black_box(loc.scorer(&image))));
    let pf = ParticleFilter::new(config.filter.clone(), prior.clone()).unwrap();
    let particles = pf.particles().clone();
    let mut buffers = Buffers::default();
    let mut out = vec![0.0; PARTICLES];
    for (name, db) in [("shortcut", &db), ("shortcut/half-stride", &half_stride)] {
        group.bench_function(name, |b| {
            b.iter(|| {
                let mut m = TileMeasurement::new(
                    db,
                    &scorer,
                    Some(0.3),
                    SimilarityModel::Gaussian { sigma: 0.1 },
                    &mut buffers,
                );
                m.blend_turns = model.config.turn_blend;
                m.log_likelihoods(&particles, &mut out);
                black_box(&out);
            })
        });
    }
    // Without a compass every particle is scored at its own heading.
    let mut own = particles.clone();
    own.heading = Some(
        (0..PARTICLES)
            .map(|i| (i as f64 * 0.618).rem_euclid(std::f64::consts::TAU))
            .collect(),
    );
    for (name, db) in [
        ("shortcut/per-particle-headings", &db),
        ("shortcut/per-particle-headings/half-stride", &half_stride),
    ] {
        group.bench_function(name, |b| {
            b.iter(|| {
                let mut m = TileMeasurement::new(
                    db,
                    &scorer,
                    None,
                    SimilarityModel::Gaussian { sigma: 0.1 },
                    &mut buffers,
                );
                m.blend_turns = model.config.turn_blend;
                m.log_likelihoods(&own, &mut out);
                black_box(&out);
            })
        });
    }
    // The filter bench scores the plain database's similarities.
    TileMeasurement::new(
        &db,
        &scorer,
        Some(0.3),
        SimilarityModel::Gaussian { sigma: 0.1 },
        &mut buffers,
    )
    .log_likelihoods(&particles, &mut out);
    let sims = buffers.similarities.clone();
    let mut pf = ParticleFilter::new(config.filter.clone(), prior.clone()).unwrap();
    group.bench_function("filter", |b| {
        b.iter(|| {
            pf.predict(Enu::new(20.0, 5.0), 0.0);
            let r = pf.update(&mut SimilarityLikelihood::new(
                SimilarityModel::Gaussian { sigma: 0.1 },
                &sims,
            ));
            black_box((r, pf.estimate()))
        })
    });
    let frame = FrameInput {
        image: image.clone(),
        time: 0.0,
        odometry: Odometry::Enu(Enu::new(20.0, 5.0)),
        heading: Some(0.3),
        truth: None,
    };
    group.bench_function("whole-step", |b| {
        b.iter(|| black_box(loc.step(&frame).unwrap()))
    });
    let no_compass = LocalizerConfig {
        compass: Compass::Absent,
        ..config.clone()
    };
    let mut loc_nc = Localizer::new(&model, &db, &no_compass, prior.clone()).unwrap();
    let frame_nc = FrameInput {
        odometry: Odometry::Vehicle(VehicleMotion {
            forward: 20.0,
            left: 0.0,
            yaw: 0.05,
        }),
        heading: None,
        ..frame.clone()
    };
    group.bench_function("whole-step/no-compass", |b| {
        b.iter(|| black_box(loc_nc.step(&frame_nc).unwrap()))
    });
    // The overlapping grid that no-compass localization wants (docs/live-vehicle.md).
    let mut loc_nc_half = Localizer::new(&model, &half_stride, &no_compass, prior.clone()).unwrap();
    group.bench_function("whole-step/no-compass/half-stride", |b| {
        b.iter(|| black_box(loc_nc_half.step(&frame_nc).unwrap()))
    });
    let mut wide = no_compass.clone();
    wide.filter.particles = Compass::Absent.default_particles(model.config.turns());
    let mut loc_wide = Localizer::new(&model, &half_stride, &wide, prior.clone()).unwrap();
    group.bench_function("whole-step/no-compass/half-stride/default-particles", |b| {
        b.iter(|| black_box(loc_wide.step(&frame_nc).unwrap()))
    });
    group.bench_function("reference/copy-particles", |b| {
        b.iter(|| black_box(particles.clone()))
    });
    group.finish();
}

criterion_group!(benches, bench_frame);
criterion_main!(benches);
