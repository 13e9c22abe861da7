//! A training recipe ([`TrainConfig`], the TOML files under `configs/`):
//! every field with its default, the schedule it implies, and the checks
//! that refuse a recipe before any work.

use crate::augment::Photometric;
use crate::loss::Loss;
use crate::loss::Trinomial;
use crate::pairs::PairConfig;
use crate::step::Negatives;
use crate::trainer::TrainError;
use rewag_geo::Tiling;
use rewag_net::{ConvInit, NetConfig};
use rewag_world::{CityConfig, Style};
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
    /// With `final_learning_rate`: the half cosine runs this many times,
    /// over equal parts of the run, each from `learning_rate` down (warm
    /// restarts, SGDR; snapshot ensembles take each part's end). 1: once.
    /// (Left out of the serialized config at 1, so that earlier
    /// checkpoints keep their fingerprint.)
    #[serde(skip_serializing_if = "is_one")]
    pub learning_rate_cycles: usize,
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
    /// Mirror each example left to right with probability ½, after mining:
    /// its view and every tile it carries flipped, its poses scored
    /// mirrored (`Example::mirror`). A street mirrored is a street, so the
    /// model sees twice the scenes; the test-time counterpart is
    /// `[net] mirror` (docs/experiments/mirror.md). (Left out of the
    /// serialized config when false.)
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub mirror_examples: bool,
    pub out: PathBuf,
    /// A model file to start from instead of a fresh initialization (fine-
    /// tuning); its architecture must be `net`.
    pub init: Option<PathBuf>,
    /// Checkpoint folder (default: `out` with the extension `.ckpt`).
    pub checkpoint: Option<PathBuf>,
    /// Steps after which the model is also saved as a usable file, as the
    /// final one is ([`Self::snapshot_path`]): for held-out recall against
    /// training time from one run, or an ensemble of one run's snapshots.
    /// Where a run is written, not what it does: not in the fingerprint.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub snapshots: Vec<usize>,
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

fn is_one(n: &usize) -> bool {
    *n == 1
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
            mirror_examples: false,
            mining_turns: false,
            semi_positive_triplets: false,
            anywhere_negatives: 0,
            learning_rate: 1e-3,
            conv_init: ConvInit::Torch,
            final_learning_rate: None,
            learning_rate_cycles: 1,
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
            snapshots: Vec::new(),
            vigor: None,
        }
    }
}

impl TrainConfig {
    /// The recipe as a run trains it: its network [`NetConfig::as_trained`]
    /// (mirroring, the central crop and turn blending are how the saved
    /// weights are used). Every step, mining pass and validation of a
    /// run, and `rewag bench train`, see this recipe.
    pub fn as_trained(&self) -> Self {
        Self {
            net: self.net.as_trained(),
            ..self.clone()
        }
    }

    pub fn total_steps(&self) -> usize {
        (self.triplet_epochs + self.trinomial_epochs) * self.epoch_steps
    }

    /// The learning rate of `step` (0-based; see `final_learning_rate`), a
    /// function of the step alone so that a resumed run follows it exactly.
    pub fn learning_rate_at(&self, step: usize) -> f64 {
        match self.final_learning_rate {
            None => self.learning_rate,
            Some(last) => {
                let cycles = self.learning_rate_cycles.max(1);
                let cycle = (self.total_steps() / cycles).max(1);
                // A step past the run (never trained) keeps the last rate.
                let local = step.min(cycle * cycles - 1) % cycle;
                let t = local as f64 / cycle.saturating_sub(1).max(1) as f64;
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
    pub fn negatives(&self) -> Negatives {
        Negatives {
            // Only the synthetic cities share a metric frame to tell which
            // tiles contain a pose.
            tile_side: self.vigor.is_none().then_some(self.pairs.tile_side),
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

    /// Where the snapshot after `step` goes: `out` with `.step-<step>`
    /// before its extension.
    pub fn snapshot_path(&self, step: usize) -> PathBuf {
        let stem = self.out.file_stem().unwrap_or_default().to_string_lossy();
        self.out
            .with_file_name(format!("{stem}.step-{step}.safetensors"))
    }

    /// A fingerprint of everything that shapes the run (not where it is
    /// written): a checkpoint resumes only the run that wrote it.
    pub fn fingerprint(&self) -> String {
        let mut c = self.clone();
        c.out = PathBuf::new();
        c.checkpoint = None;
        c.snapshots = Vec::new();
        let text = serde_json::to_string(&c).expect("config serializes");
        let h = text.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| {
            (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3)
        });
        format!("{h:016x}")
    }

    /// Refuses a recipe that cannot mean anything, before any work; returns
    /// its tiling.
    pub fn check(&self) -> Result<Tiling, TrainError> {
        if self.epoch_steps == 0 || self.batch < 2 {
            return Err(TrainError::Config(
                "epoch_steps must be ≥ 1 and batch ≥ 2 (in-batch negatives)".into(),
            ));
        }
        let total = self.total_steps();
        let cycles = self.learning_rate_cycles;
        if cycles == 0
            || !total.is_multiple_of(cycles)
            || (cycles > 1 && self.final_learning_rate.is_none())
        {
            return Err(TrainError::Config(format!(
                "learning_rate_cycles = {cycles}: must be at least 1, divide the run's {total} steps, and above 1 needs final_learning_rate"
            )));
        }
        if let Some(s) = self.snapshots.iter().find(|&&s| s == 0 || s >= total) {
            return Err(TrainError::Config(format!(
                "snapshots: step {s} is not between 1 and {} (the run has {total} steps, and the last is saved as `out`)",
                total.saturating_sub(1)
            )));
        }
        for (field, lr) in [
            ("learning_rate", Some(self.learning_rate)),
            ("final_learning_rate", self.final_learning_rate),
        ] {
            if let Some(lr) = lr.filter(|lr| !(lr.is_finite() && *lr > 0.0)) {
                return Err(TrainError::Config(format!(
                    "{field} must be a positive number, got {lr}"
                )));
            }
        }
        if let Some(d) = self.ema_decay.filter(|d| !(*d > 0.0 && *d < 1.0)) {
            return Err(TrainError::Config(format!(
                "ema_decay must be between 0 and 1 (e.g. 0.999), got {d}"
            )));
        }
        let range = self.pairs.fov_range_deg.unwrap_or([self.pairs.fov_deg; 2]);
        for (field, fov) in [
            ("pairs.fov_deg", self.pairs.fov_deg),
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
        let reach = self.pairs.positive_reach;
        // Written so that NaN is refused too.
        if !(reach > 0.0 && reach <= 0.5) {
            return Err(TrainError::Config(format!(
                "pairs.positive_reach must be in (0, 0.5] (a fraction of the tile side; beyond ½ the tile would not hold the pose), got {reach}"
            )));
        }
        let tiling = self
            .pairs
            .tiling()
            .map_err(|e| TrainError::Config(format!("pairs.tile_side / pairs.tile_stride: {e}")))?;
        if self.pairs.tile_stride.is_some() {
            let want = tiling.stride / (2.0 * tiling.side);
            if (reach - want).abs() > 1e-3 {
                return Err(TrainError::Config(format!(
                    "with pairs.tile_stride = {} m, pairs.positive_reach must be tile_stride / (2 × tile_side) = {want:.4} (a database's nearest tile centre is within half a stride of the pose), got {reach}",
                    tiling.stride
                )));
            }
        }
        self.photometric.validate().map_err(TrainError::Config)?;
        if let Some(sun) = &self.pairs.sun {
            sun.validate().map_err(TrainError::Config)?;
        }
        if self.pairs.conditions.is_empty() {
            return Err(TrainError::Config(
                "pairs.conditions is empty: name at least one of sunny, overcast, dusk".into(),
            ));
        }
        // Rendered tiles of another side would be resized on the way in, so the
        // model would train on images a database (at `tile_px()`) never shows.
        let renders_tiles = self.vigor.is_none() || self.validation_queries > 0;
        if renders_tiles && self.pairs.tile_px != self.net.tile_px() {
            return Err(TrainError::Config(format!(
                "pairs.tile_px = {} but the network's tiles are {} px (net.sat_size = {:?}): set them equal",
                self.pairs.tile_px,
                self.net.tile_px(),
                self.net.sat_size
            )));
        }
        if self.orthophotos && self.vigor.is_some() {
            return Err(TrainError::Config(
                "orthophotos needs the synthetic cities (a VIGOR dataset brings its own tiles)"
                    .into(),
            ));
        }
        if self.anywhere_negatives > 0 && self.vigor.is_some() {
            return Err(TrainError::Config(
                "anywhere_negatives needs the synthetic cities (VIGOR tiles have no shared metric frame to tell which contain a pose)".into(),
            ));
        }
        Ok(tiling)
    }
}
