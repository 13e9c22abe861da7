//! `rewag eval`: the paper's experiments on synthetic cities, printed in
//! the paper's columns (final error, final std, convergence time, average
//! error). Each experiment is one command; runs differ by drive seed.

use crate::db::{build_db, load_model};
use crate::demo::default_model;
use crate::localize::{run_frames, DriveArgs, FilterArgs};
use crate::source::CitySource;
use anyhow::{bail, Context, Result};
use clap::{Args, ValueEnum};
use rewag_filter::{Initialization, RunSummary};
use rewag_geo::{Enu, TileGrid};
use rewag_localize::{output, LocalizerConfig};
use rewag_net::Model;
use rewag_world::{City, CityConfig, Condition, Style};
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
    /// recall@1, @5, @1% and hit rate for each model given, sunny and overcast.
    Retrieval,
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
    /// Number of particles.
    #[arg(long, default_value_t = 30_000)]
    particles: usize,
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
    /// Lighting of the `retrieval` views, comma-separated: sunny, overcast,
    /// dusk (one table row per model and condition).
    #[arg(
        long,
        visible_alias = "condition",
        value_delimiter = ',',
        default_value = "sunny,overcast"
    )]
    retrieval_condition: Vec<Condition>,
    /// Distance between tile centres, metres, of the localization database
    /// and of the grids σ is calibrated and retrieval measured on (default:
    /// the 60 m tile side, the paper's non-overlapping grid; 30 keeps every
    /// particle within a quarter tile of its tile's centre).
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

/// One experimental setting.
#[derive(Debug, Clone)]
struct Scenario {
    city: CityConfig,
    frames: usize,
    fov: f64,
    condition: Condition,
    mount_yaw: f64,
    prior_distance: f64,
    sigma: f64,
}

impl Scenario {
    fn c1() -> Self {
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
    fn c3() -> Self {
        Self {
            prior_distance: 600.0,
            sigma: 300.0,
            frames: 150,
            ..Self::c1()
        }
    }
    fn boston() -> Self {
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
    fn kitti() -> Self {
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

struct Evaluator {
    out: PathBuf,
    runs: u64,
    particles: usize,
    /// The σ asked for (`None`: each model's own, or the paper's).
    similarity_sigma: Option<f64>,
    calibrate_sigma: bool,
    sigma_scale: f64,
    tempering_ess: Option<f64>,
    tile_stride: f64,
    no_compass: bool,
    compass_sigma: Option<f64>,
    heading_noise: f64,
}

/// A city with the grid of all its tiles: where retrieval is measured (by
/// default a 2 km organic city none of the models trained on) and σ
/// calibrated (the validation city).
struct HeldOutCity {
    city: City,
    grid: TileGrid,
}

impl HeldOutCity {
    /// The city's 60 m tiles centred every `stride` metres.
    fn new(seed: u64, style: Style, size: f64, stride: f64) -> Result<Self> {
        let city = City::new(CityConfig {
            seed,
            style,
            size,
            origin: None,
        })?;
        let grid = TileGrid::with_stride(*city.area(), TileGrid::DEFAULT_TILE_SIDE, stride)?;
        Ok(Self { city, grid })
    }

    /// `model`'s descriptors of every tile.
    fn tiles(&self, model: &Model) -> Vec<f32> {
        let px = model.config.sat_size[1] as u32;
        rewag_train::eval::tile_descriptors(model, &self.city, &self.grid, px, 64)
    }

    /// Retrieval of `queries` road views at the model's view size.
    /// `offsets`: the pose-aware offset grid's side (see `rewag_train::eval`).
    fn recall(
        &self,
        model: &Model,
        tiles: &[f32],
        queries: usize,
        (fov, condition, offsets): (f64, Condition, usize),
        seed: u64,
    ) -> rewag_train::eval::Recall {
        use rand::SeedableRng;
        let [h, w] = model.config.ground_size;
        rewag_train::eval::recall(
            model,
            &self.city,
            &self.grid,
            tiles,
            queries,
            fov,
            [w as u32, h as u32],
            condition,
            offsets,
            &mut rand_pcg::Pcg64Mcg::seed_from_u64(seed),
        )
    }
}

/// A model's measurement noise in similarity units (see
/// `EvalArgs::calibrate_sigma`): the RMS gap between the best tile's score
/// and the true tile's at the true pose, over `views` road views of the
/// validation city (organic, seed 202, 2 km; no test city) at `fov` and
/// `condition`, on its tiles centred every `stride` metres — the stride of
/// the database the σ will be used with.
pub(crate) fn measurement_noise(
    model: &Model,
    (fov, condition): (f64, Condition),
    stride: f64,
    views: usize,
) -> Result<f64> {
    let val = HeldOutCity::new(202, Style::Organic, 2000.0, stride)?;
    let tiles = val.tiles(model);
    Ok(val
        .recall(
            model,
            &tiles,
            views,
            (fov, condition, rewag_train::eval::ISSUE_OFFSETS),
            202,
        )
        .gap)
}

impl Evaluator {
    /// The localizer's settings for one run, checked.
    fn filter(
        &self,
        similarity_sigma: f64,
        multinomial: bool,
        seed: u64,
        drive: &DriveArgs,
    ) -> Result<LocalizerConfig> {
        FilterArgs {
            multinomial_every_step: multinomial,
            tempering_ess: self.tempering_ess,
            no_compass: self.no_compass,
            heading_noise: self.heading_noise,
            ..FilterArgs::new(self.particles, Some(similarity_sigma), seed)
        }
        .config(None, drive)
    }

    /// Mean over runs of one (scenario, model, filter) combination,
    /// printing each run's row.
    fn run(
        &self,
        name: &str,
        s: &Scenario,
        model: &Model,
        multinomial: bool,
    ) -> Result<RunSummary> {
        let city = City::new(s.city).context("building the city")?;
        let side = TileGrid::DEFAULT_TILE_SIDE;
        let grid =
            TileGrid::with_stride(*city.area(), side, self.tile_stride).context("--tile-stride")?;
        let stride = if self.tile_stride == side {
            String::new()
        } else {
            format!("-stride{}", self.tile_stride)
        };
        let db_path = self.out.join(format!(
            "{:?}-{}-{}-{}{stride}.db.safetensors",
            s.city.style,
            s.city.seed,
            s.city.size,
            &model.hash()[..12]
        ));
        let db = build_db(
            &db_path,
            model,
            &mut CitySource { city: &city },
            grid,
            None,
            64,
        )?;
        let similarity_sigma = if self.calibrate_sigma {
            let noise = measurement_noise(model, (s.fov, s.condition), self.tile_stride, 500)?;
            let sigma = self.sigma_scale * noise;
            eprintln!(
                "{name}: σ = {} × the calibrated noise {noise:.3} = {sigma:.3}",
                self.sigma_scale
            );
            sigma
        } else {
            let (sigma, from) =
                crate::localize::similarity_sigma(self.similarity_sigma, model.similarity_sigma);
            eprintln!("{name}: σ = {sigma} ({from})");
            sigma
        };
        let mut rows = Vec::new();
        // Final heading errors (degrees) of runs that estimate a heading.
        let mut heading_errors: Vec<(f64, bool)> = Vec::new();
        for run in 0..self.runs {
            let drive_args = DriveArgs {
                compass_sigma: self.compass_sigma,
                ..DriveArgs::synthetic(1000 + run, s.frames, s.fov, s.condition, s.mount_yaw)
            };
            let drive = drive_args.drive(&city)?;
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
            let config = self.filter(similarity_sigma, multinomial, run + 1, &drive_args)?;
            let steps = run_frames(
                model,
                &db,
                &config,
                prior,
                drive.frames.len(),
                |k| Ok(drive_args.frame(&city, &drive, k, model, &config)),
                |_, _| Ok(()),
                true,
            )?;
            let summary = output::summary(&steps, grid.tile_side()).context("truth is known")?;
            println!(
                "{}",
                output::table_row(&format!("{name}, drive {run}"), &summary)
            );
            if let (Some(last), Some(f)) = (steps.last(), drive.frames.last()) {
                if let Some(h) = last.estimate.heading {
                    let err = rewag_geo::heading::diff_rad(h, f.camera_heading)
                        .abs()
                        .to_degrees();
                    eprintln!(
                        "{name}, drive {run}: final heading error {err:.1}° (spread {:.1}°)",
                        last.estimate
                            .heading_spread
                            .unwrap_or(f64::NAN)
                            .to_degrees()
                    );
                    heading_errors.push((err, summary.convergence_step.is_some()));
                }
            }
            rows.push(summary);
        }
        if !heading_errors.is_empty() {
            eprintln!("{name}: {}", heading_line(&heading_errors));
        }
        let mean = mean_of(&rows);
        println!("{}", output::table_row(&format!("**{name}, mean**"), &mean));
        // Over many drives some converge and some do not: the mean of
        // those that did, so that accuracy and robustness read apart.
        let converged: Vec<RunSummary> = rows
            .iter()
            .filter(|r| r.convergence_step.is_some())
            .copied()
            .collect();
        if !converged.is_empty() && converged.len() < rows.len() {
            let label = format!("{name}, {} of {} converged", converged.len(), rows.len());
            println!("{}", output::table_row(&label, &mean_of(&converged)));
        }
        if rows.len() > 1 {
            // How far a count of converged drives pins down the rate: 19
            // and 20 of 20 are not told apart.
            let (lo, hi) = wilson_interval(converged.len(), rows.len());
            eprintln!(
                "{name}: converged on {} of {} drives; 95% interval of the rate {:.0}–{:.0}% (Wilson)",
                converged.len(),
                rows.len(),
                100.0 * lo,
                100.0 * hi
            );
        }
        Ok(mean)
    }
}

/// "final heading error: median 1.2°, 9 of 10 within 5°" over all runs, and
/// the median over the converged ones.
fn heading_line(errors: &[(f64, bool)]) -> String {
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v.get(v.len() / 2).copied().unwrap_or(f64::NAN)
    };
    let mut all: Vec<f64> = errors.iter().map(|e| e.0).collect();
    let mut conv: Vec<f64> = errors.iter().filter(|e| e.1).map(|e| e.0).collect();
    let within = all.iter().filter(|e| **e <= 5.0).count();
    format!(
        "final heading error: median {:.1}°, {within} of {} within 5°; over the {} converged: median {:.1}°, {} within 5°",
        median(&mut all),
        all.len(),
        conv.len(),
        median(&mut conv),
        conv.iter().filter(|e| **e <= 5.0).count()
    )
}

/// The Wilson score interval (95%) of a rate seen as `k` of `n`.
fn wilson_interval(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (z, n) = (1.96f64, n as f64);
    let p = k as f64 / n;
    let denom = 1.0 + z * z / n;
    let centre = (p + z * z / (2.0 * n)) / denom;
    let half = z / denom * (p * (1.0 - p) / n + z * z / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// Column means of runs; the convergence time only when every run converged.
fn mean_of(rows: &[RunSummary]) -> RunSummary {
    let n = rows.len().max(1) as f64;
    let converged: Vec<usize> = rows.iter().filter_map(|r| r.convergence_step).collect();
    RunSummary {
        steps: rows.first().map_or(0, |r| r.steps),
        final_error: rows.iter().map(|r| r.final_error).sum::<f64>() / n,
        final_spread: rows.iter().map(|r| r.final_spread).sum::<f64>() / n,
        average_error: rows.iter().map(|r| r.average_error).sum::<f64>() / n,
        convergence_step: (converged.len() == rows.len() && !rows.is_empty())
            .then(|| converged.iter().sum::<usize>() / converged.len()),
    }
}

fn model_or_default(given: &Option<PathBuf>, name: &str) -> PathBuf {
    given.clone().unwrap_or_else(|| default_model(name))
}

pub fn run(a: EvalArgs) -> Result<()> {
    anyhow::ensure!(
        a.sigma_scale.is_finite() && a.sigma_scale > 0.0,
        "--sigma-scale must be a positive number, got {}",
        a.sigma_scale
    );
    let ev = Evaluator {
        out: a.out.clone(),
        runs: a.runs.max(1),
        particles: a.particles,
        similarity_sigma: a.similarity_sigma,
        calibrate_sigma: a.calibrate_sigma,
        sigma_scale: a.sigma_scale,
        tempering_ess: a.tempering_ess,
        tile_stride: a.tile_stride.unwrap_or(TileGrid::DEFAULT_TILE_SIDE),
        no_compass: a.no_compass,
        compass_sigma: a.compass_sigma,
        heading_noise: a.heading_noise,
    };
    let main = load_model(&model_or_default(&a.model, "synthetic-small.safetensors"))?;
    // Retrieval runs no filter; every other experiment refuses bad filter
    // settings before any database is built.
    if a.experiment == Experiment::Retrieval {
        return retrieval::run(&a, &main, ev.tile_stride);
    }
    let (sigma, _) = crate::localize::similarity_sigma(ev.similarity_sigma, None);
    let probe = DriveArgs {
        compass_sigma: ev.compass_sigma,
        ..DriveArgs::synthetic(0, 1, 90.0, Condition::Sunny, 0.0)
    };
    ev.filter(sigma, false, 0, &probe)?;
    println!("{}", output::table_header());
    match a.experiment {
        Experiment::C1 => {
            ev.run("C-1-like", &Scenario::c1(), &main, false)?;
        }
        Experiment::C3 => {
            ev.run("C-3-like", &Scenario::c3(), &main, false)?;
        }
        Experiment::Boston => {
            ev.run("Boston-like", &Scenario::boston(), &main, false)?;
        }
        Experiment::Kitti => {
            ev.run("KITTI-like", &Scenario::kitti(), &main, false)?;
        }
        Experiment::Pose => {
            // Every model loads before the first run: a wrong path fails at
            // once. The heading-only model is skipped when not asked for.
            let heading = a.heading_model.as_deref().map(load_model).transpose()?;
            let nopose = load_model(&model_or_default(
                &a.nopose_model,
                "synthetic-small-nopose.safetensors",
            ))?;
            ev.run("C-1, pose-aware", &Scenario::c1(), &main, false)?;
            match &heading {
                Some(m) => {
                    ev.run("C-1, heading only", &Scenario::c1(), m, false)?;
                }
                None => eprintln!("(no heading-only model given: --heading-model FILE)"),
            }
            ev.run("C-1, no pose (WAG)", &Scenario::c1(), &nopose, false)?;
        }
        Experiment::Resampling => {
            ev.run(
                "C-1, systematic at ESS < 98%",
                &Scenario::c1(),
                &main,
                false,
            )?;
            ev.run("C-1, multinomial every step", &Scenario::c1(), &main, true)?;
        }
        Experiment::Retrieval => unreachable!("handled above"),
        Experiment::FancyPca => {
            let Some(p) = &a.no_pca_model else {
                bail!("give the model trained without Fancy PCA: --no-pca-model FILE");
            };
            let no_pca = load_model(p)?;
            ev.run("Boston-like, Fancy PCA", &Scenario::boston(), &main, false)?;
            ev.run(
                "Boston-like, no Fancy PCA",
                &Scenario::boston(),
                &no_pca,
                false,
            )?;
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::mean_of;
    use rewag_filter::RunSummary;

    fn run(final_error: f64, convergence_step: Option<usize>) -> RunSummary {
        RunSummary {
            steps: 10,
            final_error,
            final_spread: 2.0 * final_error,
            average_error: 3.0 * final_error,
            convergence_step,
        }
    }

    #[test]
    fn wilson_interval_by_hand() {
        use super::wilson_interval;
        // 19 of 20: p 0.95, z² / n 0.19208; centre 1.04604 / 1.19208,
        // half 1.64418 · √(0.002375 + 0.002401).
        let (lo, hi) = wilson_interval(19, 20);
        assert!(
            (lo - 0.7639).abs() < 1e-3 && (hi - 0.9911).abs() < 1e-3,
            "{lo} {hi}"
        );
        // 20 of 20: the upper end is 1, the lower 0.839.
        let (lo, hi) = wilson_interval(20, 20);
        assert!((lo - 0.8389).abs() < 1e-3 && hi == 1.0, "{lo} {hi}");
        assert_eq!(wilson_interval(0, 0), (0.0, 1.0));
    }

    #[test]
    fn means_and_convergence_only_when_all_converged() {
        let rows = [run(10.0, Some(4)), run(20.0, Some(8)), run(300.0, None)];
        let all = mean_of(&rows);
        assert_eq!(all.final_error, 110.0);
        assert_eq!(all.final_spread, 220.0);
        assert_eq!(all.average_error, 330.0);
        assert_eq!(all.convergence_step, None);
        let converged = mean_of(&rows[..2]);
        assert_eq!(converged.final_error, 15.0);
        assert_eq!(converged.convergence_step, Some(6));
        assert_eq!(mean_of(&[]).convergence_step, None);
    }
}
