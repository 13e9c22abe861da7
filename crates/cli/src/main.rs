//! The `rewag` command line: parses arguments and calls the library crates.

use anyhow::Result;
use clap::{Parser, Subcommand};

mod args;
mod bench;
mod calibrate;
mod db;
mod demo;
mod eval;
mod grid;
mod localize;
mod source;
mod train;
mod world;

/// mimalloc keeps freed pages for reuse: with the system allocator every
/// large tensor of a training step was a fresh mapping whose pages the
/// kernel faulted in and zeroed anew (a fifth of a step's time; README,
/// Performance).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// rewag — localize a vehicle without GPS by matching limited-FOV camera
/// frames against satellite imagery, fused over time by a particle filter
/// (ReWAG / ReWAG*).
///
/// Conventions: latitude/longitude are WGS84 degrees; positions inside are
/// metres east/north of the search area's origin; headings are degrees
/// clockwise from north.
#[derive(Parser)]
#[command(name = "rewag", version, about, long_about)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Cut a search area into square tiles and describe the grid (optionally
    /// as GeoJSON, to check it over a map).
    Grid(grid::GridArgs),
    /// Find the tile and in-tile offset of a latitude/longitude.
    Locate(grid::LocateArgs),
    /// Build a synthetic city and write its overview, a drive, sample
    /// tiles, street views and panoramas, and optional dataset exports.
    World(world::WorldArgs),
    /// Train the pose-aware Siamese network on a synthetic city (TOML config).
    Train(train::TrainArgs),
    /// Compute the tile descriptors of a search area with a model, into a
    /// memory-mapped database file (resumes an interrupted build).
    BuildDb(db::BuildDbArgs),
    /// Localize a sequence of camera frames against a database: track,
    /// per-step table and figures.
    Localize(localize::LocalizeArgs),
    /// The main job: a synthetic city, its database and a drive, localized
    /// with the shipped weights; prints the paper-style table.
    Demo(demo::DemoArgs),
    /// The paper's experiments on synthetic cities, as tables.
    Eval(eval::EvalArgs),
    /// Measure a model's noise on held-out views and store the similarity σ
    /// it calls for in the model file (used by demo, localize and eval).
    Calibrate(calibrate::CalibrateArgs),
    /// Measure whole pipelines: medians, and ratios against a reference run
    /// in the same process.
    Bench(bench::BenchArgs),
}

fn main() -> Result<()> {
    match Cli::parse().command {
        Command::Grid(a) => grid::run(a),
        Command::Locate(a) => grid::locate(a),
        Command::World(a) => world::run(a),
        Command::Train(a) => train::run(a),
        Command::BuildDb(a) => db::run(a),
        Command::Localize(a) => localize::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Calibrate(a) => calibrate::run(a),
        Command::Bench(a) => bench::run(a),
    }
}
