//! `rewag demo`: the whole pipeline on a synthetic city the model never
//! saw, with the shipped weights.

use crate::db::{build_db, load_model};
use crate::flags::{DriveArgs, OutputArgs};
use crate::localize::{city_map, localize_and_write};
use crate::source::CitySource;
use anyhow::{Context, Result};
use clap::Args;
use rewag_filter::Initialization;
use rewag_geo::{Enu, TileGrid};
use rewag_localize::output;
use rewag_world::{City, CityConfig, Condition, Style};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// The file name of the shipped model, under `models/`: the default of
/// `demo` and `eval` (models/README.md).
pub const SHIPPED_MODEL: &str = "synthetic-bins16-120m.safetensors";

/// A shipped model, found from the working directory or the checkout.
pub fn default_model(name: &str) -> PathBuf {
    let here = Path::new("models").join(name);
    if here.exists() {
        return here;
    }
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../models")
        .join(name)
}

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// The model (default: the shipped models/synthetic-bins16-120m.safetensors).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Output folder: database, track, table and figures.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Demo city seed (the shipped model was trained on seeds 101–116).
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Side of the demo city, kilometres.
    #[arg(long, default_value_t = 3.0, value_parser = crate::args::positive)]
    size_km: f64,
    /// Frames of the drive (30 m apart), at least 1.
    #[arg(long, default_value_t = 150, value_parser = crate::args::count)]
    frames: usize,
    /// Prior centre offset from the true start, metres east and north.
    #[arg(long, default_value = "900,-900", allow_hyphen_values = true)]
    prior_offset: String,
    /// Prior standard deviation, metres.
    #[arg(long, default_value_t = 900.0, allow_hyphen_values = true, value_parser = crate::args::positive)]
    sigma: f64,
    /// Number of particles.
    #[arg(long, default_value_t = 30_000, value_parser = crate::args::count)]
    particles: usize,
    /// σ of the Gaussian similarity model; by default the model's own
    /// (`rewag calibrate --write`), or else the paper's 0.1.
    #[arg(long, allow_hyphen_values = true, value_parser = crate::args::positive)]
    similarity_sigma: Option<f64>,
    /// Also log every frame to a Rerun recording file, `.rrd` (a build
    /// with `--features rerun`).
    #[arg(long, value_name = "FILE.rrd")]
    rerun: Option<PathBuf>,
}

pub fn run(a: DemoArgs) -> Result<()> {
    let start = Instant::now();
    let model_path = a
        .model
        .clone()
        .unwrap_or_else(|| default_model(SHIPPED_MODEL));
    let filter = crate::flags::FilterArgs::new(a.particles, a.similarity_sigma, a.seed);
    let drive_args = DriveArgs::from_spec(&rewag_eval::DriveSpec::synthetic(
        a.seed,
        a.frames,
        90.0,
        Condition::Sunny,
        0.0,
    ));
    filter.config(None, &drive_args)?;
    crate::args::writable_folder(&a.out)?;
    crate::recording::check(a.rerun.clone().map(crate::recording::Sink::File).as_ref())?;
    let model = load_model(&model_path)?;
    let config = filter.config_for(&model, &drive_args)?;
    let city = City::new(CityConfig {
        seed: a.seed,
        style: Style::Grid,
        size: a.size_km * 1000.0,
        origin: None,
    })
    .context("building the demo city")?;
    let grid = TileGrid::with_tiling(*city.area(), model.tiling_or_paper())?;
    eprintln!(
        "[1/3] database: {} × {} tiles of {} m every {} m over a {} km grid city (seed {})",
        grid.cols(),
        grid.rows(),
        grid.tile_side(),
        grid.stride(),
        a.size_km,
        a.seed
    );
    let db_path = a.out.join(format!(
        "city-{}-{}.db.safetensors",
        a.seed,
        &model.hash()[..12]
    ));
    let mut source = CitySource { city: &city };
    let tile_px = model.config.tile_px();
    let db = match rewag_db::built(&db_path, &model, &source, &grid, tile_px) {
        Some(db) => {
            eprintln!(
                "      reusing {} (same model, grid and city)",
                db_path.display()
            );
            db
        }
        None => build_db(&db_path, &model, &mut source, grid, None, 64)?,
    };
    let drive = drive_args.drive(&city)?;
    let [e, n] = crate::grid::numbers::<2>("prior-offset", &a.prior_offset)?;
    let t0 = drive.frames[0].truth.position;
    let prior = Initialization::Gaussian {
        centre: Enu::new(t0.x + e, t0.y + n),
        sigma: a.sigma,
    };
    eprintln!(
        "[2/3] localizing {} frames (90° FOV, 2% odometry, 3.6° compass noise), {} particles, prior {:.0} m off with σ {} m",
        drive.frames.len(),
        a.particles,
        (e * e + n * n).sqrt(),
        a.sigma
    );
    let map = city_map(&city, &grid, 1024);
    let outputs = OutputArgs {
        out: Some(a.out.clone()),
        clouds: Vec::new(),
        start_time: chrono::DateTime::UNIX_EPOCH,
        rerun: a.rerun.clone(),
        rerun_connect: None,
    };
    let (steps, summary) = localize_and_write(
        &model,
        &db,
        &config,
        prior,
        drive.frames.len(),
        |k| Ok(drive_args.frame(&city, &drive, k, &model, &config)),
        Some(&map),
        &outputs,
    )?;
    let summary = summary.context("the synthetic drive has truth")?;
    eprintln!("[3/3] done in {:.0} s", start.elapsed().as_secs_f64());
    println!("{}", output::table_header());
    println!(
        "{}",
        output::table_row(&format!("demo: grid city seed {}", a.seed), &summary)
    );
    println!("{}", output::Latency::of(&steps).line(a.particles));
    println!(
        "{} — figures: track.png, error.png, particles-*.png; track: track.csv, track.geojson, track.gpx",
        a.out.display()
    );
    Ok(())
}
