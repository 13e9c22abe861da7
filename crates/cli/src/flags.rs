//! The flag groups a run shares (`localize`, `demo`): the synthetic drive,
//! the prior, the filter and the outputs, each turned into the library's
//! settings here.

use crate::grid::{latlon, numbers};
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use rewag_filter::{HeadingPrior, Initialization, SimilarityModel};
use rewag_geo::{Enu, TileGrid};
use rewag_localize::{Compass, FrameInput, LocalizerConfig, PAPER_PARTICLES};
use rewag_net::Model;
use rewag_world::{City, Condition, Drive};
use std::path::PathBuf;

/// A synthetic drive through the city, rendered frame by frame.
#[derive(Args, Debug, Clone)]
pub struct DriveArgs {
    /// Drive seed (route, odometry and compass noise).
    #[arg(long, default_value_t = 1)]
    pub drive_seed: u64,
    /// Frames of the drive, at least 1.
    #[arg(long, default_value_t = 150, value_parser = crate::args::count)]
    pub frames: usize,
    /// Metres between frames.
    #[arg(long, default_value_t = 30.0, value_parser = crate::args::positive)]
    pub spacing: f64,
    /// Horizontal field of view of the camera, degrees (1…180): a
    /// synthetic drive's; for an image sequence or KITTI drive, what a
    /// model with a ground canvas lays each frame out from, and what one
    /// told the FOV is given.
    #[arg(long, default_value_t = 90.0, value_parser = crate::args::fov_deg)]
    pub fov: f64,
    /// Lighting of the camera frames: sunny, overcast or dusk.
    #[arg(long, default_value = "sunny")]
    pub condition: Condition,
    /// Camera yaw relative to the vehicle, degrees (known to the localizer).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true, value_parser = crate::args::finite)]
    pub mount_yaw: f64,
    /// Odometry noise, fraction of the displacement (≥ 0).
    #[arg(long, default_value_t = 0.02, allow_hyphen_values = true, value_parser = crate::args::non_negative)]
    pub odometry_sigma: f64,
    /// Compass noise, degrees (≥ 0): a synthetic drive's is simulated
    /// (default 3.6). Above 5° the compass is not trusted as the heading but
    /// weighed as a likelihood on each particle's own (any source).
    #[arg(long, allow_hyphen_values = true, value_parser = crate::args::non_negative)]
    pub compass_sigma: Option<f64>,
    /// The form of a synthetic drive's or a KITTI drive's odometry: `enu`
    /// (east/north on the map) or `vehicle` (forward, left and yaw in the
    /// vehicle's axes). Default: enu with a trusted compass, vehicle
    /// otherwise (east/north presumes a heading).
    #[arg(long)]
    pub odometry: Option<OdometryForm>,
}

/// How odometry is given to the filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum OdometryForm {
    Enu,
    Vehicle,
}

/// A compass noise up to this (degrees) is trusted as the heading itself.
pub const TRUSTED_COMPASS_DEG: f64 = Compass::TRUSTED_DEG;

use rewag_eval::DriveSpec;
pub use rewag_eval::DEFAULT_COMPASS_DEG;

impl OdometryForm {
    /// The form asked for, else the one the compass mode needs.
    pub fn resolve(asked: Option<Self>, compass: Compass) -> Self {
        asked.unwrap_or(if compass.per_particle() {
            Self::Vehicle
        } else {
            Self::Enu
        })
    }
}

impl DriveArgs {
    /// The flags that describe `spec` (the demo's drive, without a
    /// command line of its own).
    pub fn from_spec(spec: &DriveSpec) -> Self {
        Self {
            drive_seed: spec.seed,
            frames: spec.frames,
            spacing: spec.spacing,
            fov: spec.fov,
            condition: spec.condition,
            mount_yaw: spec.mount_yaw,
            odometry_sigma: spec.odometry_sigma,
            compass_sigma: Some(spec.compass_sigma),
            odometry: spec.vehicle_odometry.map(|v| {
                if v {
                    OdometryForm::Vehicle
                } else {
                    OdometryForm::Enu
                }
            }),
        }
    }

    /// The drive as the library describes it.
    pub fn spec(&self) -> DriveSpec {
        DriveSpec {
            seed: self.drive_seed,
            frames: self.frames,
            spacing: self.spacing,
            fov: self.fov,
            condition: self.condition,
            mount_yaw: self.mount_yaw,
            odometry_sigma: self.odometry_sigma,
            compass_sigma: self.compass_sigma.unwrap_or(DEFAULT_COMPASS_DEG),
            vehicle_odometry: self.odometry.map(|f| f == OdometryForm::Vehicle),
        }
    }

    pub fn drive(&self, city: &City) -> Result<Drive> {
        Ok(self.spec().drive(city)?)
    }

    /// The camera frame of drive frame `k`, as the model sees it, with the
    /// odometry in the form `config` needs and no heading without a compass.
    pub fn frame(
        &self,
        city: &City,
        drive: &Drive,
        k: usize,
        model: &Model,
        config: &LocalizerConfig,
    ) -> FrameInput {
        self.spec().frame(city, drive, k, model, config.compass)
    }
}

/// The prior over the start position.
#[derive(Args, Debug, Clone)]
pub struct PriorArgs {
    /// Prior centre "LAT,LON".
    #[arg(long, value_name = "LAT,LON", allow_hyphen_values = true)]
    pub prior: Option<String>,
    /// Or the prior centre as an offset "EAST,NORTH" (metres) from the true
    /// start (synthetic drives and sequences with truth).
    #[arg(long, value_name = "E,N", allow_hyphen_values = true)]
    pub prior_offset: Option<String>,
    /// Prior standard deviation, metres (> 0).
    #[arg(long, default_value_t = 900.0, allow_hyphen_values = true, value_parser = crate::args::positive)]
    pub sigma: f64,
    /// Or a uniform prior over the whole database area.
    #[arg(long, conflicts_with_all = ["prior", "prior_offset"])]
    pub uniform: bool,
}

impl PriorArgs {
    pub fn initialization(&self, grid: &TileGrid, truth: Option<Enu>) -> Result<Initialization> {
        if self.uniform {
            let (min, max) = grid.bounds();
            return Ok(Initialization::Uniform { min, max });
        }
        let centre = match (&self.prior, &self.prior_offset) {
            (Some(p), None) => grid.frame().to_enu(latlon("prior", p)?),
            (None, Some(o)) => {
                let [e, n] = numbers::<2>("prior-offset", o)?;
                let t =
                    truth.context("--prior-offset needs the true start; use --prior LAT,LON")?;
                Enu::new(t.x + e, t.y + n)
            }
            (None, None) => bail!("give a prior: --prior LAT,LON, --prior-offset E,N or --uniform"),
            (Some(_), Some(_)) => bail!("give --prior or --prior-offset, not both"),
        };
        // A prior whose 3σ square misses the database cannot be localized
        // in it: every particle would start (and stay) outside.
        let (min, max) = grid.bounds();
        let reach = 3.0 * self.sigma;
        if centre.x + reach < min.x
            || centre.x - reach > max.x
            || centre.y + reach < min.y
            || centre.y - reach > max.y
        {
            bail!(
                "the prior ({:.0} m east, {:.0} m north of the database's origin, σ {} m) \
                 lies more than 3σ outside the database, which spans {:.0}…{:.0} m east and \
                 {:.0}…{:.0} m north",
                centre.x,
                centre.y,
                self.sigma,
                min.x,
                max.x,
                min.y,
                max.y
            );
        }
        Ok(Initialization::Gaussian {
            centre,
            sigma: self.sigma,
        })
    }
}

/// Filter settings on the command line (the paper's values by default).
#[derive(Args, Debug, Clone)]
pub struct FilterArgs {
    /// Number of particles (default 30,000, the paper's; 60,000 for a
    /// heading-bins model without a trusted compass, which must find place
    /// and heading together: docs/live-vehicle.md).
    #[arg(long, value_parser = crate::args::count)]
    pub particles: Option<usize>,
    /// σ of the Gaussian similarity model (relative to the best particle);
    /// by default the model's own (`rewag calibrate --write`), or else the
    /// paper's 0.1.
    #[arg(long, allow_hyphen_values = true, value_parser = crate::args::positive)]
    pub similarity_sigma: Option<f64>,
    /// Resample with multinomial every step instead of systematic when ESS
    /// falls below 98% (the ablation).
    #[arg(long)]
    pub multinomial_every_step: bool,
    /// Temper a frame whose measurement alone would leave an ESS below
    /// this fraction of the particles (its likelihood widened until the ESS
    /// is that fraction); off by default (the paper).
    #[arg(long)]
    pub tempering_ess: Option<f64>,
    /// Filter seed.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Localize without a compass: every particle carries its own heading,
    /// moved by the odometry's yaw and weighed by the images alone.
    #[arg(long)]
    pub no_compass: bool,
    /// With no compass (or an untrusted one): the particles' headings start
    /// around this heading, degrees clockwise from north, instead of
    /// anywhere.
    #[arg(long, allow_hyphen_values = true, value_parser = crate::args::finite)]
    pub prior_heading: Option<f64>,
    /// Heading noise the filter adds per frame to particles with their own
    /// headings, degrees (plus 5% of the odometry's yaw change): about the
    /// odometry's own yaw noise.
    #[arg(long, default_value_t = 1.0, value_parser = crate::args::non_negative)]
    pub heading_noise: f64,
    /// The σ of `--prior-heading`, degrees (> 0).
    #[arg(long, default_value_t = 30.0, requires = "prior_heading", value_parser = crate::args::positive)]
    pub prior_heading_sigma: f64,
}

impl FilterArgs {
    /// The paper's filter (systematic resampling, no tempering, a trusted
    /// compass) with these particles, σ and seed.
    pub fn new(particles: usize, similarity_sigma: Option<f64>, seed: u64) -> Self {
        Self {
            particles: Some(particles),
            similarity_sigma,
            multinomial_every_step: false,
            tempering_ess: None,
            seed,
            no_compass: false,
            prior_heading: None,
            prior_heading_sigma: 30.0,
            heading_noise: 1.0,
        }
    }
}

/// Says on stderr when the particle count, not given, defaulted to other
/// than the paper's ([`Compass::default_particles`]).
pub fn note_particles(given: Option<usize>, used: usize) {
    if given.is_none() && used != PAPER_PARTICLES {
        eprintln!(
            "{used} particles: a heading-bins model without a trusted compass (--particles to change)"
        );
    }
}

/// The similarity σ a run uses — the one asked for, else the model's own,
/// else the paper's — and where it came from, for the log.
pub fn similarity_sigma(asked: Option<f64>, model: Option<f64>) -> (f64, &'static str) {
    match (asked, model) {
        (Some(s), _) => (s, "--similarity-sigma"),
        (None, Some(s)) => (s, "the model's own, from `rewag calibrate`"),
        (None, None) => (SimilarityModel::PAPER_SIGMA, "the paper's default"),
    }
}

impl FilterArgs {
    /// `--particles`, or the default for `model`'s turns and the compass
    /// ([`Compass::default_particles`]; north-up before a model loads).
    pub fn particles_for(&self, model: Option<&Model>, drive: &DriveArgs) -> usize {
        let turns = model.map_or(1, |m| m.config.turns());
        self.particles
            .unwrap_or_else(|| self.compass(drive.compass_sigma).default_particles(turns))
    }

    /// How the compass is treated: absent with `--no-compass`, a
    /// likelihood when its noise `compass_sigma` (degrees) is above
    /// [`TRUSTED_COMPASS_DEG`], else trusted.
    pub fn compass(&self, compass_sigma: Option<f64>) -> Compass {
        Compass::of(self.no_compass, compass_sigma)
    }

    /// The localizer's settings for `model` (its σ and heading bins),
    /// checked: called with `None` before a database is built or a model
    /// loaded, so that a bad flag is refused first. `drive` gives the
    /// compass noise and the camera's mount yaw.
    pub fn config(&self, model: Option<&Model>, drive: &DriveArgs) -> Result<LocalizerConfig> {
        let particles = self.particles_for(model, drive);
        crate::args::particles_fit(particles)?;
        let compass = self.compass(drive.compass_sigma);
        let model_sigma = model.and_then(|m| m.similarity_sigma);
        let mut config = LocalizerConfig::new(
            particles,
            self.seed,
            similarity_sigma(self.similarity_sigma, model_sigma).0,
            compass,
            self.heading_noise.to_radians(),
            drive.mount_yaw.to_radians(),
        );
        if let Some(h) = self.prior_heading {
            if !compass.per_particle() {
                bail!(
                    "--prior-heading is for particles with their own headings: give --no-compass, \
                     or a --compass-sigma above {TRUSTED_COMPASS_DEG}°"
                );
            }
            config.filter.heading = Some(HeadingPrior::Gaussian {
                mean: h.to_radians(),
                sigma: self.prior_heading_sigma.to_radians(),
            });
        }
        config.filter.tempering_ess = self.tempering_ess;
        config.camera_fov_deg = Some(drive.fov);
        if self.multinomial_every_step {
            config.filter.resampling = rewag_filter::ResamplePolicy::rewag();
        }
        config
            .validate()
            .context("--particles / --similarity-sigma / --tempering-ess")?;
        Ok(config)
    }

    /// [`Self::config`] for `model`, saying on stderr which σ and compass
    /// mode it uses.
    pub fn config_for(&self, model: &Model, drive: &DriveArgs) -> Result<LocalizerConfig> {
        let (sigma, from) = similarity_sigma(self.similarity_sigma, model.similarity_sigma);
        eprintln!("similarity σ = {sigma} ({from})");
        let config = self.config(Some(model), drive)?;
        note_particles(self.particles, config.filter.particles);
        match config.compass {
            Compass::Trusted => {}
            Compass::Noisy { sigma } => eprintln!(
                "compass σ {:.1}° > {TRUSTED_COMPASS_DEG}°: weighed as a likelihood on each particle's own heading",
                sigma.to_degrees()
            ),
            Compass::Absent => eprintln!("no compass: each particle carries its own heading"),
        }
        Ok(config)
    }
}

/// Where outputs go and which particle clouds to draw.
#[derive(Args, Debug, Clone)]
pub struct OutputArgs {
    /// Folder for the track (CSV, GeoJSON, GPX) and figures (PNG); not
    /// with `--stream`, whose estimates go to stdout.
    #[arg(long, required_unless_present = "stream", conflicts_with = "stream")]
    pub out: Option<PathBuf>,
    /// Steps at which to draw the particle cloud, "0,10,50" (default:
    /// first, a quarter, half and last).
    #[arg(long, value_delimiter = ',')]
    pub clouds: Vec<usize>,
    /// The date and time of timestamp 0, for the GPX points' `<time>`
    /// (ISO 8601 with an offset). The default reads the frames' timestamps
    /// as Unix time; KITTI's are seconds after midnight, so give the
    /// drive's date, e.g. 2011-09-26T00:00:00Z.
    #[arg(long, default_value = "1970-01-01T00:00:00Z", value_parser = crate::args::start_time)]
    pub start_time: chrono::DateTime<chrono::Utc>,
    /// Also log every frame (camera, map, particles, metrics) to a Rerun
    /// recording file, `.rrd` (a build with `--features rerun`).
    #[arg(long, value_name = "FILE.rrd")]
    pub rerun: Option<PathBuf>,
    /// Or stream them to a running Rerun viewer, at this address (default
    /// rerun+http://127.0.0.1:9876/proxy, where `rerun` listens).
    #[arg(long, value_name = "URL", num_args = 0..=1, conflicts_with = "rerun",
          default_missing_value = crate::recording::DEFAULT_VIEWER)]
    pub rerun_connect: Option<String>,
}

impl OutputArgs {
    /// Where the Rerun recording goes, if anywhere.
    pub fn rerun_sink(&self) -> Option<crate::recording::Sink> {
        use crate::recording::Sink;
        match (&self.rerun, &self.rerun_connect) {
            (Some(p), _) => Some(Sink::File(p.clone())),
            (None, Some(u)) => Some(Sink::Viewer(u.clone())),
            (None, None) => None,
        }
    }
}
