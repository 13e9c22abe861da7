//! `rewag localize`: a model, a database and a sequence of frames → a
//! track, a per-step table and the paper's figures.

use crate::db::load_model;
use crate::grid::{latlon, numbers};
use crate::source::{CityArgs, CitySource};
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use image::RgbImage;
use rewag_db::Database;
use rewag_filter::{HeadingPrior, Initialization, RunSummary, SimilarityModel};
use rewag_geo::{Enu, Odometry, TileGrid};
use rewag_localize::{
    figures, output, Compass, FrameInput, Localizer, LocalizerConfig, StepRecord,
};
use rewag_net::Model;
use rewag_world::export::write_atomic;
use rewag_world::{City, Condition, Drive};
use std::path::{Path, PathBuf};
use std::time::Instant;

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
    /// Horizontal field of view of the camera, degrees (1…180).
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
    /// Number of particles.
    #[arg(long, default_value_t = 30_000, value_parser = crate::args::count)]
    pub particles: usize,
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
            particles,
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
    /// How the compass is treated: absent with `--no-compass`, a
    /// likelihood when its noise `compass_sigma` (degrees) is above
    /// [`TRUSTED_COMPASS_DEG`], else trusted.
    pub fn compass(&self, compass_sigma: Option<f64>) -> Compass {
        match compass_sigma {
            _ if self.no_compass => Compass::Absent,
            Some(s) => Compass::of_noise(s),
            None => Compass::Trusted,
        }
    }

    /// The localizer's settings for a model carrying the σ `model_sigma`
    /// (if any), checked: called with `None` before a database is built or
    /// a model loaded, so that a bad flag is refused first. `drive` gives
    /// the compass noise and the camera's mount yaw.
    pub fn config(&self, model_sigma: Option<f64>, drive: &DriveArgs) -> Result<LocalizerConfig> {
        crate::args::particles_fit(self.particles)?;
        let compass = self.compass(drive.compass_sigma);
        let mut config = LocalizerConfig::new(
            self.particles,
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
        if self.multinomial_every_step {
            config.filter.resampling = rewag_filter::ResamplePolicy {
                scheme: rewag_filter::Scheme::Multinomial,
                ess_threshold: None,
            };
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
        let config = self.config(model.similarity_sigma, drive)?;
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

#[derive(Args, Debug)]
pub struct LocalizeArgs {
    /// The model file.
    #[arg(long)]
    model: PathBuf,
    /// The database built by `rewag build-db` with the same model.
    #[arg(long)]
    db: PathBuf,
    /// The synthetic city to drive through (as given to build-db).
    #[command(flatten)]
    city: CityArgs,
    #[command(flatten)]
    drive: DriveArgs,
    /// Or an image sequence: CSV with timestamp, image, lat, lon, heading,
    /// and odom_east, odom_north or odom_forward, odom_left, odom_yaw
    /// (odometry required here; heading unless --no-compass).
    /// A synthetic drive's flags (`--city`, `--frames`, …) mean nothing
    /// with it and are refused.
    #[arg(long, value_name = "CSV", conflicts_with_all = ["kitti", "city", "frames", "drive_seed", "spacing", "condition", "odometry_sigma", "odometry"])]
    sequence: Option<PathBuf>,
    /// Or a KITTI raw drive folder (oxts/ and image_02/); as with
    /// `--sequence`, a synthetic drive's flags are refused.
    #[arg(long, value_name = "DIR", conflicts_with_all = ["city", "frames", "drive_seed", "spacing", "condition", "odometry_sigma"])]
    kitti: Option<PathBuf>,
    #[command(flatten)]
    prior: PriorArgs,
    #[command(flatten)]
    filter: FilterArgs,
    #[command(flatten)]
    output: OutputArgs,
    /// Stream: read frames as JSON lines on stdin, write one estimate per
    /// line on stdout (README, "Streaming"); needs --prior LAT,LON or
    /// --uniform.
    #[arg(long, conflicts_with_all = ["sequence", "kitti", "city", "prior_offset", "clouds"])]
    stream: bool,
    /// With --stream: `all` frames in order, or only the `newest` waiting
    /// one (the others predicted through), for a camera faster than the
    /// localizer.
    #[arg(long, default_value = "all", requires = "stream")]
    queue: crate::stream::Queue,
}

/// `localize --stream`: the model, database and prior as for a batch run,
/// then frames from stdin until it ends.
fn run_stream(a: LocalizeArgs) -> Result<()> {
    let model = load_model(&a.model)?;
    let config = a.filter.config_for(&model, &a.drive)?;
    let db = Database::open(&a.db)?;
    db.check_model(&model)?;
    let grid = *db.grid();
    let prior = a.prior.initialization(&grid, None)?;
    let mut loc = Localizer::new(&model, &db, &config, prior)?;
    eprintln!(
        "streaming: one JSON frame per line on stdin, one estimate per line on stdout (queue: {:?})",
        a.queue
    );
    let stdin = std::io::BufReader::new(std::io::stdin());
    let mut stdout = std::io::stdout().lock();
    let r = crate::stream::run(&mut loc, grid.tile_side(), stdin, &mut stdout, a.queue)?;
    eprintln!(
        "stream ended: {} estimates, {} error objects, {} frames predicted through",
        r.estimates, r.errors, r.skipped
    );
    Ok(())
}

fn read_image(path: &Path) -> Result<RgbImage> {
    Ok(image::open(path)
        .with_context(|| format!("reading {}", path.display()))?
        .to_rgb8())
}

/// Frames from an image-sequence CSV, in the database grid's frame.
fn sequence_frames(
    csv: &Path,
    grid: &TileGrid,
    compass: Compass,
) -> Result<Vec<(PathBuf, FrameInput)>> {
    let rows = rewag_data::sequence::read(csv)?;
    rows.iter()
        .map(|r| {
            let at = || format!("{}:{}", csv.display(), r.line);
            if compass == Compass::Trusted && r.heading_deg.is_none() {
                bail!("{}: `heading` is needed to localize (or give --no-compass)", at());
            }
            let odometry = r.odometry.with_context(|| {
                format!(
                    "{}: odometry (`odom_east`/`odom_north` or `odom_forward`/`odom_left`/`odom_yaw`) is needed to localize",
                    at()
                )
            })?;
            Ok((
                r.image.clone(),
                FrameInput {
                    image: RgbImage::new(1, 1),
                    time: r.timestamp,
                    odometry,
                    heading: (compass != Compass::Absent)
                        .then_some(r.heading_deg)
                        .flatten()
                        .map(f64::to_radians),
                    truth: Some(grid.frame().to_enu(r.position)),
                },
            ))
        })
        .collect()
}

/// Frames of a KITTI raw drive, in the database grid's frame.
fn kitti_frames(
    dir: &Path,
    grid: &TileGrid,
    compass: Compass,
    form: OdometryForm,
) -> Result<Vec<(PathBuf, FrameInput)>> {
    let drive = rewag_data::kitti::read_drive(dir)?;
    Ok(drive
        .frames
        .iter()
        .map(|f| {
            let ll = drive.frame.to_latlon(f.position);
            (
                f.image.clone(),
                FrameInput {
                    image: RgbImage::new(1, 1),
                    time: f.time,
                    odometry: match form {
                        OdometryForm::Enu => Odometry::Enu(f.odometry),
                        OdometryForm::Vehicle => Odometry::Vehicle(f.vehicle_odometry),
                    },
                    heading: (compass != Compass::Absent).then_some(f.heading),
                    truth: Some(grid.frame().to_enu(ll)),
                },
            )
        })
        .collect())
}

/// Refuses frames whose recorded positions all lie outside the database's
/// area (a database of another place localizes nothing and would not say
/// so); warns with the count when some do.
fn check_overlap(positions: impl Iterator<Item = Enu>, grid: &TileGrid, db: &Path) -> Result<()> {
    let (mut inside, mut outside) = (0usize, 0usize);
    for p in positions {
        if grid.locate(p).is_some() {
            inside += 1;
        } else {
            outside += 1;
        }
    }
    if inside == 0 && outside > 0 {
        bail!(
            "none of the {outside} frames' recorded positions lies in the area of {}: \
             the database covers another place",
            db.display()
        );
    }
    if outside > 0 {
        eprintln!(
            "warning: {outside} of {} frames' recorded positions lie outside the area of {}: \
             the vehicle cannot be localized there",
            inside + outside,
            db.display()
        );
    }
    Ok(())
}

/// A map of the database area for the figures: the city's overview, or
/// nothing (a plain background) for other sources.
pub fn city_map(city: &City, grid: &TileGrid, px: u32) -> RgbImage {
    let (min, max) = grid.bounds();
    let side = (max.x - min.x).max(max.y - min.y);
    let centre = Enu::new((min.x + max.x) / 2.0, (min.y + max.y) / 2.0);
    city.square(centre, side, px, Condition::Sunny)
}

/// Writes a figure (see [`figures::png`]).
pub fn save_figure(path: &Path, img: &RgbImage) -> Result<()> {
    let bytes = figures::png(img).with_context(|| format!("encoding {}", path.display()))?;
    write_atomic(path, &bytes).with_context(|| format!("writing {}", path.display()))
}

/// Runs the filter over `count` frames (loaded one at a time by `frame`),
/// calling `each` after every step; progress every 10 frames unless quiet.
#[allow(clippy::too_many_arguments)]
pub fn run_frames(
    model: &Model,
    db: &Database,
    config: &LocalizerConfig,
    prior: Initialization,
    count: usize,
    mut frame: impl FnMut(usize) -> Result<FrameInput>,
    mut each: impl FnMut(&Localizer, &FrameInput, &StepRecord) -> Result<()>,
    quiet: bool,
) -> Result<Vec<StepRecord>> {
    let mut loc = Localizer::new(model, db, config, prior)?;
    let mut steps = Vec::with_capacity(count);
    let start = Instant::now();
    for k in 0..count {
        let f = frame(k)?;
        let r = loc.step(&f)?;
        if !quiet && (k % 10 == 0 || k + 1 == count) {
            eprintln!(
                "frame {:>4}/{count}  error {:>9}  spread {:>7.1} m  ESS {:>7.0}  {:.1} frames/s",
                k + 1,
                r.error.map_or("–".into(), |e| format!("{e:.1} m")),
                r.estimate.spread,
                r.estimate.ess,
                (k + 1) as f64 / start.elapsed().as_secs_f64().max(1e-9)
            );
        }
        each(&loc, &f, &r)?;
        steps.push(r);
    }
    Ok(steps)
}

/// Runs and writes every output into `out`, drawing particle clouds at
/// `clouds` (steps) over `map`.
#[allow(clippy::too_many_arguments)]
pub fn localize_and_write(
    model: &Model,
    db: &Database,
    config: &LocalizerConfig,
    prior: Initialization,
    count: usize,
    frame: impl FnMut(usize) -> Result<FrameInput>,
    map: Option<&RgbImage>,
    output: &OutputArgs,
) -> Result<(Vec<StepRecord>, Option<RunSummary>)> {
    let out = output.out.as_deref().context("--out is needed")?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let clouds: Vec<usize> = if output.clouds.is_empty() {
        vec![0, count / 4, count / 2, count.saturating_sub(1)]
    } else {
        output.clouds.clone()
    };
    let grid = db.grid();
    let bounds = grid.bounds();
    let blank = RgbImage::from_pixel(768, 768, image::Rgb([90, 90, 90]));
    let map = map.unwrap_or(&blank);
    let mut recording =
        crate::recording::Recording::open(output.rerun_sink().as_ref(), *grid.frame())?;
    let steps = run_frames(
        model,
        db,
        config,
        prior,
        count,
        frame,
        |loc, f, r| {
            if let Some(rec) = &mut recording {
                rec.frame(loc, f, r)?;
            }
            if clouds.contains(&r.index) {
                let p = loc.particles();
                let mut weights = Vec::new();
                p.weights_into(&mut weights);
                let shown: Vec<(Enu, f64)> = (0..p.len())
                    .step_by(p.len().div_ceil(8_000).max(1))
                    .map(|i| (p.position(i), weights[i]))
                    .collect();
                let caption = format!(
                    "frame {} · {:.1} s · {} particles, ESS {:.0}",
                    r.index,
                    r.time,
                    p.len(),
                    r.estimate.ess
                );
                let img =
                    figures::particles(map, bounds, &shown, r.truth, r.estimate.mean, &caption);
                save_figure(&out.join(format!("particles-{:04}.png", r.index)), &img)?;
            }
            Ok(())
        },
        false,
    )?;
    if let Some(rec) = recording {
        rec.finish()?;
    }
    let o = out;
    let write = |name: &str, text: String| -> Result<()> {
        write_atomic(&o.join(name), text.as_bytes())
            .with_context(|| format!("writing {}", o.join(name).display()))
    };
    write("track.csv", output::csv(&steps))?;
    write("track.geojson", output::geojson(&steps, grid.frame()))?;
    write(
        "track.gpx",
        output::gpx(&steps, grid.frame(), output.start_time),
    )?;
    let truth: Vec<Enu> = steps.iter().filter_map(|r| r.truth).collect();
    let est = output::estimates(&steps);
    let spread: Vec<f64> = steps.iter().map(|r| r.estimate.spread).collect();
    save_figure(
        &o.join("track.png"),
        &figures::track(map, bounds, &truth, &est, &spread, (count / 15).max(1)),
    )?;
    let summary = output::summary(&steps, grid.tile_side());
    if summary.is_some() {
        let err: Vec<f64> = steps.iter().filter_map(|r| r.error).collect();
        let rmse: Vec<f64> = steps.iter().filter_map(|r| r.particle_rmse).collect();
        save_figure(
            &o.join("error.png"),
            &figures::error_plot(&err, &rmse, grid.tile_side()),
        )?;
    }
    let report = output::Report {
        frames: steps.len(),
        accuracy: summary,
        latency_ms: output::Latency::of(&steps),
    };
    write(
        "summary.json",
        serde_json::to_string_pretty(&report).expect("the report serializes"),
    )?;
    Ok((steps, summary))
}

pub fn run(a: LocalizeArgs) -> Result<()> {
    a.filter.config(None, &a.drive)?;
    if a.stream {
        return run_stream(a);
    }
    let out = a.output.out.clone().context("--out is needed")?;
    crate::args::writable_folder(&out)?;
    crate::recording::check(a.output.rerun_sink().as_ref())?;
    let model = load_model(&a.model)?;
    let config = a.filter.config_for(&model, &a.drive)?;
    let db = Database::open(&a.db)?;
    db.check_model(&model)?;
    if !db.meta().blank.is_empty() {
        eprintln!(
            "warning: {} of {} tiles of {} have no imagery: a frame tells nothing about a particle there",
            db.meta().blank.len(),
            db.len(),
            a.db.display()
        );
    }
    let grid = *db.grid();
    let city = a.city.build()?;
    let (steps, summary) = if let Some(city) = &city {
        // The frames' city must be the one the database was built from: a
        // database of another seed, layout or size localizes nothing, and
        // nothing in the run would say so.
        let frames_from = rewag_data::sources::SatelliteSource::describe(&CitySource { city });
        if db.meta().source != frames_from {
            bail!(
                "{} was built from {}, but the frames come from {frames_from}: \
                 give the city flags (--city, --style, --size-km) the database was built with",
                a.db.display(),
                db.meta().source
            );
        }
        let drive = a.drive.drive(city)?;
        let truth0 = drive.frames.first().map(|f| f.truth.position);
        let prior = a.prior.initialization(&grid, truth0)?;
        let map = city_map(city, &grid, 1024);
        localize_and_write(
            &model,
            &db,
            &config,
            prior,
            drive.frames.len(),
            |k| Ok(a.drive.frame(city, &drive, k, &model, &config)),
            Some(&map),
            &a.output,
        )?
    } else {
        let frames = match (&a.sequence, &a.kitti) {
            (Some(csv), None) => sequence_frames(csv, &grid, config.compass)?,
            (None, Some(dir)) => kitti_frames(
                dir,
                &grid,
                config.compass,
                OdometryForm::resolve(a.drive.odometry, config.compass),
            )?,
            _ => bail!(
                "give the frames: --city SEED (synthetic drive), --sequence CSV or --kitti DIR"
            ),
        };
        check_overlap(frames.iter().filter_map(|f| f.1.truth), &grid, &a.db)?;
        let prior = a
            .prior
            .initialization(&grid, frames.first().and_then(|f| f.1.truth))?;
        localize_and_write(
            &model,
            &db,
            &config,
            prior,
            frames.len(),
            |k| {
                let (path, f) = &frames[k];
                Ok(FrameInput {
                    image: read_image(path)?,
                    ..f.clone()
                })
            },
            None,
            &a.output,
        )?
    };
    if let Some(s) = summary {
        println!("{}", output::table_header());
        println!("{}", output::table_row("this run", &s));
    } else if let Some(last) = steps.last() {
        println!(
            "final estimate {:.6}, {:.6} (spread {:.1} m) — no truth to score against",
            last.latlon.lat, last.latlon.lon, last.estimate.spread
        );
    }
    println!(
        "{}",
        output::Latency::of(&steps).line(config.filter.particles)
    );
    println!("wrote {}", out.display());
    Ok(())
}
