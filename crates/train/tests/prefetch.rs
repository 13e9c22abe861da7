//! Rendering steps ahead on a worker thread changes nothing: each step's
//! examples and anywhere tiles, pixels included, are those rendered on the
//! spot, in step order.

use rewag_train::config::TrainConfig;
use rewag_train::pairs::PairConfig;
use rewag_train::sampling::ExampleSource;
use rewag_train::sampling::{batch_digest, Prefetch, StepInput};
use rewag_world::{CityConfig, Style};

/// FNV-1a over the examples' poses and every pixel of their images.
fn content(input: &StepInput) -> u64 {
    let mut h = batch_digest(&input.batch);
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    };
    for (_, e) in &input.batch {
        let tiles = [&e.semi, &e.hard];
        for img in [&e.ground, &e.positive]
            .into_iter()
            .chain(tiles.into_iter().flatten())
        {
            eat(img.as_raw());
        }
    }
    for a in &input.anywhere {
        eat(a.image.as_raw());
        eat(&a.centre.x.to_le_bytes());
    }
    h
}

/// A recipe on small cities with small images.
fn small(batch: usize, tile_px: u32) -> TrainConfig {
    TrainConfig {
        batch,
        city: CityConfig {
            seed: 11,
            style: Style::Grid,
            size: 800.0,
            origin: None,
        },
        pairs: PairConfig {
            tile_px,
            ground_size: [tile_px, tile_px / 2],
            ..PairConfig::default()
        },
        ..TrainConfig::default()
    }
}

#[test]
fn prefetched_steps_equal_steps_rendered_on_the_spot() {
    let cfg = TrainConfig {
        cities: 2,
        anywhere_negatives: 2,
        fancy_pca: 0.1,
        ..small(4, 32)
    };
    let source = ExampleSource::open(&cfg).unwrap();
    let steps = 3..9;
    let direct: Vec<(usize, u64)> = steps
        .clone()
        .map(|s| {
            let input = StepInput::render(&cfg, &source, s).unwrap();
            (input.step, content(&input))
        })
        .collect();
    let ahead: Vec<(usize, u64)> = std::thread::scope(|scope| {
        let prefetch = Prefetch::start(scope, &cfg, &source, steps.clone(), 2);
        steps
            .clone()
            .map(|_| {
                let input = prefetch.next().unwrap().unwrap();
                (input.step, content(&input))
            })
            .collect()
    });
    assert_eq!(direct, ahead);
    // And the digest tells steps apart (the comparison above could not
    // pass with every step alike).
    let mut distinct: Vec<u64> = direct.iter().map(|&(_, d)| d).collect();
    distinct.dedup();
    assert_eq!(distinct.len(), direct.len());
}

#[test]
fn a_dropped_prefetch_stops_its_worker() {
    let cfg = small(2, 16);
    let source = ExampleSource::open(&cfg).unwrap();
    // A million steps: the scope ends only if the worker stops once the
    // receiver is gone.
    std::thread::scope(|scope| {
        let prefetch = Prefetch::start(scope, &cfg, &source, 0..1_000_000, 1);
        assert_eq!(prefetch.next().unwrap().unwrap().step, 0);
    });
}

#[test]
fn tiles_a_recipe_throws_away_are_not_rendered_and_the_rest_is_unchanged() {
    // Semi-positives scored, hard negatives drawn: every tile rendered.
    let every = TrainConfig {
        semi_positive_triplets: true,
        ..small(4, 32)
    };
    // No semi-positive term and mined hard negatives: neither rendered.
    let lean = TrainConfig {
        mining_pool: 16,
        ..small(4, 32)
    };
    let source = ExampleSource::open(&every).unwrap();
    let ExampleSource::Cities(cities) = &source else {
        unreachable!("synthetic recipe")
    };
    for step in [0, 5] {
        let full = StepInput::render(&every, &source, step).unwrap();
        let mut part = StepInput::render(&lean, &source, step).unwrap();
        assert_eq!(batch_digest(&full.batch), batch_digest(&part.batch));
        for ((c, f), (_, p)) in full.batch.iter().zip(&mut part.batch) {
            assert!(f.semi.is_some() && f.hard.is_some());
            assert!(p.semi.is_none() && p.hard.is_none());
            assert_eq!((&f.ground, &f.positive), (&p.ground, &p.positive));
            // Where mining finds no tile, the drawn one is rendered late: the same.
            p.ensure_hard(&cities[*c], &lean.pairs);
            assert_eq!(f.hard, p.hard);
        }
    }
}
