//! The training loop: examples rendered on the fly in parallel, the
//! triplet loss then the trinomial loss, Adam, validation recall on a
//! held-out city, and the final model file.

use crate::eval::{recall, tile_descriptors, Recall};
use crate::loss::Trinomial;
use crate::pairs::{example, PairConfig};
use crate::step::{loss, Loss};
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::Device;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;
use rewag_geo::{Enu, SearchArea, TileGrid};
use rewag_net::{Model, NetConfig};
use rewag_world::{City, CityConfig, Condition, Style};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrainConfig {
    pub seed: u64,
    pub net: NetConfig,
    /// The first city trained on; with `cities` > 1, cities with the next
    /// seeds (alternating grid and organic) are drawn from too.
    pub city: CityConfig,
    pub cities: usize,
    /// The held-out city validated on.
    pub validation_city: CityConfig,
    /// Side of the validation grid's square (metres), centred in the city.
    pub validation_area: f64,
    pub validation_queries: usize,
    pub validation_every: usize,
    pub pairs: PairConfig,
    pub batch: usize,
    pub learning_rate: f64,
    /// Steps with the soft-margin triplet loss, then with the trinomial one
    /// (the paper: 30 + 15 epochs).
    pub triplet_steps: usize,
    pub trinomial_steps: usize,
    pub triplet_alpha: f64,
    pub trinomial: Trinomial,
    /// Fancy PCA strength σ for the ground views (0 = off).
    pub fancy_pca: f64,
    pub out: PathBuf,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            net: NetConfig::small(),
            city: CityConfig {
                seed: 101,
                style: Style::Grid,
                size: 3000.0,
                origin: None,
            },
            cities: 1,
            validation_city: CityConfig {
                seed: 202,
                style: Style::Organic,
                size: 2000.0,
                origin: None,
            },
            validation_area: 1200.0,
            validation_queries: 100,
            validation_every: 200,
            pairs: PairConfig::default(),
            batch: 8,
            learning_rate: 1e-4,
            triplet_steps: 2000,
            trinomial_steps: 1000,
            triplet_alpha: 10.0,
            trinomial: Trinomial::default(),
            fancy_pca: 0.0,
            out: PathBuf::from("models/model.safetensors"),
        }
    }
}

/// What the loop reports as it goes.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    Step {
        step: usize,
        total: usize,
        loss: f32,
        seconds: f64,
    },
    Validation {
        step: usize,
        recall: Recall,
    },
    Saved {
        path: PathBuf,
    },
}

/// A square validation grid of `side` metres centred in the city.
pub fn validation_grid(city: &City, side: f64, tile: f64) -> TileGrid {
    let area = SearchArea::in_frame(
        *city.frame(),
        Enu::new(-side / 2.0, -side / 2.0),
        side,
        side,
    )
    .expect("positive size");
    TileGrid::new(area, tile).expect("grid")
}

/// The model on the plain CPU device, for inference and saving without
/// the autodiff tape.
fn inference_copy(model: &Model) -> Model {
    Model {
        config: model.config.clone(),
        net: model.net.clone(),
        device: Device::flex(),
    }
}

fn validate(model: &Model, cfg: &TrainConfig, val: &City) -> Recall {
    let grid = validation_grid(val, cfg.validation_area, cfg.pairs.tile_side);
    let plain = inference_copy(model);
    let tiles = tile_descriptors(&plain, val, &grid, cfg.pairs.tile_px, 32);
    let mut rng = Pcg64Mcg::seed_from_u64(cfg.seed ^ 0x5eed);
    recall(
        &plain,
        val,
        &grid,
        &tiles,
        cfg.validation_queries,
        cfg.pairs.fov_deg,
        cfg.pairs.ground_size,
        Condition::Sunny,
        &mut rng,
    )
}

/// Trains and saves the model; returns the last validation.
pub fn train(
    cfg: &TrainConfig,
    mut report: impl FnMut(Event),
) -> Result<Option<Recall>, rewag_net::ModelError> {
    let cities: Vec<City> = (0..cfg.cities.max(1) as u64)
        .map(|k| {
            let flip = if cfg.city.style == Style::Grid {
                Style::Organic
            } else {
                Style::Grid
            };
            let style = if k % 2 == 0 { cfg.city.style } else { flip };
            City::new(CityConfig {
                seed: cfg.city.seed + k,
                style,
                ..cfg.city
            })
        })
        .collect::<Result<_, _>>()
        .map_err(|e| rewag_net::ModelError::Config(e.to_string()))?;
    let val =
        City::new(cfg.validation_city).map_err(|e| rewag_net::ModelError::Config(e.to_string()))?;
    let device = Device::flex().autodiff();
    let mut model = Model::new(cfg.net.clone(), &device, cfg.seed)?;
    let mut opt = AdamConfig::new().init();
    let total = cfg.triplet_steps + cfg.trinomial_steps;
    let mut last = None;
    let start = std::time::Instant::now();
    for step in 0..total {
        // Each example has its own generator: the batch is the same for any
        // number of threads.
        let batch: Vec<_> = (0..cfg.batch)
            .into_par_iter()
            .map(|i| {
                let mut rng = Pcg64Mcg::seed_from_u64(
                    cfg.seed
                        .wrapping_mul(1_000_003)
                        .wrapping_add((step * cfg.batch + i) as u64),
                );
                let city = &cities[(step * cfg.batch + i) % cities.len()];
                let mut e = example(city, &cfg.pairs, &mut rng);
                if cfg.fancy_pca > 0.0 {
                    e.ground = crate::fancy_pca::augment(&e.ground, cfg.fancy_pca, &mut rng);
                }
                e
            })
            .collect();
        let which = if step < cfg.triplet_steps {
            Loss::Triplet {
                alpha: cfg.triplet_alpha,
            }
        } else {
            Loss::Trinomial(cfg.trinomial)
        };
        let mut rng = Pcg64Mcg::seed_from_u64(cfg.seed ^ step as u64);
        let l = loss(&model, &batch, which, &mut rng);
        let value = l
            .clone()
            .into_data()
            .convert::<f32>()
            .as_slice::<f32>()
            .expect("f32")[0];
        let grads = GradientsParams::from_grads(l.backward(), &model.net);
        model.net = opt.step(cfg.learning_rate, model.net, grads);
        report(Event::Step {
            step: step + 1,
            total,
            loss: value,
            seconds: start.elapsed().as_secs_f64(),
        });
        if cfg.validation_every > 0 && ((step + 1) % cfg.validation_every == 0 || step + 1 == total)
        {
            let r = validate(&model, cfg, &val);
            report(Event::Validation {
                step: step + 1,
                recall: r,
            });
            last = Some(r);
        }
    }
    if let Some(dir) = cfg.out.parent() {
        std::fs::create_dir_all(dir).map_err(|source| {
            rewag_net::ModelError::Weights(rewag_net::weights::WeightError::Io {
                path: dir.display().to_string(),
                source,
            })
        })?;
    }
    let plain = inference_copy(&model);
    plain.save(&cfg.out)?;
    report(Event::Saved {
        path: cfg.out.clone(),
    });
    Ok(last)
}
