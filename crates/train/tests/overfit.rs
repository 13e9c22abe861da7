//! Gradients flow end to end: a few Adam steps on one fixed batch of
//! examples drive both losses down (the smallest trainer there is; the full
//! trainer of issue #7 builds on these pieces), and a step given the views'
//! ground pass is the step that makes its own.

use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::Device;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use rewag_net::{Model, NetConfig};
use rewag_train::loss::Trinomial;
use rewag_train::loss::{Loss, Temperature};
use rewag_train::pairs::{example, Example, ExampleTiles, PairConfig};
use rewag_train::step::{ground_pass, loss, optimize, Negatives, StepTimes};
use rewag_train::trainer::optimizer;
use rewag_world::{City, CityConfig, Style};

fn value(t: burn::tensor::Tensor<1>) -> f32 {
    t.into_data().convert::<f32>().as_slice::<f32>().unwrap()[0]
}

/// Four examples of a small grid city, the pairs they were made by and a
/// small network for them.
fn fixed_batch() -> (Vec<Example>, PairConfig, NetConfig) {
    let city = City::new(CityConfig {
        seed: 31,
        style: Style::Grid,
        size: 1500.0,
        origin: None,
    })
    .unwrap();
    let mut rng = Pcg64Mcg::seed_from_u64(1);
    let cfg = PairConfig {
        tile_px: 64,
        ground_size: [64, 32],
        ..PairConfig::default()
    };
    let batch: Vec<_> = (0..4)
        .map(|_| example(&city, &cfg, ExampleTiles::ALL, &mut rng))
        .collect();
    let mut config = NetConfig::small();
    config.sat_size = [64, 64];
    config.ground_size = [32, 64];
    (batch, cfg, config)
}

#[test]
fn adam_steps_on_one_batch_lower_both_losses() {
    let (batch, cfg, config) = fixed_batch();
    let device = Device::flex().autodiff();
    for which in [
        Loss::Triplet {
            alpha: 10.0,
            semi_positives: false,
        },
        Loss::Trinomial(Trinomial::default()),
    ] {
        let mut model = Model::new(config.clone(), &device, 2).unwrap();
        let mut opt = AdamConfig::new().init();
        let mut losses = Vec::new();
        for _ in 0..25 {
            // The same negative offsets every step: a fixed objective.
            let mut r = Pcg64Mcg::seed_from_u64(9);
            let l = loss(
                &model,
                &batch,
                &[],
                which,
                Negatives {
                    tile_side: Some(cfg.tile_side),
                    wrong_offset: true,
                    wrong_heading: false,
                    best_offset: false,
                },
                &mut r,
            );
            losses.push(value(l.clone()));
            let grads = GradientsParams::from_grads(l.backward(), &model.net);
            model.net = opt.step(1e-3, model.net, grads);
        }
        let (first, last) = (losses[0], *losses.last().unwrap());
        eprintln!("{which:?}: {first:.4} → {last:.4}");
        assert!(
            last.is_finite() && last < 0.6 * first,
            "{which:?}: loss {first} → {last}"
        );
    }
}

/// The training step passes the batch's views through the ground branch
/// once, for mining and the loss both (`trainer::train_step`): a step given
/// that pass must be the step that makes its own, gradients included.
#[test]
fn a_step_given_the_ground_pass_is_the_step_that_makes_its_own() {
    let (batch, pairs, config) = fixed_batch();
    let device = Device::flex().autodiff();
    let which = Loss::InfoNce { smoothing: 0.1 };
    let negatives = Negatives {
        tile_side: Some(pairs.tile_side),
        wrong_offset: false,
        wrong_heading: false,
        best_offset: false,
    };
    // One Adam step from the same weights, with the pass made inside the
    // step (None) or given to it; returns the loss and every weight after
    // the step.
    let step = |given: bool| {
        let model = Model::new(config.clone(), &device, 2).unwrap();
        let basis = given.then(|| ground_pass(&model, &batch.iter().collect::<Vec<_>>()));
        let (model, loss) = optimize(
            model,
            &mut optimizer(),
            1e-3,
            &batch,
            &[],
            which,
            negatives,
            &mut Temperature::default(),
            basis,
            &mut Pcg64Mcg::seed_from_u64(9),
            &mut StepTimes::default(),
        );
        (loss, model.tensors().tensors)
    };
    let (own_loss, own) = step(false);
    let (given_loss, given) = step(true);
    let before = Model::new(config.clone(), &device, 2)
        .unwrap()
        .tensors()
        .tensors;
    assert!(own_loss.is_finite());
    assert!(
        (own_loss - given_loss).abs() <= 1e-6 * own_loss.abs().max(1.0),
        "loss {own_loss} made in the step, {given_loss} given the pass"
    );
    let mut ground_moved = false;
    for (name, (_, a)) in &own {
        let b = &given[name].1;
        ground_moved |= name.starts_with("ground.") && a != &before[name].1;
        for (k, (a, b)) in a.iter().zip(b).enumerate() {
            assert!(
                (a - b).abs() <= 1e-6,
                "{name}[{k}]: {a} after the step's own pass, {b} given it \
                 (the gradient must flow through the given pass)"
            );
        }
    }
    assert!(
        ground_moved,
        "the step did not move the ground branch: the test shows nothing"
    );
}
