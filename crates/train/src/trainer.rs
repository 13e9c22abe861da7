//! The training loop: examples rendered ahead on a worker thread
//! ([`crate::sampling`]), hard negatives mined ([`crate::mining`]), the
//! triplet loss then the trinomial loss, Adam, validation recall on a
//! held-out city, and the final model file.

use crate::checkpoint::{self, CheckpointError};
use crate::config::{FirstLoss, TrainConfig};
use crate::ema::Ema;
use crate::eval::{recall, tile_descriptors, Recall};
use crate::loss::Temperature;
use crate::mining::Pool;
use crate::pairs::Example;
use crate::sampling::{batch_digest, seeded, ExampleSource, Prefetch, StepInput};
use crate::step::{ground_pass, optimize, StepTimes};
use burn::optim::{AdamConfig, ModuleOptimizer};
use burn::tensor::{Device, Tensor};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use rewag_geo::{Enu, SearchArea, TileGrid, Tiling};
use rewag_net::Model;
use rewag_world::{City, Condition};
use std::path::{Path, PathBuf};

/// What the loop reports as it goes.
#[derive(Debug, Clone, PartialEq)]
pub enum Event {
    Resumed {
        step: usize,
        path: PathBuf,
    },
    Step {
        step: usize,
        total: usize,
        loss: f32,
        seconds: f64,
        /// A digest of the examples drawn for this step (before mining):
        /// the same step draws the same batch in every run.
        batch: u64,
    },
    Validation {
        step: usize,
        recall: Recall,
    },
    Checkpoint {
        step: usize,
        path: PathBuf,
    },
    /// A usable model file after `step` (`TrainConfig::snapshots`).
    Snapshot {
        step: usize,
        path: PathBuf,
    },
    Saved {
        path: PathBuf,
    },
}

#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("invalid training configuration: {0}")]
    Config(String),
    #[error(transparent)]
    Model(#[from] rewag_net::ModelError),
    #[error(transparent)]
    Checkpoint(#[from] CheckpointError),
    #[error(transparent)]
    Data(#[from] rewag_data::DataError),
}

/// A square validation grid of `side` metres centred in the city.
pub fn validation_grid(city: &City, side: f64, tiling: Tiling) -> TileGrid {
    let area = SearchArea::in_frame(
        *city.frame(),
        Enu::new(-side / 2.0, -side / 2.0),
        side,
        side,
    )
    .expect("positive size");
    TileGrid::with_tiling(area, tiling).expect("grid")
}

/// The optimizer every run uses (Adam, burn's defaults).
pub fn optimizer() -> ModuleOptimizer {
    AdamConfig::new().init()
}

/// The weights of `path` to start from, of the architecture `net` as
/// trained (`NetConfig::as_trained`): a mirrored file holds the same
/// weights as a plain one.
fn init_from(
    path: &Path,
    net: &rewag_net::NetConfig,
    device: &Device,
) -> Result<Model, TrainError> {
    let mut model = Model::load(path, None, device)?;
    if !model.ensemble.is_empty() {
        return Err(rewag_net::ModelError::Ensemble {
            why: format!(
                "{} is an ensemble of {} networks: training starts from one network's weights",
                path.display(),
                model.member_count()
            ),
        }
        .into());
    }
    model.config = model.config.as_trained();
    if model.config != *net {
        let text = |c: &rewag_net::NetConfig| serde_json::to_string(c).expect("config serializes");
        return Err(rewag_net::ModelError::Mismatch {
            path: path.display().to_string(),
            file: text(&model.config),
            asked: text(net),
        }
        .into());
    }
    Ok(model)
}

/// The model on the plain CPU device, for inference and saving without
/// the autodiff tape (its tensors unwrapped: a clone of the training
/// model's would record every operation for a backward pass never taken).
pub fn inference_copy(model: &Model) -> Model {
    use burn::module::Module;
    Model {
        config: model.config.clone(),
        net: model.net.valid(),
        device: Device::flex(),
        similarity_sigma: model.similarity_sigma,
        tiling: model.tiling,
        ensemble: model.ensemble.iter().map(|net| net.valid()).collect(),
    }
}

fn validate(model: &Model, cfg: &TrainConfig, val: &City) -> Recall {
    let tiling = cfg.pairs.tiling().expect("checked when training starts");
    let grid = validation_grid(val, cfg.validation_area, tiling);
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
        crate::eval::ISSUE_OFFSETS,
        &mut rng,
    )
}

/// Trains (resuming from the checkpoint when `resume` and one exists) and
/// saves the model; returns the last validation.
pub fn train(
    cfg: &TrainConfig,
    resume: bool,
    mut report: impl FnMut(Event),
) -> Result<Option<Recall>, TrainError> {
    // Mirroring, the central crop and turn blending are how the weights are
    // used, not how they are trained (`NetConfig::as_trained`): the run sees
    // the plain model, the file says them.
    let usage = cfg.net.clone();
    let plain = cfg.as_trained();
    let cfg = &plain;
    let tiling = cfg.check()?;
    let source = ExampleSource::open(cfg)?;
    let val = City::new(cfg.validation_city).map_err(|e| TrainError::Config(e.to_string()))?;
    out_folder(cfg)?;
    let device = Device::flex().autodiff();
    let ckpt = cfg.checkpoint_dir();
    let fingerprint = cfg.fingerprint();
    let (first, model, mut opt, mut temperature, average) = match resume
        .then(|| checkpoint::load(&ckpt, &fingerprint, &cfg.net, &device))
        .transpose()?
        .flatten()
    {
        Some(r) => {
            report(Event::Resumed {
                step: r.step,
                path: ckpt.clone(),
            });
            (r.step, r.model, r.optimizer, r.temperature, r.ema)
        }
        None => {
            let model = match &cfg.init {
                Some(path) => init_from(path, &cfg.net, &device)?,
                None => Model::initialized(cfg.net.clone(), cfg.conv_init, &device, cfg.seed)?,
            };
            (0, model, optimizer(), Temperature::default(), None)
        }
    };
    let mut ema = cfg
        .ema_decay
        .map(|d| match average {
            Some(avg) => Ok(Ema {
                model: avg,
                decay: d,
            }),
            None if first == 0 => Ok(Ema::new(&model, d)),
            None => Err(CheckpointError::Invalid {
                path: ckpt.display().to_string(),
                why: "the recipe averages the weights (ema_decay) but the checkpoint holds no average".into(),
            }),
        })
        .transpose()?;
    let total = cfg.total_steps();
    let mut last = None;
    let mut pool = None;
    let start = std::time::Instant::now();
    let model = std::thread::scope(|scope| -> Result<Model, TrainError> {
        let mut model = model;
        let prefetch = Prefetch::start(scope, cfg, &source, first..total, PREFETCH_DEPTH);
        for step in first..total {
            let epoch = step / cfg.epoch_steps;
            if let (ExampleSource::Cities(cities), true) = (&source, cfg.mining_pool > 0) {
                if step % cfg.epoch_steps == 0 || pool.is_none() {
                    let plain = inference_copy(&model);
                    pool = Some(Pool::draw(&plain, cities, cfg, epoch));
                }
            }
            let input = prefetch
                .next()
                .expect("the prefetch worker renders every step until dropped")?;
            debug_assert_eq!(input.step, step);
            let (next, value, digest, _) = train_step(
                cfg,
                &source,
                pool.as_ref(),
                model,
                &mut opt,
                &mut temperature,
                input,
            );
            model = next;
            if let Some(ema) = &mut ema {
                ema.update(&model, step);
            }
            report(Event::Step {
                step: step + 1,
                total,
                loss: value,
                seconds: start.elapsed().as_secs_f64(),
                batch: digest,
            });
            if (step + 1) % cfg.epoch_steps == 0 || step + 1 == total {
                if cfg.validation_queries > 0 {
                    let r = validate(ema.as_ref().map_or(&model, |e| &e.model), cfg, &val);
                    report(Event::Validation {
                        step: step + 1,
                        recall: r,
                    });
                    last = Some(r);
                }
                let t = (cfg.first_loss == FirstLoss::InfoNce).then_some(&temperature);
                let avg = ema.as_ref().map(|e| &e.model);
                checkpoint::save(&ckpt, step + 1, &fingerprint, &model, &opt, t, avg)?;
                report(Event::Checkpoint {
                    step: step + 1,
                    path: ckpt.clone(),
                });
            }
            if cfg.snapshots.contains(&(step + 1)) {
                let path = cfg.snapshot_path(step + 1);
                as_saved(&model, ema.as_ref(), &source, tiling, &usage).save(&path)?;
                report(Event::Snapshot {
                    step: step + 1,
                    path,
                });
            }
        }
        Ok(model)
    })?;
    as_saved(&model, ema.as_ref(), &source, tiling, &usage).save(&cfg.out)?;
    report(Event::Saved {
        path: cfg.out.clone(),
    });
    Ok(last)
}

/// The trained weights as a model file holds them: the average when the
/// recipe keeps one, else the current weights off the tape; with the
/// synthetic cities' tiling (VIGOR's tiles are its own) and used as the
/// recipe says.
fn as_saved(
    model: &Model,
    ema: Option<&Ema>,
    source: &ExampleSource,
    tiling: Tiling,
    usage: &rewag_net::NetConfig,
) -> Model {
    let mut trained = ema.map_or_else(|| inference_copy(model), |e| e.model.clone());
    if matches!(source, ExampleSource::Cities(_)) {
        trained.tiling = Some(tiling);
    }
    trained.config = trained.config.used_as(usage);
    trained
}

/// Creates the folder `out` goes in, before the first step.
fn out_folder(cfg: &TrainConfig) -> Result<(), TrainError> {
    if let Some(dir) = cfg.out.parent() {
        std::fs::create_dir_all(dir).map_err(|source| {
            rewag_net::ModelError::Weights(rewag_net::weights::WeightError::Io {
                path: dir.display().to_string(),
                source,
            })
        })?;
    }
    Ok(())
}

/// Steps rendered ahead of the one training.
const PREFETCH_DEPTH: usize = 2;

/// One training step on a rendered input: each example's hard negative
/// mined from `pool` (when given) with the current model, then forward,
/// backward and Adam. Returns the updated model, the loss, the digest of
/// the examples as drawn (before mining) and where the time went.
pub fn train_step(
    cfg: &TrainConfig,
    source: &ExampleSource,
    pool: Option<&Pool>,
    model: Model,
    opt: &mut ModuleOptimizer,
    temperature: &mut Temperature,
    input: StepInput,
) -> (Model, f32, u64, StepTimes) {
    let StepInput {
        step,
        mut batch,
        anywhere,
        ..
    } = input;
    let mut times = StepTimes::default();
    let digest = batch_digest(&batch);
    // The views' pass through the ground branch, on the tape, when mining
    // reads it: the loss then reuses it instead of a second pass.
    let mut basis = None;
    if let Some(pool) = pool {
        let clock = std::time::Instant::now();
        let plain = inference_copy(&model);
        let cities = match source {
            ExampleSource::Cities(cities) => cities.as_slice(),
            _ => &[],
        };
        let rng = &mut seeded(cfg.seed, 3, step as u64);
        if cfg.mirror_examples {
            // Mirroring after mining changes the views the loss sees.
            pool.mine(&plain, cities, &mut batch, cfg, rng);
        } else {
            let examples: Vec<&Example> = batch.iter().map(|(_, e)| e).collect();
            let taped = ground_pass(&model, &examples);
            let values = Tensor::<3>::from_data(taped.clone().into_data(), &plain.device);
            pool.mine_with(&plain, values, cities, &mut batch, cfg, rng);
            basis = Some(taped);
        }
        times.mining = clock.elapsed().as_secs_f64();
    }
    if let ExampleSource::Cities(cities) = source {
        for (c, e) in &mut batch {
            e.ensure_hard(&cities[*c], &cfg.pairs);
        }
    }
    let mut batch: Vec<Example> = batch.into_iter().map(|(_, e)| e).collect();
    if cfg.mirror_examples {
        let mut rng = seeded(cfg.seed, 7, step as u64);
        for e in &mut batch {
            if rand::Rng::random_bool(&mut rng, 0.5) {
                e.mirror();
            }
        }
    }
    let (model, loss) = optimize(
        model,
        opt,
        cfg.learning_rate_at(step),
        &batch,
        &anywhere,
        cfg.loss_at(step),
        cfg.negatives(),
        temperature,
        basis,
        &mut seeded(cfg.seed, 2, step as u64),
        &mut times,
    );
    (model, loss, digest, times)
}

#[cfg(test)]
mod tests {
    use super::TrainConfig;

    /// Training starts from one network's weights: an ensemble file is
    /// refused, naming it, and one of its members is taken.
    #[test]
    fn training_does_not_start_from_an_ensemble() {
        use rewag_net::{Model, NetConfig};
        let device = burn::tensor::Device::flex();
        let dir = tempfile::tempdir().unwrap();
        let one = |seed| Model::new(NetConfig::tiny(), &device, seed).unwrap();
        let (single, pair) = (
            dir.path().join("one.safetensors"),
            dir.path().join("pair.safetensors"),
        );
        one(1).save(&single).unwrap();
        Model::ensemble(vec![one(1), one(2)])
            .unwrap()
            .save(&pair)
            .unwrap();
        let net = NetConfig::tiny();
        assert!(super::init_from(&single, &net, &device).is_ok());
        let err = super::init_from(&pair, &net, &device)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("pair.safetensors is an ensemble of 2 networks"),
            "{err}"
        );
    }

    #[test]
    fn cosine_learning_rate_by_hand() {
        let mut cfg = TrainConfig {
            learning_rate: 1e-3,
            epoch_steps: 5,
            triplet_epochs: 1,
            trinomial_epochs: 1,
            ..TrainConfig::default()
        };
        // Constant without a final rate.
        assert_eq!(cfg.learning_rate_at(0), 1e-3);
        assert_eq!(cfg.learning_rate_at(9), 1e-3);
        // 10 steps: t = step / 9; lr = 1e-5 + 0.99e-3 · (1 + cos πt) / 2.
        cfg.final_learning_rate = Some(1e-5);
        let close = |a: f64, b: f64| (a - b).abs() < 1e-12;
        assert!(close(cfg.learning_rate_at(0), 1e-3));
        assert!(close(cfg.learning_rate_at(3), 1e-5 + 0.99e-3 * 0.75)); // cos(π/3) = ½
        assert!(close(cfg.learning_rate_at(6), 1e-5 + 0.99e-3 * 0.25)); // cos(2π/3) = −½
        assert!(close(cfg.learning_rate_at(9), 1e-5));
        assert!(close(cfg.learning_rate_at(20), 1e-5));
        // Two cycles of 5 steps: t = (step mod 5) / 4, from the top again at 5.
        cfg.learning_rate_cycles = 2;
        for (step, want) in [
            (0, 1e-3),
            (2, 1e-5 + 0.99e-3 * 0.5),
            (4, 1e-5),
            (5, 1e-3),
            (7, 1e-5 + 0.99e-3 * 0.5),
            (9, 1e-5),
            (20, 1e-5),
        ] {
            assert!(
                close(cfg.learning_rate_at(step), want),
                "step {step}: {}",
                cfg.learning_rate_at(step)
            );
        }
    }

    #[test]
    fn learning_rate_cycles_must_divide_the_run_and_anneal() {
        let mut cfg = TrainConfig {
            epoch_steps: 5,
            triplet_epochs: 1,
            trinomial_epochs: 1,
            final_learning_rate: Some(1e-5),
            ..TrainConfig::default()
        };
        for (cycles, annealed) in [(0, true), (3, true), (2, false)] {
            cfg.learning_rate_cycles = cycles;
            cfg.final_learning_rate = annealed.then_some(1e-5);
            let err = cfg.check().unwrap_err().to_string();
            assert!(
                err.contains(&format!("learning_rate_cycles = {cycles}")),
                "{err}"
            );
        }
        cfg.learning_rate_cycles = 2;
        cfg.final_learning_rate = Some(1e-5);
        assert!(cfg.check().is_ok());
    }

    /// For each pool tile: whether road surface lies within `half` metres
    /// (either axis) of its centre, probed every 2 m (roads are wider).
    fn pool_near_roads(cfg: &TrainConfig, half: f64) -> Vec<bool> {
        let cities = crate::sampling::training_cities(cfg).unwrap();
        let model = rewag_net::Model::new(
            rewag_net::NetConfig::tiny(),
            &burn::tensor::Device::flex(),
            1,
        )
        .unwrap();
        let pool = super::Pool::draw(&model, &cities, cfg, 0);
        assert_eq!(pool.tiles.len(), cfg.mining_pool);
        let steps = (half / 2.0) as i32;
        pool.tiles
            .iter()
            .map(|(c, centre, _)| {
                (-steps..=steps).any(|i| {
                    (-steps..=steps).any(|j| {
                        let p = rewag_geo::Enu::new(
                            centre.x + 2.0 * f64::from(i),
                            centre.y + 2.0 * f64::from(j),
                        );
                        crate::pairs::on_road(cities[*c].plan().surface(p))
                    })
                })
            })
            .collect()
    }

    #[test]
    fn bad_views_are_refused_before_any_work() {
        let mut cfg = TrainConfig::default();
        cfg.pairs.fov_range_deg = Some([70.0, 180.0]);
        let err = super::train(&cfg, false, |_| {}).unwrap_err().to_string();
        assert!(
            err.contains("pairs.fov_range_deg") && err.contains("180"),
            "{err}"
        );
        cfg.pairs.fov_range_deg = Some([90.0, 70.0]);
        let err = super::train(&cfg, false, |_| {}).unwrap_err().to_string();
        assert!(err.contains("[min, max]"), "{err}");
        cfg.pairs.fov_range_deg = None;
        cfg.pairs.sun = Some(crate::pairs::SunRange {
            azimuth_deg: [0.0, 360.0],
            elevation_deg: [0.0, 60.0],
        });
        let err = super::train(&cfg, false, |_| {}).unwrap_err().to_string();
        assert!(err.contains("pairs.sun.elevation_deg"), "{err}");
        cfg.pairs.sun = None;
        for bad in [0.0, 0.6, f64::NAN] {
            cfg.pairs.positive_reach = bad;
            let err = super::train(&cfg, false, |_| {}).unwrap_err().to_string();
            assert!(err.contains("pairs.positive_reach"), "{bad}: {err}");
        }
        cfg.pairs.positive_reach = crate::pairs::QUARTER;
        cfg.pairs.conditions.clear();
        let err = super::train(&cfg, false, |_| {}).unwrap_err().to_string();
        assert!(err.contains("pairs.conditions"), "{err}");
        cfg.pairs.conditions = TrainConfig::default().pairs.conditions;
        cfg.pairs.tile_px = cfg.net.tile_px() / 2;
        let err = super::train(&cfg, false, |_| {}).unwrap_err().to_string();
        assert!(
            err.contains("pairs.tile_px = 64") && err.contains("128 px"),
            "{err}"
        );
        cfg.pairs.tile_px = cfg.net.tile_px();
        cfg.orthophotos = true;
        cfg.vigor = Some(crate::config::VigorConfig {
            root: "nowhere".into(),
            corrected: false,
            cross_area: false,
            cities: Vec::new(),
        });
        let err = super::train(&cfg, false, |_| {}).unwrap_err().to_string();
        assert!(err.contains("orthophotos needs"), "{err}");
        cfg.orthophotos = false;
        cfg.vigor = None;
        // The last step is saved as `out`; a snapshot is a step before it.
        for bad in [0, cfg.total_steps()] {
            cfg.snapshots = vec![100, bad];
            let err = super::train(&cfg, false, |_| {}).unwrap_err().to_string();
            assert!(
                err.contains(&format!("snapshots: step {bad} is not between 1 and")),
                "{bad}: {err}"
            );
        }
    }

    #[test]
    fn the_pool_is_near_roads_unless_drawn_anywhere() {
        let mut cfg = TrainConfig {
            mining_pool: 64,
            pairs: crate::pairs::PairConfig {
                tile_px: 16,
                ..Default::default()
            },
            city: rewag_world::CityConfig {
                size: 1200.0,
                ..TrainConfig::default().city
            },
            ..TrainConfig::default()
        };
        // Centred within half a tile (30 m) of a road position...
        let near = pool_near_roads(&cfg, 30.0);
        assert!(near.iter().all(|&n| n), "{near:?}");
        // ...or anywhere: some farther from every road than that.
        cfg.mining_anywhere = true;
        let far = pool_near_roads(&cfg, 30.0).iter().filter(|&&n| !n).count();
        eprintln!("{far} of 64 anywhere tiles farther than 30 m from a road");
        assert!(
            far >= 3,
            "only {far} of 64 anywhere tiles farther than 30 m from a road"
        );
    }
}
