//! `rewag train`: train the pose-aware Siamese network on a synthetic city.

use anyhow::{Context, Result};
use clap::Args;
use rewag_train::config::TrainConfig;
use rewag_train::trainer::{train, Event};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// TOML configuration (see configs/); every field has a default.
    #[arg(long)]
    config: PathBuf,
    /// Override the output model file.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Start afresh even when a checkpoint of this configuration exists
    /// (by default training resumes from it).
    #[arg(long)]
    restart: bool,
    /// Only redraw `<out>.curve.png` from the step and validation logs
    /// beside the model (e.g. after moving a model and its logs); no
    /// training.
    #[arg(long, conflicts_with = "restart")]
    curve_only: bool,
}

/// A training recipe from its TOML file.
pub fn load_config(path: &std::path::Path) -> Result<TrainConfig> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
    let cfg: TrainConfig = toml::from_str(&text)
        .with_context(|| format!("{}: invalid training configuration", path.display()))?;
    cfg.check().with_context(|| path.display().to_string())?;
    Ok(cfg)
}

pub fn run(a: TrainArgs) -> Result<()> {
    let mut cfg = load_config(&a.config)?;
    if let Some(out) = a.out {
        cfg.out = out;
    }
    if a.curve_only {
        return TrainLog::new(&cfg.out).redraw(&cfg.out);
    }
    eprintln!(
        "training {} epochs of {} steps ({} triplet + {} trinomial), batch {}, on {} cities from seed {} ({:?}); validating on seed {} ({:?})",
        cfg.triplet_epochs + cfg.trinomial_epochs,
        cfg.epoch_steps,
        cfg.triplet_epochs,
        cfg.trinomial_epochs,
        cfg.batch,
        cfg.cities.max(1),
        cfg.city.seed,
        cfg.city.style,
        cfg.validation_city.seed,
        cfg.validation_city.style
    );
    let mut log = TrainLog::new(&cfg.out);
    let mut avg = 0.0f64;
    let mut first = None;
    let epoch_steps = cfg.epoch_steps;
    let result = train(&cfg, !a.restart, |e| match e {
        Event::Resumed { step, path } => {
            eprintln!("resuming from {} at step {step}", path.display());
        }
        Event::Step {
            step,
            total,
            loss,
            seconds,
            batch,
        } => {
            if first.is_none() {
                // Rows a killed (or an earlier) run wrote past where this one starts.
                log.truncate_after(step - 1);
            }
            log.row(
                Kind::Steps,
                format!(
                    "{step},{},{loss},{batch:016x}",
                    (step - 1) / epoch_steps + 1
                ),
            );
            // Steps since this run started (not since step 0, when resumed).
            let s0 = *first.get_or_insert(step - 1);
            avg = if step == s0 + 1 {
                f64::from(loss)
            } else {
                0.98 * avg + 0.02 * f64::from(loss)
            };
            if step % 10 == 0 || step == total {
                let rate = (step - s0) as f64 / seconds.max(1e-9);
                let eta = (total - step) as f64 / rate / 60.0;
                eprintln!(
                    "epoch {:>3}  step {step:>6}/{total}  loss {avg:.4}  {rate:.2} steps/s  ETA {eta:.1} min",
                    (step - 1) / epoch_steps + 1
                );
            }
        }
        Event::Validation { step, recall: r } => {
            log.row(
                Kind::Validation,
                format!(
                    "{step},{},{},{},{},{},{}",
                    r.r1, r.r5, r.r1pct, r.hit, r.queries, r.tiles
                ),
            );
            println!("validation at step {step}: recall@1 {:.1}%  @5 {:.1}%  @1% {:.1}%  hit {:.1}%  ({} queries, {} tiles)",
                100.0 * r.r1, 100.0 * r.r5, 100.0 * r.r1pct, 100.0 * r.hit, r.queries, r.tiles);
        }
        Event::Checkpoint { step, path } => {
            log.flush();
            eprintln!("checkpoint at step {step}: {}", path.display())
        }
        Event::Snapshot { step, path } => eprintln!("snapshot at step {step}: {}", path.display()),
        Event::Saved { path } => println!("saved {}", path.display()),
    })?;
    log.finish(&cfg.out)?;
    if result.is_none() {
        eprintln!("(no validation was run: validation_queries = 0)");
    }
    Ok(())
}

#[derive(Clone, Copy)]
enum Kind {
    Steps,
    Validation,
}

/// The training curve beside the model: `<out>.steps.csv` (step, epoch,
/// loss, batch digest) and `<out>.validation.csv` (recall at each epoch's
/// end). A resumed run drops the rows a killed run wrote past its
/// checkpoint, so the files read as one uninterrupted run.
struct TrainLog {
    files: [(PathBuf, &'static str, Vec<String>); 2],
    error: Option<anyhow::Error>,
}

impl TrainLog {
    fn new(out: &std::path::Path) -> Self {
        let at = |ext: &str| out.with_extension(ext);
        let read = |p: &PathBuf| -> Vec<String> {
            std::fs::read_to_string(p)
                .map(|t| t.lines().skip(1).map(str::to_string).collect())
                .unwrap_or_default()
        };
        let steps = at("steps.csv");
        let val = at("validation.csv");
        Self {
            files: [
                (steps.clone(), "step,epoch,loss,batch", read(&steps)),
                (
                    val.clone(),
                    "step,r1,r5,r1pct,hit,queries,tiles",
                    read(&val),
                ),
            ],
            error: None,
        }
    }

    /// Keeps only the rows of steps ≤ `step`.
    fn truncate_after(&mut self, step: usize) {
        for (_, _, rows) in &mut self.files {
            rows.retain(|r| {
                r.split(',')
                    .next()
                    .and_then(|s| s.parse::<usize>().ok())
                    .is_some_and(|s| s <= step)
            });
        }
    }

    fn row(&mut self, kind: Kind, row: String) {
        self.files[kind as usize].2.push(row);
    }

    fn flush(&mut self) {
        for (path, header, rows) in &self.files {
            let mut text = String::with_capacity(rows.len() * 40);
            text.push_str(header);
            text.push('\n');
            for r in rows {
                text.push_str(r);
                text.push('\n');
            }
            if let Err(e) = rewag_world::export::write_atomic(path, text.as_bytes()) {
                self.error
                    .get_or_insert(anyhow::anyhow!("writing {}: {e}", path.display()));
            }
        }
    }

    /// The training curve: smoothed loss × 100 and validation recall@1,
    /// recall@5 and hit rate, in %.
    fn curve(&self) -> image::RgbImage {
        let col = |rows: &[String], k: usize| -> Vec<(f64, f64)> {
            rows.iter()
                .filter_map(|r| {
                    let f: Vec<&str> = r.split(',').collect();
                    Some((f.first()?.parse().ok()?, f.get(k)?.parse().ok()?))
                })
                .collect()
        };
        let mut avg = None;
        let loss: Vec<(f64, f64)> = col(&self.files[0].2, 2)
            .into_iter()
            .map(|(x, y)| {
                let a = avg.map_or(y, |a: f64| 0.98 * a + 0.02 * y);
                avg = Some(a);
                (x, 100.0 * a)
            })
            .collect();
        let pct = |k| -> Vec<(f64, f64)> {
            col(&self.files[1].2, k)
                .into_iter()
                .map(|(x, y)| (x, 100.0 * y))
                .collect()
        };
        use image::Rgb;
        use rewag_localize::figures::{line_plot, Plot, Series, YScale};
        let series = |name: &str, points, colour| Series {
            name: name.to_string(),
            points,
            colour: Rgb(colour),
        };
        line_plot(&Plot {
            x_title: "training step".into(),
            y_title: "%  (loss × 100)".into(),
            scale: YScale::Linear { top_at_least: 50.0 },
            series: vec![
                series("loss × 100 (smoothed)", loss, [235, 40, 40]),
                series("validation recall@1", pct(1), [40, 180, 60]),
                series("validation recall@5", pct(2), [30, 90, 230]),
                series("validation hit rate", pct(4), [240, 150, 0]),
            ],
            reference: None,
        })
    }

    /// Writes the curve of logs already on disk, refusing when there are none.
    fn redraw(&self, out: &std::path::Path) -> Result<()> {
        let steps = &self.files[0];
        if steps.2.is_empty() {
            anyhow::bail!(
                "{}: no training steps logged (is --out the model's path?)",
                steps.0.display()
            );
        }
        let png = self.save_curve(out)?;
        println!("saved {}", png.display());
        Ok(())
    }

    /// Writes `<out>.curve.png` and returns its path.
    fn save_curve(&self, out: &std::path::Path) -> Result<PathBuf> {
        let png = out.with_extension("curve.png");
        rewag_world::export::save_png(&png, &self.curve())
            .with_context(|| format!("writing {}", png.display()))?;
        Ok(png)
    }

    fn finish(mut self, out: &std::path::Path) -> Result<()> {
        self.flush();
        self.save_curve(out)?;
        match self.error {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }
}
