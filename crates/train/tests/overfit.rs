//! Gradients flow end to end: a few Adam steps on one fixed batch of
//! examples drive both losses down (the smallest trainer there is; the full
//! trainer of issue #7 builds on these pieces).

use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::Device;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use rewag_net::{Model, NetConfig};
use rewag_train::loss::Loss;
use rewag_train::loss::Trinomial;
use rewag_train::pairs::{example, ExampleTiles, PairConfig};
use rewag_train::step::{loss, Negatives};
use rewag_world::{City, CityConfig, Style};

fn value(t: burn::tensor::Tensor<1>) -> f32 {
    t.into_data().convert::<f32>().as_slice::<f32>().unwrap()[0]
}

#[test]
fn adam_steps_on_one_batch_lower_both_losses() {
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
