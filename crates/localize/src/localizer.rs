//! The per-frame loop: predict with odometry, one backbone pass, the
//! shortcut for every particle, update, estimate.

use crate::measurement::{Buffers, TileMeasurement};
use image::RgbImage;
use rewag_db::{Database, DbError};
use rewag_filter::{
    Estimate, FilterConfig, FilterError, HeadingPrior, Initialization, ParticleFilter, Particles,
    RecoveryReason, SimilarityModel,
};
use rewag_geo::{Enu, LatLon, Odometry};
use rewag_net::shortcut::FrameScorer;
use rewag_net::Model;
use serde::{Deserialize, Serialize};
use std::time::{Duration, Instant};

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LocalizerConfig {
    pub filter: FilterConfig,
    /// Similarity → likelihood (paper: Gaussian, σ = 0.1).
    pub similarity: SimilarityModel,
    /// How far the frames' compass headings are believed.
    pub compass: Compass,
    /// Camera yaw relative to the vehicle, radians clockwise: turns
    /// odometry in the vehicle's axes into the camera heading's.
    pub mount_yaw: f64,
    /// The camera's horizontal FOV, degrees: what a model told the FOV
    /// ([`rewag_net::NetConfig::fov_input`]) is given, and must be; other
    /// models do not use it.
    pub camera_fov_deg: Option<f64>,
}

/// What the localizer makes of the frames' compass headings.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Compass {
    /// The compass heading is the camera's heading, shared by every
    /// particle (the paper: a compass within a few degrees).
    #[default]
    Trusted,
    /// A poor compass (a magnetometer near steel and motors): each particle
    /// carries its own heading, and a frame's compass heading is one more
    /// likelihood term on it, von Mises with this σ (radians).
    Noisy { sigma: f64 },
    /// No compass: each particle carries its own heading, moved by the
    /// odometry's yaw and weighed by the images alone.
    Absent,
}

impl Compass {
    /// A compass noise up to this (degrees) is trusted as the heading itself.
    pub const TRUSTED_DEG: f64 = 5.0;

    /// The treatment a compass of noise `sigma_deg` (degrees) gets: trusted
    /// up to [`Self::TRUSTED_DEG`], weighed as a likelihood above it.
    pub fn of_noise(sigma_deg: f64) -> Self {
        if sigma_deg > Self::TRUSTED_DEG {
            Self::Noisy {
                sigma: sigma_deg.to_radians(),
            }
        } else {
            Self::Trusted
        }
    }

    /// The treatment of a run's compass: absent when there is none, else
    /// as its noise in degrees says ([`Self::of_noise`]), trusted when the
    /// noise is not known.
    pub fn of(absent: bool, noise_deg: Option<f64>) -> Self {
        match noise_deg {
            _ if absent => Self::Absent,
            Some(s) => Self::of_noise(s),
            None => Self::Trusted,
        }
    }

    /// Whether each particle carries its own heading.
    pub fn per_particle(&self) -> bool {
        !matches!(self, Self::Trusted)
    }

    /// The particles a run uses unless told: the paper's
    /// [`PAPER_PARTICLES`], or twice as many when each particle carries its
    /// own heading and the database describes each tile in several turns
    /// (`turns`, a heading-bins model). Such a model's score falls off
    /// within 15–30° of the true heading, where a north-up model's barely
    /// moves, so the filter must find place and heading together: with the
    /// shipped model 54 of 60 C-1-like drives converge on 30,000 particles,
    /// 58 on 60,000 (docs/live-vehicle.md).
    pub fn default_particles(self, turns: usize) -> usize {
        if self.per_particle() && turns > 1 {
            2 * PAPER_PARTICLES
        } else {
            PAPER_PARTICLES
        }
    }
}

/// The paper's particle count (30,000).
pub const PAPER_PARTICLES: usize = 30_000;

impl LocalizerConfig {
    /// The paper's filter with these particles, seed and Gaussian
    /// similarity σ, and the compass treated as `compass`: where particles
    /// carry their own headings they start uniform (`filter.heading`) and
    /// turn with `heading_noise` (radians a frame). Unchecked: see
    /// [`Self::validate`].
    pub fn new(
        particles: usize,
        seed: u64,
        similarity_sigma: f64,
        compass: Compass,
        heading_noise: f64,
        mount_yaw: f64,
    ) -> Self {
        let mut filter = FilterConfig {
            particles,
            seed,
            heading: compass.per_particle().then_some(HeadingPrior::Uniform),
            ..FilterConfig::default()
        };
        filter.motion.heading_sigma = heading_noise;
        Self {
            filter,
            similarity: SimilarityModel::Gaussian {
                sigma: similarity_sigma,
            },
            compass,
            mount_yaw,
            camera_fov_deg: None,
        }
    }

    /// Refuses settings the localizer cannot run with; cheap, so callers
    /// check before building a database.
    pub fn validate(&self) -> Result<(), FilterError> {
        self.filter.validate()?;
        self.similarity.validate()?;
        if let Compass::Noisy { sigma } = self.compass {
            if !(sigma.is_finite() && sigma > 0.0) {
                return Err(FilterError::Config {
                    field: "compass.sigma",
                    why: format!("{sigma} is not a positive number"),
                });
            }
        }
        if let Some(fov) = self.camera_fov_deg {
            if !(fov > 0.0 && fov < 180.0) {
                return Err(FilterError::Config {
                    field: "camera_fov_deg",
                    why: format!("{fov} is not a FOV in (0, 180) degrees"),
                });
            }
        }
        if !self.mount_yaw.is_finite() {
            return Err(FilterError::Config {
                field: "mount_yaw",
                why: format!("{} is not finite", self.mount_yaw),
            });
        }
        if self.filter.heading.is_some() && !self.compass.per_particle() {
            return Err(FilterError::Config {
                field: "filter.heading",
                why: "particles carry their own headings only when the compass is not trusted \
                      (compass: noisy or absent)"
                    .into(),
            });
        }
        Ok(())
    }
}

#[derive(Debug, thiserror::Error)]
pub enum LocalizeError {
    #[error(transparent)]
    Db(#[from] DbError),
    #[error(transparent)]
    Filter(#[from] FilterError),
    /// A frame the localizer cannot use as given (no heading where the
    /// compass is trusted, odometry that presumes a heading without one).
    #[error("frame {index}: {why}")]
    Frame { index: usize, why: String },
}

/// One camera frame, in the database grid's local frame.
#[derive(Debug, Clone)]
pub struct FrameInput {
    pub image: RgbImage,
    /// Seconds since the start.
    pub time: f64,
    /// Motion since the previous frame (ignored on the first).
    pub odometry: Odometry,
    /// Camera heading from the compass, radians clockwise from north
    /// (compass + mount yaw); needed when the compass is trusted.
    pub heading: Option<f64>,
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
/// use rewag_geo::{Enu, Odometry, SearchArea, TileGrid};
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
///         odometry: Odometry::Enu(Enu::new(10.0, 0.0)),
///         heading: Some(east),
///         truth: None,
///     };
///     let step = localizer.step(&frame)?;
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
    compass: Compass,
    mount_yaw: f64,
    camera_fov_deg: Option<f64>,
    buffers: Buffers,
    /// Frames seen, measured or only predicted through.
    frames: usize,
    /// The previous frame's compass camera heading.
    last_heading: Option<f64>,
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
        if model.config.fov_input && config.camera_fov_deg.is_none() {
            return Err(FilterError::Config {
                field: "camera_fov_deg",
                why: "the model's ground head is told the camera's FOV: give it".into(),
            }
            .into());
        }
        let (min, max) = db.grid().bounds();
        let mut filter_config = config.filter.clone();
        if config.compass.per_particle() && filter_config.heading.is_none() {
            filter_config.heading = Some(HeadingPrior::Uniform);
        }
        let filter = ParticleFilter::new(filter_config, prior)?
            .with_recovery_source(Initialization::Uniform { min, max })?;
        Ok(Self {
            model,
            db,
            filter,
            similarity: config.similarity,
            compass: config.compass,
            mount_yaw: config.mount_yaw,
            camera_fov_deg: config.camera_fov_deg,
            buffers: Buffers::default(),
            frames: 0,
            last_heading: None,
        })
    }

    /// Frames seen so far (measured or only predicted through).
    pub fn frames(&self) -> usize {
        self.frames
    }

    /// The motion update alone, for a frame whose image is missing or was
    /// skipped: the filter moves by the frame's odometry and keeps its
    /// compass heading for the next. The first frame's odometry (from
    /// before the start) is ignored.
    pub fn predict(
        &mut self,
        odometry: Odometry,
        heading: Option<f64>,
    ) -> Result<(), LocalizeError> {
        let index = self.frames;
        let err = |why: String| LocalizeError::Frame { index, why };
        if index > 0 {
            match odometry {
                Odometry::Enu(d) if self.compass.per_particle() => {
                    return Err(err(format!(
                        "odometry east/north ({:.1}, {:.1} m) presumes a heading, and the compass \
                         is not trusted: give it in the vehicle's axes (forward, left, yaw)",
                        d.x, d.y
                    )));
                }
                Odometry::Enu(d) => self.filter.predict(d, 0.0),
                Odometry::Vehicle(m) if self.compass.per_particle() => {
                    self.filter.predict_vehicle(m, self.mount_yaw)?
                }
                Odometry::Vehicle(m) => {
                    let camera =
                        self.last_heading.ok_or_else(|| {
                            err("odometry in the vehicle's axes needs the previous frame's compass \
                             heading"
                            .into())
                        })?;
                    if !m.is_finite() {
                        return Err(err(format!("odometry {m:?} is not finite")));
                    }
                    self.filter
                        .predict(m.displacement(camera - self.mount_yaw), 0.0);
                }
            }
        }
        self.last_heading = heading;
        self.frames += 1;
        Ok(())
    }

    pub fn particles(&self) -> &Particles {
        self.filter.particles()
    }

    /// The frame's scorer: one pass of each of the model's ground branches
    /// (an ensemble has several: `Model::frame_scorer`).
    pub fn scorer(&self, image: &RgbImage) -> FrameScorer {
        // A model not told the FOV ignores it; one told it has it (`new`).
        let fov = self.camera_fov_deg.unwrap_or(90.0);
        self.model.frame_scorer(image, fov)
    }

    /// One frame: predict with its odometry, weigh by its image.
    pub fn step(&mut self, frame: &FrameInput) -> Result<StepRecord, LocalizeError> {
        let index = self.frames;
        let shared = match (self.compass, frame.heading) {
            (Compass::Trusted, None) => {
                return Err(LocalizeError::Frame {
                    index,
                    why: "no compass heading, and the compass is trusted (without one, \
                          localize with no compass)"
                        .into(),
                })
            }
            (Compass::Trusted, Some(h)) => Some(h),
            _ => None,
        };
        if let Some(h) = frame.heading.filter(|h| !h.is_finite()) {
            return Err(LocalizeError::Frame {
                index,
                why: format!("compass heading {h} is not finite"),
            });
        }
        let t0 = Instant::now();
        let scorer = self.scorer(&frame.image);
        let backbone = t0.elapsed();

        let t1 = Instant::now();
        self.predict(frame.odometry, frame.heading)?;
        let compass = match self.compass {
            Compass::Noisy { sigma } => frame.heading.map(|h| (h, sigma)),
            _ => None,
        };
        let mut measurement =
            TileMeasurement::new(self.db, &scorer, shared, self.similarity, &mut self.buffers);
        measurement.compass = compass;
        measurement.blend_turns = self.model.config.turn_blend;
        let report = self.filter.update(&mut measurement);
        let shortcut = measurement.shortcut;
        let estimate = self.filter.estimate();
        let (error, particle_rmse) = match frame.truth {
            Some(t) => {
                let m = self.filter.metrics(estimate, t);
                (Some(m.error), Some(m.particle_rmse))
            }
            None => (None, None),
        };
        let filter = t1.elapsed().saturating_sub(shortcut);
        let record = StepRecord {
            index,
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
        Ok(record)
    }
}
