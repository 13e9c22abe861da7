//! The training loop: examples rendered ahead on a worker thread
//! ([`crate::sampling`]), hard negatives mined ([`crate::mining`]), the
//! triplet loss then the trinomial loss, Adam, validation recall on a
//! held-out city, and the final model file.

use crate::augment::Photometric;
use crate::checkpoint::{self, CheckpointError};
use crate::ema::Ema;
use crate::eval::{recall, tile_descriptors, Recall};
use crate::loss::Trinomial;
use crate::mining::Pool;
use crate::pairs::{Example, PairConfig, VigorExamples};
use crate::sampling::{batch_digest, seeded, Prefetch, StepInput};
use crate::step::{optimize, Loss, Negatives, StepTimes, Temperature};
use burn::optim::{AdamConfig, ModuleOptimizer};
use burn::tensor::Device;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use rewag_geo::{Enu, SearchArea, TileGrid, Tiling};
use rewag_net::{ConvInit, Model, NetConfig};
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
    pub pairs: PairConfig,
    pub batch: usize,
    /// Side (metres) of the square a batch's examples are drawn from, around
    /// a random road position of its city; 0: anywhere in the city. A small
    /// square makes the in-batch negatives neighbouring places, which the
    /// network must tell apart as the particles in nearby tiles must be.
    pub batch_area: f64,
    /// Add each positive tile at a wrong in-tile offset as a negative
    /// (pose-aware models; see `step::Negatives::wrong_offset`).
    pub wrong_offset_negatives: bool,
    /// Add each positive tile at a wrong heading as a negative (models with
    /// a heading input; see `step::Negatives::wrong_heading`).
    pub wrong_heading_negatives: bool,
    /// Score each negative tile at the best of a 3 × 3 grid of offsets
    /// (pose-aware models; see `step::Negatives::best_offset`).
    pub best_offset_negatives: bool,
    /// In the triplet epochs, also use each semi-positive tile, at the
    /// pose's true offset in it, as a positive: a database's true tile holds
    /// the pose anywhere in it, not only within T/4 of its centre, and a
    /// pose-aware model told the offset can match it there (the paper's
    /// trinomial loss gives semi-positives their own, lower margin instead).
    /// (Left out of the serialized config when false, so that checkpoints
    /// of recipes without it keep their fingerprint.)
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub semi_positive_triplets: bool,
    /// Tiles per batch centred anywhere in its city, road or not, each a
    /// negative for every example (see `pairs::AnywhereTile`); synthetic
    /// cities only. 0: every negative is centred near a road.
    pub anywhere_negatives: usize,
    pub learning_rate: f64,
    /// How the fresh model's convolutions are drawn (not with `init`).
    /// (Left out of the serialized config at PyTorch's default, so that
    /// earlier checkpoints keep their fingerprint.)
    #[serde(skip_serializing_if = "is_torch_init")]
    pub conv_init: ConvInit,
    /// With a value, the learning rate falls from `learning_rate` at the
    /// first step to this at the last along a half cosine; without, it is
    /// constant.
    pub final_learning_rate: Option<f64>,
    /// With a value d in (0, 1), the model validated and saved is an
    /// exponential moving average of the weights with decay d
    /// ([`crate::ema`]); without, the last step's weights. (Left out of the
    /// serialized config when absent, so that earlier checkpoints keep
    /// their fingerprint.)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub ema_decay: Option<f64>,
    /// Steps per epoch: the unit of validation, checkpoints and mining.
    pub epoch_steps: usize,
    /// Epochs with the soft-margin triplet loss (or `first_loss`), then with the trinomial
    /// one (the paper: 30 + 15).
    pub triplet_epochs: usize,
    pub trinomial_epochs: usize,
    pub triplet_alpha: f64,
    /// The loss of the first `triplet_epochs`: the paper's soft-margin
    /// triplet, or symmetric InfoNCE over the batch (Sample4Geo) with a
    /// learnt temperature. (Left out of the serialized config when the
    /// triplet, so that earlier checkpoints keep their fingerprint.)
    #[serde(skip_serializing_if = "FirstLoss::is_triplet")]
    pub first_loss: FirstLoss,
    /// InfoNCE's label smoothing (Sample4Geo: 0.1).
    #[serde(skip_serializing_if = "is_default_smoothing")]
    pub label_smoothing: f64,
    pub trinomial: Trinomial,
    /// Fancy PCA strength σ for the ground views (0 = off).
    pub fancy_pca: f64,
    /// Photometric augmentation of the ground views (off by default; left
    /// out of the serialized config when off, so that earlier checkpoints
    /// keep their fingerprint).
    #[serde(skip_serializing_if = "Photometric::is_off")]
    pub photometric: Photometric,
    /// Tiles in the hard-negative pool, drawn anew and described by the
    /// current model at the start of each epoch; each example's hard
    /// negative is the pool tile it scores highest among those that do not
    /// contain its pose. 0: a random tile one to two sides away instead.
    pub mining_pool: usize,
    /// Draw the pool's tiles anywhere in the cities (as
    /// `anywhere_negatives`) instead of centred within half a tile of a road.
    pub mining_anywhere: bool,
    /// With heading bins: describe each pool tile in every turn of the
    /// model, and mine each example's negative by its score against the
    /// tile in the example's own turn, as the database scores it; without
    /// this, by the score of the north-up tile, which a binned model only
    /// ever sees for headings near north. Costs one tile description per
    /// turn and pool tile each epoch. (Left out of the serialized config
    /// when false.)
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub mining_turns: bool,
    /// Render each training city's overhead imagery once
    /// (`City::keep_orthophoto`, a few seconds per city) and cut the
    /// positive and pool tiles from it instead of rendering each: their
    /// centres move to its pixel grid, within half a pixel of where they
    /// were drawn, and the images are the ones the renderer gives there.
    /// Synthetic cities only. (Left out of the serialized config when
    /// false, so that earlier checkpoints keep their fingerprint.)
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub orthophotos: bool,
    pub out: PathBuf,
    /// A model file to start from instead of a fresh initialization (fine-
    /// tuning); its architecture must be `net`.
    pub init: Option<PathBuf>,
    /// Checkpoint folder (default: `out` with the extension `.ckpt`).
    pub checkpoint: Option<PathBuf>,
    /// Train on a VIGOR dataset instead of the synthetic cities (validation
    /// stays on the synthetic validation city; no pool mining).
    pub vigor: Option<VigorConfig>,
}

/// Where a VIGOR dataset is and which of its training splits to use.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VigorConfig {
    pub root: PathBuf,
    /// SliceMatch's corrected labels.
    #[serde(default)]
    pub corrected: bool,
    /// Same-area over `cities`, or cross-area (NewYork and Seattle).
    #[serde(default)]
    pub cross_area: bool,
    #[serde(default)]
    pub cities: Vec<String>,
}

/// The loss of a recipe's first epochs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FirstLoss {
    #[default]
    Triplet,
    InfoNce,
}

impl FirstLoss {
    fn is_triplet(&self) -> bool {
        *self == Self::Triplet
    }
}

const DEFAULT_SMOOTHING: f64 = 0.1;

fn is_torch_init(i: &ConvInit) -> bool {
    *i == ConvInit::Torch
}

fn is_default_smoothing(s: &f64) -> bool {
    *s == DEFAULT_SMOOTHING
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
            pairs: PairConfig::default(),
            batch: 16,
            batch_area: 0.0,
            wrong_offset_negatives: false,
            wrong_heading_negatives: false,
            best_offset_negatives: false,
            orthophotos: false,
            mining_turns: false,
            semi_positive_triplets: false,
            anywhere_negatives: 0,
            learning_rate: 1e-3,
            conv_init: ConvInit::Torch,
            final_learning_rate: None,
            ema_decay: None,
            epoch_steps: 200,
            triplet_epochs: 30,
            trinomial_epochs: 15,
            triplet_alpha: 10.0,
            first_loss: FirstLoss::Triplet,
            label_smoothing: DEFAULT_SMOOTHING,
            trinomial: Trinomial::default(),
            fancy_pca: 0.0,
            photometric: Photometric::default(),
            mining_pool: 0,
            mining_anywhere: false,
            out: PathBuf::from("models/model.safetensors"),
            init: None,
            checkpoint: None,
            vigor: None,
        }
    }
}

impl TrainConfig {
    pub fn total_steps(&self) -> usize {
        (self.triplet_epochs + self.trinomial_epochs) * self.epoch_steps
    }

    /// The learning rate of `step` (0-based; see `final_learning_rate`), a
    /// function of the step alone so that a resumed run follows it exactly.
    pub fn learning_rate_at(&self, step: usize) -> f64 {
        match self.final_learning_rate {
            None => self.learning_rate,
            Some(last) => {
                let span = self.total_steps().saturating_sub(1).max(1) as f64;
                let t = (step as f64 / span).min(1.0);
                last + (self.learning_rate - last) * 0.5 * (1.0 + (std::f64::consts::PI * t).cos())
            }
        }
    }

    /// The loss of step `step` (0-based): triplet, then trinomial.
    pub fn loss_at(&self, step: usize) -> Loss {
        if step / self.epoch_steps.max(1) < self.triplet_epochs {
            match self.first_loss {
                FirstLoss::Triplet => Loss::Triplet {
                    alpha: self.triplet_alpha,
                    semi_positives: self.semi_positive_triplets,
                },
                FirstLoss::InfoNce => Loss::InfoNce {
                    smoothing: self.label_smoothing,
                },
            }
        } else {
            Loss::Trinomial(self.trinomial)
        }
    }

    /// The negatives every step of this recipe scores.
    pub fn negatives(&self, source: &ExampleSource) -> Negatives {
        Negatives {
            tile_side: matches!(source, ExampleSource::Cities(_)).then_some(self.pairs.tile_side),
            wrong_offset: self.wrong_offset_negatives,
            wrong_heading: self.wrong_heading_negatives,
            best_offset: self.best_offset_negatives,
        }
    }

    pub fn checkpoint_dir(&self) -> PathBuf {
        self.checkpoint
            .clone()
            .unwrap_or_else(|| self.out.with_extension("ckpt"))
    }

    /// A fingerprint of everything that shapes the run (not where it is
    /// written): a checkpoint resumes only the run that wrote it.
    pub fn fingerprint(&self) -> String {
        let mut c = self.clone();
        c.out = PathBuf::new();
        c.checkpoint = None;
        let text = serde_json::to_string(&c).expect("config serializes");
        let h = text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        });
        format!("{h:016x}")
    }
}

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

/// Where training examples come from.
pub enum ExampleSource {
    Cities(Vec<City>),
    Vigor(VigorExamples),
}

impl ExampleSource {
    pub fn open(cfg: &TrainConfig) -> Result<Self, TrainError> {
        Ok(match &cfg.vigor {
            None => {
                let mut cities = training_cities(cfg)?;
                if cfg.orthophotos {
                    use rayon::prelude::*;
                    let (side, px) = (cfg.pairs.tile_side, cfg.pairs.tile_px);
                    cities
                        .par_iter_mut()
                        .for_each(|c| c.keep_orthophoto(side, px, Condition::Sunny));
                }
                Self::Cities(cities)
            }
            Some(_) if cfg.orthophotos => {
                return Err(TrainError::Config(
                    "orthophotos needs the synthetic cities (a VIGOR dataset brings its own tiles)"
                        .into(),
                ))
            }
            Some(v) => {
                let cities: Vec<&str> = v.cities.iter().map(String::as_str).collect();
                let protocol = if v.cross_area {
                    rewag_data::vigor::Protocol::CrossArea
                } else {
                    rewag_data::vigor::Protocol::SameArea
                };
                Self::Vigor(VigorExamples::open(
                    rewag_data::vigor::Vigor::new(&v.root, v.corrected),
                    protocol,
                    &cities,
                )?)
            }
        })
    }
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

/// The training cities: `cfg.city` and the next seeds, alternating style.
pub fn training_cities(cfg: &TrainConfig) -> Result<Vec<City>, TrainError> {
    (0..cfg.cities.max(1) as u64)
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
            .map_err(|e| TrainError::Config(e.to_string()))
        })
        .collect()
}

/// Trains (resuming from the checkpoint when `resume` and one exists) and
/// saves the model; returns the last validation.
pub fn train(
    cfg: &TrainConfig,
    resume: bool,
    mut report: impl FnMut(Event),
) -> Result<Option<Recall>, TrainError> {
    if cfg.epoch_steps == 0 || cfg.batch < 2 {
        return Err(TrainError::Config(
            "epoch_steps must be ≥ 1 and batch ≥ 2 (in-batch negatives)".into(),
        ));
    }
    for (field, lr) in [
        ("learning_rate", Some(cfg.learning_rate)),
        ("final_learning_rate", cfg.final_learning_rate),
    ] {
        if let Some(lr) = lr.filter(|lr| !(lr.is_finite() && *lr > 0.0)) {
            return Err(TrainError::Config(format!(
                "{field} must be a positive number, got {lr}"
            )));
        }
    }
    if let Some(d) = cfg.ema_decay.filter(|d| !(*d > 0.0 && *d < 1.0)) {
        return Err(TrainError::Config(format!(
            "ema_decay must be between 0 and 1 (e.g. 0.999), got {d}"
        )));
    }
    let range = cfg.pairs.fov_range_deg.unwrap_or([cfg.pairs.fov_deg; 2]);
    for (field, fov) in [
        ("pairs.fov_deg", cfg.pairs.fov_deg),
        ("pairs.fov_range_deg", range[0]),
        ("pairs.fov_range_deg", range[1]),
    ] {
        // Written so that NaN is refused too.
        if !(fov > 0.0 && fov < 180.0) {
            return Err(TrainError::Config(format!(
                "{field} must be between 0 and 180 degrees, got {fov}"
            )));
        }
    }
    if range[0] > range[1] {
        return Err(TrainError::Config(format!(
            "pairs.fov_range_deg is [min, max], got [{}, {}]",
            range[0], range[1]
        )));
    }
    let reach = cfg.pairs.positive_reach;
    // Written so that NaN is refused too.
    if !(reach > 0.0 && reach <= 0.5) {
        return Err(TrainError::Config(format!(
            "pairs.positive_reach must be in (0, 0.5] (a fraction of the tile side; beyond ½ the tile would not hold the pose), got {reach}"
        )));
    }
    let tiling = cfg
        .pairs
        .tiling()
        .map_err(|e| TrainError::Config(format!("pairs.tile_side / pairs.tile_stride: {e}")))?;
    if cfg.pairs.tile_stride.is_some() {
        let want = tiling.stride / (2.0 * tiling.side);
        if (reach - want).abs() > 1e-3 {
            return Err(TrainError::Config(format!(
                "with pairs.tile_stride = {} m, pairs.positive_reach must be tile_stride / (2 × tile_side) = {want:.4} (a database's nearest tile centre is within half a stride of the pose), got {reach}",
                tiling.stride
            )));
        }
    }
    cfg.photometric.validate().map_err(TrainError::Config)?;
    if let Some(sun) = &cfg.pairs.sun {
        sun.validate().map_err(TrainError::Config)?;
    }
    if cfg.pairs.conditions.is_empty() {
        return Err(TrainError::Config(
            "pairs.conditions is empty: name at least one of sunny, overcast, dusk".into(),
        ));
    }
    let source = ExampleSource::open(cfg)?;
    // Rendered tiles of another side would be resized on the way in, so the
    // model would train on images a database (at `tile_px()`) never shows.
    let renders_tiles = matches!(source, ExampleSource::Cities(_)) || cfg.validation_queries > 0;
    if renders_tiles && cfg.pairs.tile_px != cfg.net.tile_px() {
        return Err(TrainError::Config(format!(
            "pairs.tile_px = {} but the network's tiles are {} px (net.sat_size = {:?}): set them equal",
            cfg.pairs.tile_px,
            cfg.net.tile_px(),
            cfg.net.sat_size
        )));
    }
    if cfg.anywhere_negatives > 0 && !matches!(source, ExampleSource::Cities(_)) {
        return Err(TrainError::Config(
            "anywhere_negatives needs the synthetic cities (VIGOR tiles have no shared metric frame to tell which contain a pose)".into(),
        ));
    }
    let val = City::new(cfg.validation_city).map_err(|e| TrainError::Config(e.to_string()))?;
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
                Some(path) => Model::load(path, Some(&cfg.net), &device)?,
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
        }
        Ok(model)
    })?;
    if let Some(dir) = cfg.out.parent() {
        std::fs::create_dir_all(dir).map_err(|source| {
            rewag_net::ModelError::Weights(rewag_net::weights::WeightError::Io {
                path: dir.display().to_string(),
                source,
            })
        })?;
    }
    let mut trained = match ema {
        Some(ema) => ema.model,
        None => inference_copy(&model),
    };
    // The synthetic cities' tiles are the config's; VIGOR's are its own.
    if matches!(source, ExampleSource::Cities(_)) {
        trained.tiling = Some(tiling);
    }
    trained.save(&cfg.out)?;
    report(Event::Saved {
        path: cfg.out.clone(),
    });
    Ok(last)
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
    if let Some(pool) = pool {
        let clock = std::time::Instant::now();
        let plain = inference_copy(&model);
        let cities = match source {
            ExampleSource::Cities(cities) => cities.as_slice(),
            _ => &[],
        };
        pool.mine(
            &plain,
            cities,
            &mut batch,
            cfg,
            &mut seeded(cfg.seed, 3, step as u64),
        );
        times.mining = clock.elapsed().as_secs_f64();
    }
    if let ExampleSource::Cities(cities) = source {
        for (c, e) in &mut batch {
            e.ensure_hard(&cities[*c], &cfg.pairs);
        }
    }
    let batch: Vec<Example> = batch.into_iter().map(|(_, e)| e).collect();
    let (model, loss) = optimize(
        model,
        opt,
        cfg.learning_rate_at(step),
        &batch,
        &anywhere,
        cfg.loss_at(step),
        cfg.negatives(source),
        temperature,
        &mut seeded(cfg.seed, 2, step as u64),
        &mut times,
    );
    (model, loss, digest, times)
}

#[cfg(test)]
mod tests {
    use super::TrainConfig;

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
    }

    /// For each pool tile: whether road surface lies within `half` metres
    /// (either axis) of its centre, probed every 2 m (roads are wider).
    fn pool_near_roads(cfg: &TrainConfig, half: f64) -> Vec<bool> {
        let cities = super::training_cities(cfg).unwrap();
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
