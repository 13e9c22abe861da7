//! The `rewag` command line: parses arguments and calls the library crates.

use anyhow::Result;
use clap::{Parser, Subcommand};

mod args;
mod bench;
mod calibrate;
mod db;
mod demo;
mod ensemble;
mod eval;
mod flags;
mod grid;
mod localize;
mod recording;
mod source;
mod stream;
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
    /// Join trained models of one architecture into one model file that
    /// scores with their mean (an ensemble; build its databases anew).
    Ensemble(ensemble::EnsembleArgs),
    /// Measure whole pipelines: medians, and ratios against a reference run
    /// in the same process.
    Bench(bench::BenchArgs),
}

/// A user error prints its message and causes, never a backtrace (with
/// `RUST_BACKTRACE` set, anyhow's `Debug` would print one); a bug panics
/// and keeps Rust's panic report.
fn main() -> std::process::ExitCode {
    match run(Cli::parse().command) {
        Ok(()) => std::process::ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("{}", report(&e));
            std::process::ExitCode::FAILURE
        }
    }
}

/// "Error: …" and each cause on its own line, leaving out a cause whose
/// text the line before already ends with (an I/O error wrapped with its
/// path would otherwise print twice).
fn report(e: &anyhow::Error) -> String {
    let mut out = format!("Error: {e}");
    let mut last = e.to_string();
    for cause in e.chain().skip(1) {
        let text = cause.to_string();
        if !last.ends_with(&text) {
            out.push_str(&format!("\n  caused by: {text}"));
        }
        last = text;
    }
    out
}

fn run(command: Command) -> Result<()> {
    match command {
        Command::Grid(a) => grid::run(a),
        Command::Locate(a) => grid::locate(a),
        Command::World(a) => world::run(a),
        Command::Train(a) => train::run(a),
        Command::BuildDb(a) => db::run(a),
        Command::Localize(a) => localize::run(a),
        Command::Demo(a) => demo::run(a),
        Command::Eval(a) => eval::run(a),
        Command::Calibrate(a) => calibrate::run(a),
        Command::Ensemble(a) => ensemble::run(a),
        Command::Bench(a) => bench::run(a),
    }
}

#[cfg(test)]
mod tests {
    use super::report;

    #[test]
    fn a_cause_repeated_at_the_end_of_its_context_is_printed_once() {
        let io = std::io::Error::new(std::io::ErrorKind::NotFound, "No such file");
        let e = anyhow::Error::new(io)
            .context("m.safetensors: No such file")
            .context("loading the model m.safetensors");
        assert_eq!(
            report(&e),
            "Error: loading the model m.safetensors\n  caused by: m.safetensors: No such file"
        );
    }
}
