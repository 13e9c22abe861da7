//! `rewag calibrate`: measure a model's noise and store the σ its scores
//! call for in the model file, where `demo`, `localize` and `eval` find it.

use crate::db::load_model;
use anyhow::{ensure, Context, Result};
use clap::Args;
use rewag_world::Condition;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct CalibrateArgs {
    /// The model file.
    #[arg(long)]
    model: PathBuf,
    /// Camera field of view of the frames it will localize, degrees.
    #[arg(long, default_value_t = 90.0, value_parser = crate::args::fov_deg)]
    fov: f64,
    /// Lighting of those frames: sunny, overcast or dusk.
    #[arg(long, default_value = "sunny")]
    condition: Condition,
    /// Side of the tiles, metres, for a model file that does not record the
    /// side it was trained on (default 60, the paper's).
    #[arg(long, value_name = "METRES")]
    tile_side: Option<f64>,
    /// Metres between tile centres of the databases it will be used with
    /// (default: as the model was trained, for the shipped one 60, the
    /// paper's grid of cells; 30: `build-db --tile-stride 30`).
    #[arg(long, value_name = "METRES")]
    tile_stride: Option<f64>,
    /// σ is this multiple of the measured noise. Consecutive frames see
    /// much the same scene, so their errors are not independent; 2 is the
    /// rule the README's evaluations use for every model.
    #[arg(long, default_value_t = 2.0)]
    sigma_scale: f64,
    /// Validation views to measure the noise on.
    #[arg(long, default_value_t = 500)]
    views: usize,
    /// Use the model mirrored or not (true / false; default: as the file
    /// says): each view and tile also described as its mirror image, a
    /// score the mean of both matches' (docs/experiments/mirror.md). Its σ
    /// is measured so and, with --write, stored with it. This changes the
    /// descriptors and the hash, so databases built before must be rebuilt.
    #[arg(long, value_name = "BOOL")]
    mirror: Option<bool>,
    /// Also describe each view's central part of this side, a fraction in
    /// (0, 1), its descriptor summed with the whole view's; 0 turns it off
    /// (default: as the file says; docs/experiments/central-crop.md). As
    /// --mirror, it changes the hash (rebuild the databases), though not the
    /// tiles' descriptors.
    #[arg(long, value_name = "FRACTION")]
    crop: Option<f64>,
    /// Score each pose against the two turns of its tile either side of its
    /// heading, interpolated over heading (true / false; default: as the
    /// file says; docs/experiments/turn-blend.md). As --mirror, it changes
    /// the hash (rebuild the databases), though not the descriptors.
    #[arg(long, value_name = "BOOL")]
    blend_turns: Option<bool>,
    /// Put each view through the tone curve v ↦ v^GAMMA first (0 turns it
    /// off; default: as the file says; docs/experiments/tone-curve.md). As
    /// --mirror, it changes the hash (rebuild the databases), though not
    /// the tiles' descriptors.
    #[arg(long, value_name = "GAMMA")]
    gamma: Option<f64>,
    /// Store σ in the model file (its weights unchanged, and its hash too
    /// unless --mirror, --crop, --blend-turns or --gamma changes it, so its
    /// databases stay valid); without
    /// it, only print.
    #[arg(long)]
    write: bool,
}

pub fn run(a: CalibrateArgs) -> Result<()> {
    ensure!(
        a.sigma_scale.is_finite() && a.sigma_scale > 0.0,
        "--sigma-scale must be a positive number, got {}",
        a.sigma_scale
    );
    ensure!(a.views > 0, "--views must be at least 1");
    let mut model = load_model(&a.model)?;
    // How the weights are used: each option as asked, else as the file says.
    let mut config = model.config.clone();
    config.mirror = a.mirror.unwrap_or(config.mirror);
    config.ground_crop = a.crop.unwrap_or(config.ground_crop);
    config.turn_blend = a.blend_turns.unwrap_or(config.turn_blend);
    config.ground_gamma = a.gamma.unwrap_or(config.ground_gamma);
    config
        .validate()
        .map_err(|why| anyhow::anyhow!("{} as asked: {why}", a.model.display()))?;
    if config != model.config {
        eprintln!(
            "using the model {}: its hash changes{}",
            usage(&config).unwrap_or_else(|| "plain".into()),
            if a.write {
                "; rebuild its databases"
            } else {
                ""
            }
        );
    }
    model.config = config;
    let tiling = rewag_eval::tiling_for(&model, a.tile_side, a.tile_stride)?;
    eprintln!(
        "measuring on {} views of the validation city (organic, seed 202), {}° FOV, {:?}, tiles of {} m every {} m …",
        a.views, a.fov, a.condition, tiling.side, tiling.stride
    );
    let noise = rewag_eval::measurement_noise(&model, (a.fov, a.condition), tiling, a.views)?;
    ensure!(
        noise.is_finite() && noise > 0.0,
        "the measured noise is {noise}: the model ranks the true tile first on every view, \
         so there is nothing to calibrate a σ on"
    );
    let sigma = a.sigma_scale * noise;
    println!(
        "noise {noise:.4}, σ = {} × noise = {sigma:.4}",
        a.sigma_scale
    );
    if let Some(old) = model.similarity_sigma {
        println!("the file carries σ = {old}");
    }
    if a.write {
        // Rounded to what was printed: the file says what the user saw.
        let stored = (sigma * 1e4).round() / 1e4;
        model.similarity_sigma = Some(stored);
        model
            .save(&a.model)
            .with_context(|| format!("writing σ into {}", a.model.display()))?;
        println!(
            "wrote σ = {stored}{} into {}",
            usage(&model.config).map_or(String::new(), |u| format!(" ({u})")),
            a.model.display()
        );
    }
    Ok(())
}

/// How a model's weights are used, beyond plain: "mirrored, central crop
/// 0.8, turns blended"; `None` for a plain model.
fn usage(c: &rewag_net::NetConfig) -> Option<String> {
    let crop = format!("central crop {}", c.ground_crop);
    let tone = format!("tone curve γ {}", c.ground_gamma);
    let used: Vec<&str> = [
        (c.mirror, "mirrored"),
        (c.ground_crop > 0.0, crop.as_str()),
        (c.turn_blend, "turns blended"),
        (c.ground_gamma > 0.0, tone.as_str()),
    ]
    .into_iter()
    .filter_map(|(on, what)| on.then_some(what))
    .collect();
    (!used.is_empty()).then(|| used.join(", "))
}
