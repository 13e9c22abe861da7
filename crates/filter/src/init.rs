use crate::Particles;
use rand::Rng;
use rand_distr::StandardNormal;
use rewag_geo::Enu;
use serde::{Deserialize, Serialize};

/// Where the particles start (`DESIGN.md` §4), also the source the filter
/// re-seeds from when it has to recover.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum Initialization {
    /// Isotropic Gaussian around a prior centre (the paper: 1.3 km off, σ 900 m).
    Gaussian { centre: Enu, sigma: f64 },
    /// Uniform over an axis-aligned rectangle (e.g. the whole database area).
    Uniform { min: Enu, max: Enu },
    /// Exactly these positions, equally weighted (cycled if fewer than N).
    Given { positions: Vec<Enu> },
}

impl Initialization {
    /// Checks that the prior can be sampled.
    pub fn validate(&self) -> Result<(), String> {
        match self {
            Self::Gaussian { centre, sigma } => {
                if !(centre.x.is_finite() && centre.y.is_finite()) {
                    return Err(format!("prior centre {centre:?} is not finite"));
                }
                if !(sigma.is_finite() && *sigma >= 0.0) {
                    return Err(format!("prior sigma {sigma} must be a finite number ≥ 0"));
                }
            }
            Self::Uniform { min, max } => {
                let finite = (max.x - min.x).is_finite() && (max.y - min.y).is_finite();
                if !(min.x < max.x && min.y < max.y && finite) {
                    return Err(format!(
                        "uniform box {min:?}..{max:?} is empty or not finite"
                    ));
                }
            }
            Self::Given { positions } => {
                if positions.is_empty() {
                    return Err("no initial positions given".into());
                }
            }
        }
        Ok(())
    }

    /// One position drawn from the prior; `k` picks the given position to use.
    pub fn draw(&self, rng: &mut impl Rng, k: usize) -> Enu {
        match self {
            Self::Gaussian { centre, sigma } => {
                let ex: f64 = rng.sample(StandardNormal);
                let ey: f64 = rng.sample(StandardNormal);
                Enu::new(centre.x + sigma * ex, centre.y + sigma * ey)
            }
            Self::Uniform { min, max } => Enu::new(
                rng.random_range(min.x..max.x),
                rng.random_range(min.y..max.y),
            ),
            Self::Given { positions } => positions[k % positions.len()],
        }
    }

    /// N equally weighted particles; with `heading`, each carries a
    /// heading drawn from it.
    pub fn sample(&self, n: usize, heading: Option<HeadingPrior>, rng: &mut impl Rng) -> Particles {
        let positions: Vec<Enu> = (0..n).map(|k| self.draw(rng, k)).collect();
        let headings = heading.map(|h| (0..n).map(|_| h.draw(rng)).collect());
        Particles::from_positions(&positions, headings)
    }
}

/// Where the particles' own headings start, when they carry one (radians,
/// clockwise from north): without a compass, anywhere.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum HeadingPrior {
    /// Every heading equally likely.
    Uniform,
    /// A heading known roughly: von Mises-like, drawn as a wrapped Gaussian.
    Gaussian { mean: f64, sigma: f64 },
}

impl HeadingPrior {
    pub fn validate(&self) -> Result<(), String> {
        match *self {
            Self::Uniform => Ok(()),
            Self::Gaussian { mean, sigma } => {
                if mean.is_finite() && sigma.is_finite() && sigma >= 0.0 {
                    Ok(())
                } else {
                    Err(format!(
                        "heading prior {mean} rad, σ {sigma} rad must be finite with σ ≥ 0"
                    ))
                }
            }
        }
    }

    pub fn draw(&self, rng: &mut impl Rng) -> f64 {
        match *self {
            Self::Uniform => rng.random_range(0.0..std::f64::consts::TAU),
            Self::Gaussian { mean, sigma } => {
                let e: f64 = rng.sample(StandardNormal);
                rewag_geo::heading::wrap_rad(mean + sigma * e)
            }
        }
    }
}
