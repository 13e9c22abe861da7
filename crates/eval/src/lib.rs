//! The paper's experiments on synthetic cities (its Tables I–IV, in its
//! columns: final error, final spread, convergence time, average error),
//! as a library: the CLI's `rewag eval` and the Python package's
//! `rewag.eval.run` are glue over it.
//!
//! An [`Experiment`] is a set of [`Arm`]s (a scenario, a model, a
//! resampling scheme); an arm runs [`Settings::runs`] drives, which differ
//! by drive seed and by the direction of the prior's offset. What happens
//! along the way (σ chosen, database progress, each drive's result) is
//! reported through one callback of [`Event`]s.

use anyhow::{Context, Result};
use rewag_db::{BuildOptions, Database, Progress};
use rewag_filter::{Initialization, RunSummary};
use rewag_geo::{Enu, TileGrid, Tiling};
use rewag_localize::{output, Compass, Localizer, LocalizerConfig};
use rewag_net::Model;
use rewag_world::{City, CityConfig, Condition, Style};
use std::path::PathBuf;

mod drive;
mod held_out;
mod stats;

pub use drive::{DriveSpec, DEFAULT_COMPASS_DEG};
pub use held_out::{measurement_noise, tiling_for, HeldOutCity};
pub use stats::{mean_of, wilson_interval, HeadingErrors};

/// One experimental setting: a city, a camera, a drive length and a prior.
#[derive(Debug, Clone, PartialEq)]
pub struct Scenario {
    pub city: CityConfig,
    pub frames: usize,
    /// Horizontal field of view, degrees.
    pub fov: f64,
    pub condition: Condition,
    /// Camera yaw relative to the vehicle, degrees.
    pub mount_yaw: f64,
    /// Distance of the prior's centre from the true start, metres.
    pub prior_distance: f64,
    /// The prior's σ, metres.
    pub sigma: f64,
}

impl Scenario {
    /// Grid city ≥ 10 km², 90° FOV, prior 1.3 km off with σ 900 m.
    pub fn c1() -> Self {
        Self {
            city: CityConfig {
                seed: 31,
                style: Style::Grid,
                size: 3400.0,
                origin: None,
            },
            frames: 200,
            fov: 90.0,
            condition: Condition::Sunny,
            mount_yaw: 0.0,
            prior_distance: 1300.0,
            sigma: 900.0,
        }
    }
    /// As C-1 with the prior 600 m off, σ 300 m.
    pub fn c3() -> Self {
        Self {
            prior_distance: 600.0,
            sigma: 300.0,
            frames: 150,
            ..Self::c1()
        }
    }
    /// Organic city with a river, 72° FOV, overcast, camera mounted at 30°.
    pub fn boston() -> Self {
        Self {
            city: CityConfig {
                seed: 41,
                style: Style::Organic,
                size: 3400.0,
                origin: None,
            },
            // The paper's Boston paths are 10–15 km; ReWAG* converged after
            // 128–347 steps.
            frames: 350,
            fov: 72.0,
            condition: Condition::Overcast,
            mount_yaw: 30.0,
            prior_distance: 1300.0,
            sigma: 500.0,
        }
    }
    /// A small area of 32 × 32 tiles, prior 80 m off.
    pub fn kitti() -> Self {
        Self {
            city: CityConfig {
                seed: 51,
                style: Style::Organic,
                size: 32.0 * 60.0,
                origin: None,
            },
            frames: 34,
            fov: 90.0,
            condition: Condition::Sunny,
            mount_yaw: 0.0,
            prior_distance: 80.0,
            sigma: 80.0,
        }
    }
}

/// The localization experiments (retrieval, which runs no filter, is
/// [`HeldOutCity::recall`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Experiment {
    C1,
    C3,
    Boston,
    Kitti,
    /// C-1 with the pose-aware, heading-only and no-pose models.
    Pose,
    /// C-1 with systematic resampling at ESS < 98% vs multinomial every step.
    Resampling,
    /// Boston-like with and without Fancy PCA in training.
    FancyPca,
}

impl std::str::FromStr for Experiment {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Ok(match s.to_ascii_lowercase().replace('_', "-").as_str() {
            "c1" => Self::C1,
            "c3" => Self::C3,
            "boston" => Self::Boston,
            "kitti" => Self::Kitti,
            "pose" => Self::Pose,
            "resampling" => Self::Resampling,
            "fancy-pca" => Self::FancyPca,
            _ => {
                return Err(format!(
                    "unknown experiment {s:?}: c1, c3, boston, kitti, pose, resampling or fancy-pca"
                ))
            }
        })
    }
}

/// The models an experiment compares; `main` is the pose-aware one.
pub struct Models<'m> {
    pub main: &'m Model,
    /// For `pose` (required).
    pub nopose: Option<&'m Model>,
    /// For `pose` (skipped when absent).
    pub heading: Option<&'m Model>,
    /// For `fancy-pca` (required).
    pub no_pca: Option<&'m Model>,
}

/// One row group of an experiment's table.
pub struct Arm<'m> {
    pub name: String,
    pub scenario: Scenario,
    pub model: &'m Model,
    /// Multinomial resampling every step instead of systematic at low ESS.
    pub multinomial: bool,
}

impl Experiment {
    /// The arms, in table order; an error names a model the experiment
    /// needs and was not given.
    pub fn arms<'m>(self, models: &Models<'m>) -> Result<Vec<Arm<'m>>> {
        let arm = |name: &str, scenario: Scenario, model: &'m Model, multinomial| Arm {
            name: name.to_string(),
            scenario,
            model,
            multinomial,
        };
        let main = models.main;
        Ok(match self {
            Self::C1 => vec![arm("C-1-like", Scenario::c1(), main, false)],
            Self::C3 => vec![arm("C-3-like", Scenario::c3(), main, false)],
            Self::Boston => vec![arm("Boston-like", Scenario::boston(), main, false)],
            Self::Kitti => vec![arm("KITTI-like", Scenario::kitti(), main, false)],
            Self::Pose => {
                let nopose = models
                    .nopose
                    .context("the pose experiment needs the model without pose input")?;
                let mut arms = vec![arm("C-1, pose-aware", Scenario::c1(), main, false)];
                if let Some(h) = models.heading {
                    arms.push(arm("C-1, heading only", Scenario::c1(), h, false));
                }
                arms.push(arm("C-1, no pose (WAG)", Scenario::c1(), nopose, false));
                arms
            }
            Self::Resampling => vec![
                arm("C-1, systematic at ESS < 98%", Scenario::c1(), main, false),
                arm("C-1, multinomial every step", Scenario::c1(), main, true),
            ],
            Self::FancyPca => {
                let no_pca = models.no_pca.context(
                    "the fancy-pca experiment needs the model trained without Fancy PCA",
                )?;
                vec![
                    arm("Boston-like, Fancy PCA", Scenario::boston(), main, false),
                    arm(
                        "Boston-like, no Fancy PCA",
                        Scenario::boston(),
                        no_pca,
                        false,
                    ),
                ]
            }
        })
    }
}

/// How an experiment is run: the same for every arm.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Folder for the databases (reused across runs and experiments).
    pub out: PathBuf,
    /// Drives per arm (seeds 1000, 1001, …).
    pub runs: u64,
    pub particles: usize,
    /// One σ for every model; `None`: each model's own, else the paper's.
    pub similarity_sigma: Option<f64>,
    /// Instead, each model's σ as this multiple of its noise measured on
    /// the validation city ([`measurement_noise`]).
    pub calibrated_sigma_scale: Option<f64>,
    pub tempering_ess: Option<f64>,
    /// Side of the databases' tiles, metres, for a model file that does not
    /// record its own (`None`: the paper's 60 m; see [`tiling_for`]).
    pub tile_side: Option<f64>,
    /// Distance between tile centres of the databases, metres (`None`: as
    /// each model was trained).
    pub tile_stride: Option<f64>,
    pub no_compass: bool,
    /// The drives' simulated compass noise, degrees (default 3.6); above
    /// [`Compass::TRUSTED_DEG`] weighed as a likelihood.
    pub compass_sigma: Option<f64>,
    /// Heading noise per frame for particles with their own headings, degrees.
    pub heading_noise: f64,
}

impl Default for Settings {
    fn default() -> Self {
        Self {
            out: PathBuf::from("out/eval"),
            runs: 3,
            particles: 30_000,
            similarity_sigma: None,
            calibrated_sigma_scale: None,
            tempering_ess: None,
            tile_side: None,
            tile_stride: None,
            no_compass: false,
            compass_sigma: None,
            heading_noise: 1.0,
        }
    }
}

/// One drive of an arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DriveResult {
    /// 0-based; the drive seed is 1000 + run.
    pub run: u64,
    pub summary: RunSummary,
    /// The final heading estimate's error and spread, degrees, when the
    /// particles carry their own headings.
    pub heading_error: Option<f64>,
    pub heading_spread: Option<f64>,
}

/// An arm's drives and their statistics.
#[derive(Debug, Clone, PartialEq)]
pub struct ArmResult {
    pub name: String,
    pub sigma: f64,
    pub drives: Vec<DriveResult>,
    /// Column means ([`mean_of`]).
    pub mean: RunSummary,
}

impl ArmResult {
    /// The drives that converged.
    pub fn converged(&self) -> Vec<RunSummary> {
        self.drives
            .iter()
            .filter(|d| d.summary.convergence_step.is_some())
            .map(|d| d.summary)
            .collect()
    }
}

/// What an experiment reports while it runs.
#[derive(Debug)]
pub enum Event<'a> {
    /// The σ an arm uses and where it came from.
    Sigma {
        arm: &'a str,
        sigma: f64,
        from: String,
    },
    /// Building (or resuming) an arm's database.
    Database(Progress),
    /// An arm's database was built by an earlier run, here.
    Reused { path: PathBuf },
    /// A drive finished.
    Drive {
        arm: &'a str,
        drive: &'a DriveResult,
    },
}

impl Settings {
    /// Refuses settings no run can use, before any database is built.
    pub fn validate(&self) -> Result<()> {
        if let Some(s) = self.calibrated_sigma_scale {
            anyhow::ensure!(
                s.is_finite() && s > 0.0,
                "the σ scale must be a positive number, got {s}"
            );
        }
        let probe = DriveSpec::synthetic(0, 1, 90.0, Condition::Sunny, 0.0);
        self.config(self.similarity_sigma.unwrap_or(0.1), false, 0, &probe)
            .map(drop)
    }

    /// The compass treatment of the drives.
    pub fn compass(&self) -> Compass {
        Compass::of(self.no_compass, self.compass_sigma)
    }

    /// The localizer's settings for one drive, checked.
    pub fn config(
        &self,
        similarity_sigma: f64,
        multinomial: bool,
        seed: u64,
        drive: &DriveSpec,
    ) -> Result<LocalizerConfig> {
        let mut config = LocalizerConfig::new(
            self.particles,
            seed,
            similarity_sigma,
            self.compass(),
            self.heading_noise.to_radians(),
            drive.mount_yaw.to_radians(),
        );
        config.filter.tempering_ess = self.tempering_ess;
        config.camera_fov_deg = Some(drive.fov);
        if multinomial {
            config.filter.resampling = rewag_filter::ResamplePolicy::rewag();
        }
        config
            .validate()
            .context("particles / similarity σ / tempering ESS")?;
        Ok(config)
    }

    /// The tile side and stride asked for `model`: the side only for a
    /// model file that does not record its own.
    pub fn tiling_asked(&self, model: &Model) -> (Option<f64>, Option<f64>) {
        let side = self.tile_side.filter(|_| model.tiling.is_none());
        (side, self.tile_stride)
    }

    /// The tiles `model`'s databases and σ are made on ([`tiling_for`]).
    pub fn tiling(&self, model: &Model) -> Result<Tiling> {
        let (side, stride) = self.tiling_asked(model);
        tiling_for(model, side, stride)
    }

    /// The σ `model` runs `scenario` with, and where it came from.
    pub fn sigma(&self, model: &Model, scenario: &Scenario) -> Result<(f64, String)> {
        if let Some(scale) = self.calibrated_sigma_scale {
            let noise = measurement_noise(
                model,
                (scenario.fov, scenario.condition),
                self.tiling(model)?,
                500,
            )?;
            return Ok((
                scale * noise,
                format!("{scale} × the calibrated noise {noise:.3}"),
            ));
        }
        Ok(match (self.similarity_sigma, model.similarity_sigma) {
            (Some(s), _) => (s, "given".into()),
            (None, Some(s)) => (s, "the model's own, from `rewag calibrate`".into()),
            (None, None) => (
                rewag_filter::SimilarityModel::PAPER_SIGMA,
                "the paper's default".into(),
            ),
        })
    }

    /// The database of `city`'s tiles for `model`, built into [`Self::out`],
    /// or the one a previous run built there (then its path is returned).
    pub fn database(
        &self,
        city: &City,
        model: &Model,
        progress: impl FnMut(Progress),
    ) -> Result<(Database, Option<PathBuf>)> {
        let c = city.config();
        let tiling = self.tiling(model)?;
        let grid = TileGrid::with_tiling(*city.area(), tiling)?;
        let stride = if tiling.stride == tiling.side {
            String::new()
        } else {
            format!("-stride{}", tiling.stride)
        };
        let path = self.out.join(format!(
            "{:?}-{}-{}-{}{stride}.db.safetensors",
            c.style,
            c.seed,
            c.size,
            &model.hash()[..12]
        ));
        let options = BuildOptions {
            tile_px: model.config.tile_px(),
            batch: 64,
        };
        let mut source = rewag_data::sources::CitySource { city };
        if let Some(db) = rewag_db::built(&path, model, &source, &grid, options.tile_px) {
            return Ok((db, Some(path)));
        }
        let db = rewag_db::build(&path, model, &mut source, grid, options, progress)
            .with_context(|| format!("building {}", path.display()))?;
        Ok((db, None))
    }

    /// Runs one arm's drives.
    pub fn run_arm(&self, arm: &Arm<'_>, report: &mut dyn FnMut(Event<'_>)) -> Result<ArmResult> {
        let (s, model) = (&arm.scenario, arm.model);
        let city = City::new(s.city).context("building the city")?;
        let (db, reused) = self.database(&city, model, |p| report(Event::Database(p)))?;
        if let Some(path) = reused {
            report(Event::Reused { path });
        }
        let (sigma, from) = self.sigma(model, s)?;
        report(Event::Sigma {
            arm: &arm.name,
            sigma,
            from,
        });
        let mut drives = Vec::new();
        for run in 0..self.runs.max(1) {
            let spec = DriveSpec {
                compass_sigma: self.compass_sigma.unwrap_or(DEFAULT_COMPASS_DEG),
                ..DriveSpec::synthetic(1000 + run, s.frames, s.fov, s.condition, s.mount_yaw)
            };
            let drive = spec.drive(&city)?;
            // The prior centre lies `prior_distance` from the true start, in
            // a direction that changes with the run.
            let a = run as f64 * 2.4 + 0.7;
            let t0 = drive.frames[0].truth.position;
            let prior = Initialization::Gaussian {
                centre: Enu::new(
                    t0.x + s.prior_distance * a.cos(),
                    t0.y + s.prior_distance * a.sin(),
                ),
                sigma: s.sigma,
            };
            let config = self.config(sigma, arm.multinomial, run + 1, &spec)?;
            let mut loc = Localizer::new(model, &db, &config, prior)?;
            let steps = (0..drive.frames.len())
                .map(|k| loc.step(&spec.frame(&city, &drive, k, model, config.compass)))
                .collect::<Result<Vec<_>, _>>()?;
            let summary = output::summary(&steps).context("truth is known")?;
            let last = steps.last().map(|r| r.estimate);
            let truth = drive.frames.last().map(|f| f.camera_heading);
            let (heading_error, heading_spread) = match (last, truth) {
                (Some(e), Some(t)) => (
                    e.heading
                        .map(|h| rewag_geo::heading::diff_rad(h, t).abs().to_degrees()),
                    e.heading_spread.map(f64::to_degrees),
                ),
                _ => (None, None),
            };
            let result = DriveResult {
                run,
                summary,
                heading_error,
                heading_spread,
            };
            report(Event::Drive {
                arm: &arm.name,
                drive: &result,
            });
            drives.push(result);
        }
        let rows: Vec<RunSummary> = drives.iter().map(|d| d.summary).collect();
        Ok(ArmResult {
            name: arm.name.clone(),
            sigma,
            mean: mean_of(&rows),
            drives,
        })
    }

    /// Every arm of `experiment`, in order.
    pub fn run(
        &self,
        experiment: Experiment,
        models: &Models<'_>,
        report: &mut dyn FnMut(Event<'_>),
    ) -> Result<Vec<ArmResult>> {
        self.validate()?;
        let arms = experiment.arms(models)?;
        arms.iter().map(|a| self.run_arm(a, report)).collect()
    }
}
