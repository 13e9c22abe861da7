//! The particle filter half of ReWAG (`DESIGN.md` §4).
//!
//! A cloud of position hypotheses (particles) in the ENU frame is moved by
//! noisy odometry, weighted by how well each one explains the current camera
//! frame, and resampled when its weights degenerate. The filter knows nothing
//! of images or networks: it asks a [`MeasurementModel`] for one
//! log-likelihood per particle. ReWAG's model is [`SimilarityLikelihood`],
//! which turns per-particle descriptor similarities into log-likelihoods.
//!
//! Weights live in log space from end to end; the resamplers share one
//! inverse-CDF core ([`resample`]).
//!
//! ```
//! use rewag_filter::{FilterConfig, Initialization, ParticleFilter, MeasurementModel, Particles};
//! use rewag_geo::Enu;
//!
//! /// A toy measurement: a noisy position fix at (100, 50) with σ = 5 m.
//! struct Fix;
//! impl MeasurementModel for Fix {
//!     fn log_likelihoods(&mut self, p: &Particles, out: &mut [f64]) {
//!         for i in 0..p.len() {
//!             let (dx, dy) = (p.x[i] - 100.0, p.y[i] - 50.0);
//!             out[i] = -(dx * dx + dy * dy) / (2.0 * 25.0);
//!         }
//!     }
//! }
//!
//! let config = FilterConfig { particles: 5_000, seed: 7, ..FilterConfig::default() };
//! let prior = Initialization::Gaussian { centre: Enu::new(0.0, 0.0), sigma: 200.0 };
//! let mut pf = ParticleFilter::new(config, prior).unwrap();
//! for _ in 0..5 {
//!     pf.predict(Enu::new(0.0, 0.0), 0.0);
//!     pf.update(&mut Fix);
//! }
//! let est = pf.estimate();
//! assert!(est.mean.distance(Enu::new(100.0, 50.0)) < 5.0);
//! ```

mod filter;
mod init;
mod measurement;
mod metrics;
mod motion;
mod particles;
pub mod resample;
pub mod weights;

pub use filter::{
    FilterConfig, FilterError, ParticleFilter, Recovery, RecoveryReason, UpdateReport,
};
pub use init::{HeadingPrior, Initialization};
pub use measurement::{MeasurementModel, SimilarityLikelihood, SimilarityModel};
pub use metrics::{Estimate, RunSummary, StepMetrics, CONVERGED_WITHIN};
pub use motion::MotionModel;
pub use particles::Particles;
pub use resample::{ResamplePolicy, Resampler, Scheme};
