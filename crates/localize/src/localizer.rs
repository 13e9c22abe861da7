//! The per-frame loop: predict with odometry, one backbone pass, the
//! shortcut for every particle, update, estimate.

use crate::measurement::{Buffers, TileMeasurement};
use image::RgbImage;
use rewag_db::{Database, DbError};
use rewag_filter::{
    Estimate, FilterConfig, FilterError, Initialization, ParticleFilter, Particles, RecoveryReason,
    SimilarityModel,
};
use rewag_geo::{Enu, LatLon};
use rewag_net::shortcut::FrameScorer;
use rewag_net::{preprocess, Model};
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LocalizerConfig {
    pub filter: FilterConfig,
    /// Similarity → likelihood (paper: Gaussian, σ = 0.1).
    pub similarity: SimilarityModel,
}

impl LocalizerConfig {
    /// Refuses settings the localizer cannot run with; cheap, so callers
    /// check before building a database.
    pub fn validate(&self) -> Result<(), FilterError> {
        self.filter.validate()?;
        self.similarity.validate()
    }
}

#[derive(Debug, thiserror::Error)]
pub enum LocalizeError {
    #[error(transparent)]
    Db(#[from] DbError),
    #[error(transparent)]
    Filter(#[from] FilterError),
}

/// One camera frame, in the database grid's local frame.
#[derive(Debug, Clone)]
pub struct FrameInput {
    pub image: RgbImage,
    /// Seconds since the start.
    pub time: f64,
    /// Displacement since the previous frame (odometry), ENU metres.
    pub odometry: Enu,
    /// Camera heading, radians clockwise from north (compass + mount yaw).
    pub heading: f64,
    /// The true position, when known (for errors and figures).
    pub truth: Option<Enu>,
}

/// Where the time of one frame went.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Timing {
    /// Ground branch: backbone, pose basis and frame scorer.
    pub backbone: Duration,
    /// Tile lookup and the shortcut for every particle.
    pub shortcut: Duration,
    /// Prediction, likelihoods → weights, resampling, estimate.
    pub filter: Duration,
}

/// The outcome of one frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    pub index: usize,
    pub time: f64,
    pub estimate: Estimate,
    pub latlon: LatLon,
    pub truth: Option<Enu>,
    /// Estimate to truth, metres.
    pub error: Option<f64>,
    /// Weighted RMS distance of the particles to the truth, metres.
    pub particle_rmse: Option<f64>,
    pub resampled: bool,
    pub recovery: Option<RecoveryReason>,
    /// The factor the frame's log-likelihoods were scaled by, when tempered
    /// (`FilterConfig::tempering_ess`).
    pub tempering: Option<f64>,
    pub timing: Timing,
}

/// A running localization of one sequence: give it frames one at a time.
///
/// Three frames of a drive along a street of a synthetic city, with a
/// small untrained model (a real run loads one with `Model::load` and
/// opens its database with `Database::open`):
///
/// ```
/// use burn::tensor::Device;
/// use rewag_data::sources::CitySource;
/// use rewag_db::{build, BuildOptions};
/// use rewag_filter::{FilterConfig, Initialization};
/// use rewag_geo::{Enu, SearchArea, TileGrid};
/// use rewag_localize::{FrameInput, Localizer, LocalizerConfig};
/// use rewag_net::{Model, NetConfig};
/// use rewag_world::{Camera, City, CityConfig, Condition, Style};
///
/// let city = City::new(CityConfig { seed: 8, style: Style::Grid, size: 600.0, origin: None })?;
/// let model = Model::new(NetConfig::tiny(), &Device::flex(), 1)?;
/// let area = SearchArea::in_frame(*city.frame(), Enu::new(-180.0, -180.0), 360.0, 360.0)?;
/// let grid = TileGrid::new(area, 60.0)?;
/// let dir = tempfile::tempdir()?;
/// let options = BuildOptions { tile_px: 32, batch: 16 };
/// let db = build(&dir.path().join("db.safetensors"), &model, &mut CitySource { city: &city }, grid, options, |_| {})?;
///
/// let config = LocalizerConfig {
///     filter: FilterConfig { particles: 2_000, seed: 1, ..FilterConfig::default() },
///     ..LocalizerConfig::default()
/// };
/// let prior = Initialization::Gaussian { centre: Enu::new(0.0, 0.0), sigma: 100.0 };
/// let mut localizer = Localizer::new(&model, &db, &config, prior)?;
/// let east = std::f64::consts::FRAC_PI_2;
/// for k in 0..3 {
///     let at = Enu::new(-20.0 + 10.0 * k as f64, 0.0);
///     let frame = FrameInput {
///         image: city.view(&Camera::street(at, east, 90.0, 32, 16), Condition::Sunny),
///         time: k as f64,
///         odometry: Enu::new(if k == 0 { 0.0 } else { 10.0 }, 0.0),
///         heading: east,
///         truth: None,
///     };
///     let step = localizer.step(&frame);
///     println!("frame {}: {:.1} m E, {:.1} m N, spread {:.0} m", step.index, step.estimate.mean.x, step.estimate.mean.y, step.estimate.spread);
///     assert!(step.estimate.spread.is_finite());
/// }
/// # Ok::<(), Box<dyn std::error::Error>>(())
/// ```
pub struct Localizer<'a> {
    model: &'a Model,
    db: &'a Database,
    filter: ParticleFilter,
    similarity: SimilarityModel,
    buffers: Buffers,
    steps: usize,
}

impl<'a> Localizer<'a> {
    /// Refuses a database built by another model. The prior is in the
    /// database grid's local frame; recovery re-seeds over the whole area.
    pub fn new(
        model: &'a Model,
        db: &'a Database,
        config: &LocalizerConfig,
        prior: Initialization,
    ) -> Result<Self, LocalizeError> {
        config.validate()?;
        db.check_model(model)?;
        let (min, max) = db.grid().bounds();
        let filter = ParticleFilter::new(config.filter.clone(), prior)?
            .with_recovery_source(Initialization::Uniform { min, max })?;
        Ok(Self {
            model,
            db,
            filter,
            similarity: config.similarity,
            buffers: Buffers::default(),
            steps: 0,
        })
    }

    pub fn particles(&self) -> &Particles {
        self.filter.particles()
    }

    /// The frame's scorer: one pass of the ground branch.
    pub fn scorer(&self, image: &RgbImage) -> FrameScorer {
        let c = &self.model.config;
        let frame = self.model.ground_frame(preprocess::batch(
            &[image],
            c.ground_size,
            c.normalization,
            &self.model.device,
        ));
        FrameScorer::new(self.model.pose_basis(&frame))
    }

    pub fn step(&mut self, frame: &FrameInput) -> StepRecord {
        let t0 = Instant::now();
        let scorer = self.scorer(&frame.image);
        let backbone = t0.elapsed();

        let t1 = Instant::now();
        if self.steps > 0 {
            self.filter.predict(frame.odometry, 0.0);
        }
        let mut measurement = TileMeasurement::new(
            self.db,
            &scorer,
            frame.heading,
            self.similarity,
            &mut self.buffers,
        );
        let report = self.filter.update(&mut measurement);
        let shortcut = measurement.shortcut;
        let estimate = self.filter.estimate();
        let (error, particle_rmse) = match frame.truth {
            Some(t) => {
                let m = self.filter.metrics(t);
                (Some(m.error), Some(m.particle_rmse))
            }
            None => (None, None),
        };
        let filter = t1.elapsed().saturating_sub(shortcut);
        let record = StepRecord {
            index: self.steps,
            time: frame.time,
            estimate,
            latlon: self.db.grid().frame().to_latlon(estimate.mean),
            truth: frame.truth,
            error,
            particle_rmse,
            resampled: report.resampled,
            recovery: report.recovery.map(|r| r.reason),
            tempering: report.tempering,
            timing: Timing {
                backbone,
                shortcut,
                filter,
            },
        };
        self.steps += 1;
        record
    }
}
