use crate::measurement::MeasurementModel;
use crate::metrics::{Estimate, StepMetrics};
use crate::motion::MotionModel;
use crate::resample::ResamplePolicy;
use crate::{weights, HeadingPrior, Initialization, Particles};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use rewag_geo::Enu;
use rewag_geo::VehicleMotion;
use serde::{Deserialize, Serialize};
use thiserror::Error;

/// Everything the filter needs besides its prior; the paper's values are
/// the defaults.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FilterConfig {
    /// Number of particles (paper: 30,000).
    pub particles: usize,
    /// Give each particle its own (camera) heading, drawn from this prior;
    /// `None` when the compass heading is shared by all particles.
    pub heading: Option<HeadingPrior>,
    pub motion: MotionModel,
    pub resampling: ResamplePolicy,
    /// Fraction of the particles re-seeded from the recovery source when the
    /// filter must recover.
    pub recovery_fraction: f64,
    /// An ESS below this after an update counts as a collapse (all weight on
    /// about one particle) and triggers recovery.
    pub collapse_ess: f64,
    /// With a value τ ∈ (0, 1]: a measurement that on its own would leave
    /// an ESS below τ·N is tempered — its log-likelihoods scaled by the
    /// λ ∈ (0, 1) that leaves ESS ≈ τ·N, i.e. that frame's likelihood
    /// widened just enough (for the Gaussian similarity model, σ/√λ). One
    /// frame then cannot sweep the cloud onto a few hypotheses; a
    /// measurement model that is too sharp for its noise locks on less.
    /// `None`: every measurement at full strength (the paper).
    pub tempering_ess: Option<f64>,
    pub seed: u64,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            particles: 30_000,
            heading: None,
            motion: MotionModel::default(),
            resampling: ResamplePolicy::default(),
            recovery_fraction: 0.1,
            collapse_ess: 1.5,
            tempering_ess: None,
            seed: 0,
        }
    }
}

impl FilterConfig {
    /// Refuses settings the filter cannot run with, before any work (a
    /// caller can check them before building a database).
    pub fn validate(&self) -> Result<(), FilterError> {
        if self.particles == 0 {
            return Err(FilterError::NoParticles);
        }
        if !(0.0..=1.0).contains(&self.recovery_fraction) {
            return Err(FilterError::Config {
                field: "recovery_fraction",
                why: format!("{} is not in [0, 1]", self.recovery_fraction),
            });
        }
        if let Some(tau) = self.tempering_ess {
            if !(tau > 0.0 && tau <= 1.0) {
                return Err(FilterError::Config {
                    field: "tempering_ess",
                    why: format!("{tau} is not in (0, 1]"),
                });
            }
        }
        if let Some(h) = &self.heading {
            h.validate().map_err(|why| FilterError::Config {
                field: "heading",
                why,
            })?;
        }
        if let Some(beta) = self.resampling.ess_threshold {
            if !(0.0..=1.0).contains(&beta) {
                return Err(FilterError::Config {
                    field: "resampling.ess_threshold",
                    why: format!("{beta} is not in [0, 1]"),
                });
            }
        }
        Ok(())
    }
}

#[derive(Debug, Error, PartialEq)]
pub enum FilterError {
    #[error("the filter needs at least one particle")]
    NoParticles,
    #[error("invalid prior: {0}")]
    Prior(String),
    #[error("invalid filter setting `{field}`: {why}")]
    Config { field: &'static str, why: String },
    #[error("odometry in the vehicle's axes needs particles with their own headings (FilterConfig::heading)")]
    NoHeadings,
}

/// Why the filter had to recover.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RecoveryReason {
    /// Every particle got zero likelihood (−∞, NaN or +∞): the measurement
    /// was discarded.
    NoPlausibleParticle,
    /// The weights collapsed onto about one particle.
    Collapsed,
}

/// A recovery that happened during an update.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Recovery {
    pub reason: RecoveryReason,
    /// Particles re-seeded from the recovery source.
    pub reseeded: usize,
}

/// What an update did.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct UpdateReport {
    /// ESS after weighting, before resampling.
    pub ess: f64,
    /// The factor λ < 1 the log-likelihoods were scaled by when the
    /// measurement was tempered (`FilterConfig::tempering_ess`).
    pub tempering: Option<f64>,
    pub resampled: bool,
    /// Particles whose log-likelihood was NaN or +∞ (treated as zero weight).
    pub invalid: usize,
    pub recovery: Option<Recovery>,
}

/// ESS of the log weights `prior + λ·ll` (λ > 0, so −∞ stays −∞).
fn ess_at(lambda: f64, ll: &[f64], prior: &[f64]) -> f64 {
    weights::ess_unnormalized(|i| lambda * ll[i] + prior[i], ll.len())
}

/// The tempering factor λ ∈ (0, 1) that leaves an ESS of about `target`
/// (within 0.5%, or λ within 0.1%), or `None` when the full measurement
/// already leaves at least `target`. The ESS falls as λ grows; the root of
/// ln ESS(2ˣ) − ln target is bracketed in x ∈ [−20, 0] and found by regula
/// falsi with the Illinois rule, a handful of evaluations where bisection
/// needs a dozen.
fn tempering_factor(ll: &[f64], prior: &[f64], target: f64) -> Option<f64> {
    let f = |x: f64| ess_at(x.exp2(), ll, prior).max(f64::MIN_POSITIVE).ln() - target.ln();
    let (mut lo, mut hi) = (-20.0f64, 0.0f64);
    let mut f_hi = f(hi);
    if f_hi >= 0.0 {
        return None;
    }
    let mut f_lo = f(lo);
    if f_lo <= 0.0 {
        return Some(lo.exp2()); // even 2⁻²⁰ leaves too little: the weakest
    }
    // Invariant: f(lo) > 0 > f(hi).
    let mut side = 0;
    for _ in 0..40 {
        let x = (lo * f_hi - hi * f_lo) / (f_hi - f_lo);
        let fx = f(x);
        if fx.abs() < 0.005 || hi - lo < 0.0015 {
            return Some(x.exp2());
        }
        if fx > 0.0 {
            lo = x;
            f_lo = fx;
            if side == 1 {
                f_hi *= 0.5;
            }
            side = 1;
        } else {
            hi = x;
            f_hi = fx;
            if side == -1 {
                f_lo *= 0.5;
            }
            side = -1;
        }
    }
    Some(lo.exp2())
}

/// Reused buffers, so a step allocates nothing once warmed up.
#[derive(Debug, Default, Clone)]
struct Scratch {
    log_likelihood: Vec<f64>,
    weights: Vec<f64>,
    ancestors: Vec<u32>,
    resampled: Particles,
}

/// A bootstrap particle filter over ENU positions (`DESIGN.md` §4).
#[derive(Debug, Clone)]
pub struct ParticleFilter {
    config: FilterConfig,
    recovery_source: Initialization,
    particles: Particles,
    rng: Pcg64Mcg,
    step: u64,
    last_ess: f64,
    scratch: Scratch,
}

impl ParticleFilter {
    /// Draws the initial particles from `prior`, which is also the source
    /// recovery re-seeds from (see [`ParticleFilter::with_recovery_source`]).
    pub fn new(config: FilterConfig, prior: Initialization) -> Result<Self, FilterError> {
        config.validate()?;
        prior.validate().map_err(FilterError::Prior)?;
        let mut rng = Pcg64Mcg::seed_from_u64(config.seed);
        let particles = prior.sample(config.particles, config.heading, &mut rng);
        let n = particles.len() as f64;
        Ok(Self {
            config,
            recovery_source: prior,
            particles,
            rng,
            step: 0,
            last_ess: n,
            scratch: Scratch::default(),
        })
    }

    /// Re-seed from `source` (e.g. uniform over the database area) instead of
    /// the prior when recovering.
    pub fn with_recovery_source(mut self, source: Initialization) -> Result<Self, FilterError> {
        source.validate().map_err(FilterError::Prior)?;
        self.recovery_source = source;
        Ok(self)
    }

    pub fn config(&self) -> &FilterConfig {
        &self.config
    }

    pub fn particles(&self) -> &Particles {
        &self.particles
    }

    /// Direct access for callers that manage the cloud themselves; the
    /// weights must stay normalized.
    pub fn particles_mut(&mut self) -> &mut Particles {
        &mut self.particles
    }

    /// Motion update with odometry `delta` (ENU metres) and, for particles
    /// with their own heading, a heading change in radians.
    pub fn predict(&mut self, delta: Enu, heading_change: f64) {
        self.step += 1;
        let seed = self.config.seed;
        self.config
            .motion
            .apply(&mut self.particles, delta, heading_change, seed, self.step);
    }

    /// Motion update with odometry in the vehicle's axes: each particle
    /// moves along its own heading (the camera's, less `mount_yaw`). The
    /// particles must carry headings ([`FilterConfig::heading`]).
    pub fn predict_vehicle(
        &mut self,
        motion: VehicleMotion,
        mount_yaw: f64,
    ) -> Result<(), FilterError> {
        if !motion.is_finite() {
            return Err(FilterError::Config {
                field: "odometry",
                why: format!("{motion:?} is not finite"),
            });
        }
        self.step += 1;
        let seed = self.config.seed;
        if self
            .config
            .motion
            .apply_vehicle(&mut self.particles, motion, mount_yaw, seed, self.step)
        {
            Ok(())
        } else {
            Err(FilterError::NoHeadings)
        }
    }

    /// Measurement update: weight by the model's log-likelihoods, recover if
    /// needed, and resample as the policy says.
    pub fn update(&mut self, model: &mut dyn MeasurementModel) -> UpdateReport {
        self.step += 1;
        let n = self.particles.len();
        let ll = &mut self.scratch.log_likelihood;
        ll.clear();
        ll.resize(n, 0.0);
        model.log_likelihoods(&self.particles, ll);

        let mut invalid = 0;
        for l in ll.iter_mut() {
            if l.is_nan() || *l == f64::INFINITY {
                invalid += 1;
                *l = f64::NEG_INFINITY;
            }
        }
        // A likelihood means the same up to a constant: taking the largest
        // out keeps the old weights' digits when the values are huge
        // (2.5e13 + ln w would round ln w to the nearest 0.004).
        let top = weights::max(ll);
        if top.is_finite() {
            ll.iter_mut().for_each(|l| *l -= top);
        }
        let tempering = self
            .config
            .tempering_ess
            .and_then(|tau| tempering_factor(ll, &self.particles.log_weight, tau * n as f64));
        // New log weights, computed beside the old ones so that a useless
        // measurement can be thrown away (λ > 0: −∞ stays −∞).
        let lambda = tempering.unwrap_or(1.0);
        for (l, &w) in ll.iter_mut().zip(&self.particles.log_weight) {
            *l = lambda * *l + w;
        }
        let mut recovery = None;
        if weights::normalize(ll).is_some() {
            std::mem::swap(ll, &mut self.particles.log_weight);
        } else {
            recovery = Some(RecoveryReason::NoPlausibleParticle);
        }
        let ess = weights::ess(&self.particles.log_weight);
        self.last_ess = ess;
        if recovery.is_none() && ess < self.config.collapse_ess && n > 1 {
            recovery = Some(RecoveryReason::Collapsed);
        }

        let resampled = recovery.is_some() || self.config.resampling.should_resample(ess, n);
        if resampled {
            self.resample();
        }
        let recovery = recovery.map(|reason| Recovery {
            reason,
            reseeded: self.reseed(),
        });
        UpdateReport {
            ess,
            tempering,
            resampled,
            invalid,
            recovery,
        }
    }

    /// Resamples with the configured scheme and equalizes the weights.
    fn resample(&mut self) {
        let s = &mut self.scratch;
        self.particles.weights_into(&mut s.weights);
        self.config.resampling.scheme.resampler().resample(
            &s.weights,
            &mut self.rng,
            &mut s.ancestors,
        );
        let p = &self.particles;
        let out = &mut s.resampled;
        let gather = |src: &[f64], dst: &mut Vec<f64>| {
            dst.clear();
            dst.extend(s.ancestors.iter().map(|&a| src[a as usize]));
        };
        gather(&p.x, &mut out.x);
        gather(&p.y, &mut out.y);
        match &p.heading {
            Some(h) => gather(h, out.heading.get_or_insert_with(Vec::new)),
            None => out.heading = None,
        }
        out.log_weight.clear();
        out.log_weight.resize(p.len(), 0.0);
        std::mem::swap(&mut self.particles, out);
        self.particles.equalize();
    }

    /// Replaces evenly spaced particles with draws from the recovery source,
    /// gives them weight 1/N and renormalizes. Returns how many.
    fn reseed(&mut self) -> usize {
        let n = self.particles.len();
        let m = ((self.config.recovery_fraction * n as f64).ceil() as usize).min(n);
        if m == 0 {
            return 0;
        }
        let lw = -(n as f64).ln();
        for k in 0..m {
            let i = k * n / m;
            let p = self.recovery_source.draw(&mut self.rng, k);
            self.particles.x[i] = p.x;
            self.particles.y[i] = p.y;
            self.particles.log_weight[i] = lw;
            // A heading the filter lost is as likely any way round.
            if let Some(h) = self.particles.heading.as_mut() {
                h[i] = HeadingPrior::Uniform.draw(&mut self.rng);
            }
        }
        if weights::normalize(&mut self.particles.log_weight).is_none() {
            self.particles.equalize();
        }
        self.last_ess = weights::ess(&self.particles.log_weight);
        m
    }

    /// Weighted mean, spread and the latest ESS.
    pub fn estimate(&self) -> Estimate {
        let p = &self.particles;
        let mean = weights::mean(&p.x, &p.y, &p.log_weight);
        let heading = p
            .heading
            .as_ref()
            .map(|h| weights::circular_mean(h, &p.log_weight));
        Estimate {
            mean,
            spread: weights::rms_distance(&p.x, &p.y, &p.log_weight, mean),
            ess: self.last_ess,
            heading: heading.map(|h| h.0),
            heading_spread: heading.map(|h| h.1),
        }
    }

    /// An estimate of this cloud (from [`Self::estimate`], which is not
    /// computed twice) scored against the true position.
    pub fn metrics(&self, estimate: Estimate, truth: Enu) -> StepMetrics {
        let p = &self.particles;
        StepMetrics {
            estimate,
            truth,
            error: estimate.mean.distance(truth),
            particle_rmse: weights::rms_distance(&p.x, &p.y, &p.log_weight, truth),
        }
    }
}
