//! `rewag train`: train the pose-aware Siamese network on a synthetic city.

use anyhow::{Context, Result};
use clap::Args;
use rewag_train::trainer::{train, Event, TrainConfig};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// TOML configuration (see configs/); every field has a default.
    #[arg(long)]
    config: PathBuf,
    /// Override the output model file.
    #[arg(long)]
    out: Option<PathBuf>,
}

pub fn run(a: TrainArgs) -> Result<()> {
    let text = std::fs::read_to_string(&a.config)
        .with_context(|| format!("reading {}", a.config.display()))?;
    let mut cfg: TrainConfig = toml::from_str(&text)
        .with_context(|| format!("{}: invalid training configuration", a.config.display()))?;
    if let Some(out) = a.out {
        cfg.out = out;
    }
    eprintln!("training {} steps ({} triplet + {} trinomial), batch {}, on city seed {} ({:?}); validating on seed {} ({:?})",
        cfg.triplet_steps + cfg.trinomial_steps, cfg.triplet_steps, cfg.trinomial_steps, cfg.batch, cfg.city.seed, cfg.city.style, cfg.validation_city.seed, cfg.validation_city.style);
    let mut avg = 0.0f64;
    let result = train(&cfg, |e| match e {
        Event::Step {
            step,
            total,
            loss,
            seconds,
        } => {
            avg = if step == 1 {
                f64::from(loss)
            } else {
                0.98 * avg + 0.02 * f64::from(loss)
            };
            if step % 10 == 0 || step == total {
                let rate = step as f64 / seconds.max(1e-9);
                let eta = (total - step) as f64 / rate / 60.0;
                eprintln!(
                    "step {step:>6}/{total}  loss {avg:.4}  {rate:.2} steps/s  ETA {eta:.1} min"
                );
            }
        }
        Event::Validation { step, recall: r } => {
            println!("validation at step {step}: recall@1 {:.1}%  @5 {:.1}%  @1% {:.1}%  hit {:.1}%  ({} queries, {} tiles)",
                100.0 * r.r1, 100.0 * r.r5, 100.0 * r.r1pct, 100.0 * r.hit, r.queries, r.tiles);
        }
        Event::Saved { path } => println!("saved {}", path.display()),
    })?;
    if result.is_none() {
        eprintln!("(no validation was run: validation_every = 0)");
    }
    Ok(())
}
