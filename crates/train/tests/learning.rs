//! The trainer learns something that transfers: a few hundred steps on
//! small synthetic cities lift retrieval on a held-out organic city well
//! above chance and above the untrained model.
//!
//! Thresholds (100 tiles of 60 m, 200 queries): chance is 1% for recall@1
//! and 5% for recall@5. After 800 steps the trained model must reach
//! recall@5 ≥ 15% (3× chance) and beat the untrained model's recall@5 by
//! at least 8 points; and the true tile must outscore at least 70% of the
//! other tiles on average (chance 50%; the untrained model's random
//! features already reach about 66%), 8 points more than untrained.

use burn::tensor::Device;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use rewag_net::{Model, NetConfig};
use rewag_train::config::{FirstLoss, TrainConfig};
use rewag_train::eval::{recall, tile_descriptors, Recall};
use rewag_train::pairs::PairConfig;
use rewag_train::trainer::{train, validation_grid};
use rewag_world::{City, CityConfig, Condition, Style};

fn measure(model: &Model, cfg: &TrainConfig) -> Recall {
    let city = City::new(cfg.validation_city).unwrap();
    let grid = validation_grid(&city, cfg.validation_area, cfg.pairs.tiling().unwrap());
    let tiles = tile_descriptors(model, &city, &grid, cfg.pairs.tile_px, 50);
    recall(
        model,
        &city,
        &grid,
        &tiles,
        200,
        cfg.pairs.fov_deg,
        cfg.pairs.ground_size,
        Condition::Sunny,
        rewag_train::eval::ISSUE_OFFSETS,
        &mut Pcg64Mcg::seed_from_u64(77),
    )
}

#[test]
fn a_few_hundred_triplet_steps_lift_held_out_recall_above_chance() {
    lift_held_out_recall(FirstLoss::Triplet);
}

#[test]
fn a_few_hundred_info_nce_steps_lift_held_out_recall_above_chance() {
    lift_held_out_recall(FirstLoss::InfoNce);
}

fn lift_held_out_recall(first_loss: FirstLoss) {
    let dir = tempfile::tempdir().unwrap();
    let mut net = NetConfig::small();
    net.sat_size = [64, 64];
    net.ground_size = [32, 64];
    let cfg = TrainConfig {
        seed: 5,
        net,
        city: CityConfig {
            seed: 61,
            style: Style::Grid,
            size: 1500.0,
            origin: None,
        },
        cities: 4,
        validation_city: CityConfig {
            seed: 62,
            style: Style::Organic,
            size: 1000.0,
            origin: None,
        },
        validation_area: 600.0,
        validation_queries: 0,
        pairs: PairConfig {
            tile_px: 64,
            ground_size: [64, 32],
            ..PairConfig::default()
        },
        batch: 16,
        learning_rate: 1e-3,
        epoch_steps: 200,
        triplet_epochs: 4,
        first_loss,
        trinomial_epochs: 0,
        out: dir.path().join("m.safetensors"),
        ..TrainConfig::default()
    };
    let untrained = Model::new(cfg.net.clone(), &Device::flex(), cfg.seed).unwrap();
    let before = measure(&untrained, &cfg);
    train(&cfg, false, |_| {}).unwrap();
    let trained = Model::load(&cfg.out, Some(&cfg.net), &Device::flex()).unwrap();
    let after = measure(&trained, &cfg);
    eprintln!("{first_loss:?}: before {before:?}\nafter  {after:?}");
    assert_eq!(after.tiles, 100);
    // The truth's gap below the best candidate is a similarity difference.
    assert!(
        after.gap > 0.0 && after.gap < 2.0,
        "gap {} outside (0, 2)",
        after.gap
    );
    assert!(after.r5 >= 0.15, "recall@5 {:.1}% < 15%", 100.0 * after.r5);
    assert!(
        after.beaten >= 0.7 && after.beaten >= before.beaten + 0.08,
        "the true tile beats {:.1}% of the others on average ({:.1}% untrained; chance 50%)",
        100.0 * after.beaten,
        100.0 * before.beaten
    );
    // A view whose true tile is in the bottom half leaves at least half of
    // the others unbeaten, so (Markov) that tail is at most twice the mean
    // share left unbeaten; and it shrinks as the model learns.
    assert!(
        after.bottom_half <= 2.0 * (1.0 - after.beaten) + 1e-9
            && after.bottom_half < before.bottom_half,
        "true tile in the bottom half on {:.1}% of views ({:.1}% untrained), with {:.1}% beaten",
        100.0 * after.bottom_half,
        100.0 * before.bottom_half,
        100.0 * after.beaten
    );
    assert!(
        after.r5 >= before.r5 + 0.08,
        "recall@5 rose only from {:.1}% to {:.1}%",
        100.0 * before.r5,
        100.0 * after.r5
    );
}
