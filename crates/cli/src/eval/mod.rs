//! `rewag eval`: the paper's experiments on synthetic cities, printed in
//! the paper's columns (final error, final std, convergence time, average
//! error). Glue over `rewag_eval`, which runs them; runs differ by drive
//! seed.

use crate::db::{load_model, progress_printer};
use crate::demo::{default_model, SHIPPED_MODEL};
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use rewag_eval::{mean_of, wilson_interval, ArmResult, Event, HeadingErrors, Models, Settings};
use rewag_localize::output;
use rewag_world::{Condition, Style};
use std::path::PathBuf;

mod retrieval;

#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Experiment {
    /// Grid city ≥ 10 km², 90° FOV, prior 1.3 km off with σ 900 m.
    C1,
    /// As C-1 with the prior 600 m off, σ 300 m.
    C3,
    /// Organic city with a river, 72° FOV, overcast, camera mounted at 30°.
    Boston,
    /// A small area of 32 × 32 tiles, prior 80 m off.
    Kitti,
    /// C-1 with the pose-aware, heading-only and no-pose models.
    Pose,
    /// C-1 with systematic resampling at ESS < 98% vs multinomial every step.
    Resampling,
    /// Boston-like with and without Fancy PCA in training.
    FancyPca,
    /// Retrieval on a held-out organic city (seed 303, 2 km, every tile):
    /// recall@1, @5, @1% and hit rate for each model given, at the
    /// `--fov` and in each `--condition` asked for.
    Retrieval,
}

/// Where `rewag eval retrieval` takes its views.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum RetrievalViews {
    /// Random road poses, random headings.
    Random,
    /// The frames of drives, looking along the road.
    Drives,
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// Which experiment.
    experiment: Experiment,
    /// Drive seeds to run (one table row each, then their mean).
    #[arg(long, default_value_t = 3)]
    runs: u64,
    /// Folder for the databases (reused across runs and experiments).
    #[arg(long, default_value = "out/eval")]
    out: PathBuf,
    /// The pose-aware model.
    #[arg(long)]
    model: Option<PathBuf>,
    /// The model without pose input (for `pose`).
    #[arg(long)]
    nopose_model: Option<PathBuf>,
    /// The heading-only model (for `pose`; skipped when absent).
    #[arg(long)]
    heading_model: Option<PathBuf>,
    /// The model trained without Fancy PCA (for `fancy-pca`).
    #[arg(long)]
    no_pca_model: Option<PathBuf>,
    /// Number of particles (default 30,000, the paper's; 60,000 without a
    /// trusted compass for a heading-bins model, as `localize`). Checked
    /// by the experiments that run a filter, not by `retrieval`.
    #[arg(long)]
    particles: Option<usize>,
    /// σ of the Gaussian similarity model, for every model; by default each
    /// model's own (`rewag calibrate --write`), or else the paper's 0.1.
    #[arg(long)]
    similarity_sigma: Option<f64>,
    /// Instead of one σ for every model, each model's own: the RMS gap
    /// between the best tile's score and the true tile's at the true pose,
    /// over 500 views of the held-out validation city (organic, seed 202)
    /// at the experiment's FOV and condition.
    #[arg(long, conflicts_with = "similarity_sigma")]
    calibrate_sigma: bool,
    /// With `--calibrate-sigma`: use this multiple of each model's own
    /// noise as its σ (one rule for every model; 1 = the noise itself).
    #[arg(long, default_value_t = 1.0, requires = "calibrate_sigma")]
    sigma_scale: f64,
    /// Temper frames whose measurement alone would leave an ESS below this
    /// fraction of the particles (see `localize --tempering-ess`).
    #[arg(long)]
    tempering_ess: Option<f64>,
    /// Ground views for `retrieval`.
    #[arg(long, default_value_t = 2000)]
    queries: usize,
    /// The city `retrieval` measures on (2 km); the default is the held-out
    /// one. A training city's seed (101–116) tells overfitting from a task
    /// that is hard everywhere.
    #[arg(long, default_value_t = 303)]
    retrieval_seed: u64,
    /// Layout of the `retrieval` city.
    #[arg(long, default_value = "organic")]
    retrieval_style: Style,
    /// Side of the `retrieval` city, kilometres (the training cities: 3).
    #[arg(long, default_value_t = 2.0)]
    retrieval_size_km: f64,
    /// `retrieval` scores each tile for a pose-aware model at the best of
    /// an N × N grid of in-tile offsets (cell centres): 3, the issue's
    /// protocol, or 1, the tile centre only.
    #[arg(long, default_value_t = 3, value_parser = clap::value_parser!(u16).range(1..=9))]
    retrieval_offsets: u16,
    /// Horizontal FOV of the `retrieval` views, degrees (the paper's
    /// training views are 90°, its Boston camera 72°).
    #[arg(long, visible_alias = "fov", default_value_t = 90.0, value_parser = crate::args::fov_deg)]
    retrieval_fov: f64,
    /// Where the `retrieval` views are taken: `random` road poses looking
    /// any way (the protocol), or the frames of `drives` through
    /// the city as `rewag eval` drives them, each looking along its road as
    /// a localizer's camera does.
    #[arg(long, value_enum, default_value_t = RetrievalViews::Random)]
    retrieval_views: RetrievalViews,
    /// Lighting of the `retrieval` views, comma-separated: sunny, overcast,
    /// dusk (one table row per model and condition).
    #[arg(
        long,
        visible_alias = "condition",
        value_delimiter = ',',
        default_value = "sunny,overcast"
    )]
    retrieval_condition: Vec<Condition>,
    /// Side of the tiles, metres, for model files that do not record the
    /// side they were trained on (default 60, the paper's); a model that
    /// records one always gets its own.
    #[arg(long, value_name = "METRES")]
    tile_side: Option<f64>,
    /// Distance between tile centres, metres, of the localization database
    /// and of the grids σ is calibrated and retrieval measured on (default:
    /// as the model was trained; for the shipped one 60 m, the paper's grid
    /// of cells; 30 halves every particle's distance to its nearest tile
    /// centre).
    #[arg(long, value_name = "METRES")]
    tile_stride: Option<f64>,
    /// Localize without a compass (vehicle-frame odometry, a heading per
    /// particle; see `localize --no-compass`).
    #[arg(long)]
    no_compass: bool,
    /// The drives' simulated compass noise, degrees (default 3.6); above 5°
    /// the localizer weighs it as a likelihood instead of trusting it.
    #[arg(long, conflicts_with = "no_compass", value_parser = crate::args::non_negative)]
    compass_sigma: Option<f64>,
    /// Heading noise per frame for particles with their own headings,
    /// degrees (see `localize --heading-noise`).
    #[arg(long, default_value_t = 1.0, value_parser = crate::args::non_negative)]
    heading_noise: f64,
}

fn model_or_default(given: &Option<PathBuf>, name: &str) -> PathBuf {
    given.clone().unwrap_or_else(|| default_model(name))
}

impl Experiment {
    /// The library's experiment; `None` for retrieval (no filter).
    fn localization(self) -> Option<rewag_eval::Experiment> {
        use rewag_eval::Experiment as E;
        Some(match self {
            Self::C1 => E::C1,
            Self::C3 => E::C3,
            Self::Boston => E::Boston,
            Self::Kitti => E::Kitti,
            Self::Pose => E::Pose,
            Self::Resampling => E::Resampling,
            Self::FancyPca => E::FancyPca,
            Self::Retrieval => return None,
        })
    }
}

impl EvalArgs {
    /// The runs' settings for a main model with `turns` turns per tile.
    fn settings(&self, turns: usize) -> Settings {
        let compass = rewag_localize::Compass::of(self.no_compass, self.compass_sigma);
        Settings {
            out: self.out.clone(),
            runs: self.runs.max(1),
            particles: self
                .particles
                .unwrap_or_else(|| compass.default_particles(turns)),
            similarity_sigma: self.similarity_sigma,
            calibrated_sigma_scale: self.calibrate_sigma.then_some(self.sigma_scale),
            tempering_ess: self.tempering_ess,
            tile_side: self.tile_side,
            tile_stride: self.tile_stride,
            no_compass: self.no_compass,
            compass_sigma: self.compass_sigma,
            heading_noise: self.heading_noise,
        }
    }
}

/// Prints what a run reports: σ and database progress on stderr, each
/// drive's table row on stdout as it finishes.
fn printer() -> impl FnMut(Event<'_>) {
    let mut db = progress_printer("build-db");
    move |e| match e {
        Event::Sigma { arm, sigma, from } => eprintln!("{arm}: σ = {sigma:.4} ({from})"),
        Event::Database(p) => db(p),
        Event::Reused { path } => {
            eprintln!("reusing {} (same model, grid and city)", path.display())
        }
        Event::Drive { arm, drive } => {
            println!(
                "{}",
                output::table_row(&format!("{arm}, drive {}", drive.run), &drive.summary)
            );
            if let (Some(err), Some(spread)) = (drive.heading_error, drive.heading_spread) {
                eprintln!(
                    "{arm}, drive {}: final heading error {err:.1}° (spread {spread:.1}°)",
                    drive.run
                );
            }
        }
    }
}

/// An arm's closing rows: the mean, the mean of the drives that converged
/// (accuracy and robustness read apart), the rate's interval and the
/// heading errors.
fn print_arm(a: &ArmResult) {
    let name = &a.name;
    let headings = HeadingErrors(
        a.drives
            .iter()
            .filter_map(|d| Some((d.heading_error?, d.summary.convergence_step.is_some())))
            .collect(),
    );
    if !headings.0.is_empty() {
        eprintln!("{name}: {headings}");
    }
    println!(
        "{}",
        output::table_row(&format!("**{name}, mean**"), &a.mean)
    );
    let converged = a.converged();
    let n = a.drives.len();
    if !converged.is_empty() && converged.len() < n {
        let label = format!("{name}, {} of {n} converged", converged.len());
        println!("{}", output::table_row(&label, &mean_of(&converged)));
    }
    if n > 1 {
        let (lo, hi) = wilson_interval(converged.len(), n);
        eprintln!(
            "{name}: converged on {} of {n} drives; 95% interval of the rate {:.0}–{:.0}% (Wilson)",
            converged.len(),
            100.0 * lo,
            100.0 * hi
        );
    }
}

pub fn run(a: EvalArgs) -> Result<()> {
    anyhow::ensure!(
        a.sigma_scale.is_finite() && a.sigma_scale > 0.0,
        "--sigma-scale must be a positive number, got {}",
        a.sigma_scale
    );
    let main = load_model(&model_or_default(&a.model, SHIPPED_MODEL))?;
    let settings = a.settings(main.config.turns());
    crate::flags::note_particles(a.particles, settings.particles);
    let Some(experiment) = a.experiment.localization() else {
        return retrieval::run(&a, &main, &settings);
    };
    // Bad filter settings are refused before any model loads or database
    // is built; then every model the experiment needs loads before the
    // first run, so that a wrong path fails at once.
    crate::args::particles_fit(settings.particles)?;
    settings
        .validate()
        .context("--particles / --similarity-sigma / --tempering-ess")?;
    let load = |p: &Option<PathBuf>| p.as_deref().map(load_model).transpose();
    let nopose = match experiment {
        rewag_eval::Experiment::Pose => Some(load_model(&model_or_default(
            &a.nopose_model,
            "synthetic-small-nopose.safetensors",
        ))?),
        _ => None,
    };
    let heading = load(&a.heading_model)?;
    if experiment == rewag_eval::Experiment::Pose && heading.is_none() {
        eprintln!("(no heading-only model given: --heading-model FILE)");
    }
    let no_pca = load(&a.no_pca_model)?;
    if experiment == rewag_eval::Experiment::FancyPca && no_pca.is_none() {
        bail!("give the model trained without Fancy PCA: --no-pca-model FILE");
    }
    let models = Models {
        main: &main,
        nopose: nopose.as_ref(),
        heading: heading.as_ref(),
        no_pca: no_pca.as_ref(),
    };
    println!("{}", output::table_header());
    let mut report = printer();
    for arm in experiment.arms(&models)? {
        let result = settings.run_arm(&arm, &mut report)?;
        print_arm(&result);
    }
    Ok(())
}
