//! `rewag ensemble`: join trained models of one architecture into one model
//! file whose score is their mean (docs/experiments/ensemble.md).

use crate::db::load_model;
use anyhow::{ensure, Context, Result};
use clap::Args;
use rewag_net::Model;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct EnsembleArgs {
    /// The model files, each of one network or an ensemble already: the
    /// same architecture and preprocessing (mirror, turn blend, tone
    /// curve…) and the same tiles.
    #[arg(required = true, num_args = 2..)]
    models: Vec<PathBuf>,
    /// The ensemble's model file to write.
    #[arg(long)]
    out: PathBuf,
}

pub fn run(a: EnsembleArgs) -> Result<()> {
    ensure!(
        !a.models.contains(&a.out),
        "--out {} is one of the models joined: write the ensemble to a new file",
        a.out.display()
    );
    let models = a
        .models
        .iter()
        .map(|p| load_model(p))
        .collect::<Result<Vec<_>>>()?;
    let ensemble = Model::ensemble(models).context("joining the models")?;
    ensemble
        .save(&a.out)
        .with_context(|| format!("writing {}", a.out.display()))?;
    println!(
        "wrote {} ({} networks, descriptors of {} values, hash {}); its σ is not measured yet: \
         rewag calibrate --model {} --write",
        a.out.display(),
        ensemble.member_count(),
        ensemble.descriptor_len(),
        &ensemble.hash()[..12],
        a.out.display()
    );
    Ok(())
}
