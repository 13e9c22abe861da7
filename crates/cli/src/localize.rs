//! `rewag localize`: a model, a database and a sequence of frames → a
//! track, a per-step table and the paper's figures.

use crate::db::load_model;
use crate::flags::{DriveArgs, FilterArgs, OdometryForm, OutputArgs, PriorArgs};
use crate::source::{CityArgs, CitySource};
use anyhow::{bail, Context, Result};
use clap::Args;
use image::RgbImage;
use rewag_db::Database;
use rewag_filter::{Initialization, RunSummary};
use rewag_geo::{Enu, Odometry, TileGrid};
use rewag_localize::{
    figures, output, Compass, FrameInput, Localizer, LocalizerConfig, StepRecord,
};
use rewag_net::Model;
use rewag_world::export::write_atomic;
use rewag_world::{City, Condition};
use std::path::{Path, PathBuf};
use std::time::Instant;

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

/// The database `localize` was given, checked against the model. Per-particle
/// headings converge far more often on overlapping tiles
/// (docs/experiments/no-compass.md), and with a heading-bins model only on
/// enough particles (docs/live-vehicle.md): say so.
fn open_database(path: &Path, model: &Model, config: &LocalizerConfig) -> Result<Database> {
    let db = Database::open(path)?;
    db.check_model(model)?;
    let grid = db.grid();
    if config.compass.per_particle() && grid.stride() >= grid.tile_side() {
        eprintln!(
            "note: without a trusted compass, a database of overlapping tiles converges more often \
             (build-db --tile-stride {:.0}: 58 of 60 C-1-like drives against 54 with the 60 m-tile \
             model, 59 against 47 with the north-up one; docs/live-vehicle.md)",
            grid.tile_side() / 2.0
        );
    }
    let wanted = config.compass.default_particles(model.config.turns());
    if config.compass.per_particle() && config.filter.particles < wanted {
        eprintln!(
            "note: without a trusted compass a heading-bins model must find place and heading \
             together: the shipped one (16 heading bins) converged on 54 of 60 C-1-like drives on \
             30,000 particles and 58 of 60 on {wanted} (the default; docs/live-vehicle.md)"
        );
    }
    Ok(db)
}

/// `localize --stream`: the model, database and prior as for a batch run,
/// then frames from stdin until it ends.
fn run_stream(a: LocalizeArgs) -> Result<()> {
    let model = load_model(&a.model)?;
    if model.config.ground_canvas_deg > 0.0 {
        bail!(
            "{} lays each view on a {}° canvas from the camera's FOV, which --stream does not \
             take yet: localize a --sequence with --fov instead",
            a.model.display(),
            model.config.ground_canvas_deg
        );
    }
    let config = a.filter.config_for(&model, &a.drive)?;
    let db = open_database(&a.db, &model, &config)?;
    let grid = *db.grid();
    let prior = a.prior.initialization(&grid, None)?;
    let mut loc = Localizer::new(&model, &db, &config, prior)?;
    eprintln!(
        "streaming: one JSON frame per line on stdin, one estimate per line on stdout (queue: {:?})",
        a.queue
    );
    let stdin = std::io::BufReader::new(std::io::stdin());
    let mut stdout = std::io::stdout().lock();
    let r = crate::stream::run(&mut loc, stdin, &mut stdout, a.queue)?;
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
    let summary = output::summary(&steps);
    if summary.is_some() {
        let err: Vec<f64> = steps.iter().filter_map(|r| r.error).collect();
        let rmse: Vec<f64> = steps.iter().filter_map(|r| r.particle_rmse).collect();
        save_figure(&o.join("error.png"), &figures::error_plot(&err, &rmse))?;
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
    let db = open_database(&a.db, &model, &config)?;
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
        if model.config.ground_canvas_deg > 0.0 {
            eprintln!(
                "note: {} lays each frame on a {}° canvas as a {}° view (--fov): give the camera's FOV",
                a.model.display(),
                model.config.ground_canvas_deg,
                a.drive.fov
            );
        }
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
                    image: rewag_net::preprocess::ground_view(
                        read_image(path)?,
                        a.drive.fov,
                        &model.config,
                    ),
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
