//! On a linear-Gaussian problem the particle filter must agree with the
//! Kalman filter, which is exact there.
//!
//! Random-walk motion: x ← x + Δ + noise with σ_q = 2% of ‖Δ‖ per axis (the
//! filter's own motion model); position fixes z = x + v, σ_r = 2 m; prior
//! N((0, 0), 10² I). The axes are independent, so the Kalman filter is two
//! scalar ones with the same variance. Tolerances, at every one of the 50
//! steps with 100,000 particles: each mean coordinate within 0.05 σ_KF of
//! the Kalman mean, each variance within 5% of the Kalman variance, and the
//! cross-covariance below 5% of it.

use rand::{Rng, SeedableRng};
use rand_distr::StandardNormal;
use rand_pcg::Pcg64Mcg;
use rewag_filter::{
    weights, FilterConfig, Initialization, MeasurementModel, ParticleFilter, Particles,
};
use rewag_geo::Enu;

struct Fix {
    z: Enu,
    r: f64,
}

impl MeasurementModel for Fix {
    fn log_likelihoods(&mut self, p: &Particles, out: &mut [f64]) {
        for (i, o) in out.iter_mut().enumerate() {
            let (dx, dy) = (p.x[i] - self.z.x, p.y[i] - self.z.y);
            *o = -(dx * dx + dy * dy) / (2.0 * self.r);
        }
    }
}

#[test]
fn particle_filter_matches_the_kalman_filter() {
    let delta = Enu::new(10.0, 5.0);
    let config = FilterConfig {
        particles: 100_000,
        seed: 3,
        ..FilterConfig::default()
    };
    let q = (config.motion.displacement_sigma * delta.x.hypot(delta.y)).powi(2);
    let r: f64 = 4.0;
    let p0: f64 = 100.0;
    let prior = Initialization::Gaussian {
        centre: Enu::new(0.0, 0.0),
        sigma: p0.sqrt(),
    };
    let mut pf = ParticleFilter::new(config, prior).unwrap();

    let mut rng = Pcg64Mcg::seed_from_u64(99);
    let mut truth = Enu::new(3.0, -4.0);
    let (mut kx, mut ky, mut kp) = (0.0, 0.0, p0);
    for step in 0..50 {
        // Truth moves with the same model the filter assumes.
        let nx: f64 = rng.sample(StandardNormal);
        let ny: f64 = rng.sample(StandardNormal);
        truth = Enu::new(
            truth.x + delta.x + q.sqrt() * nx,
            truth.y + delta.y + q.sqrt() * ny,
        );
        let vx: f64 = rng.sample(StandardNormal);
        let vy: f64 = rng.sample(StandardNormal);
        let z = Enu::new(truth.x + r.sqrt() * vx, truth.y + r.sqrt() * vy);

        // Kalman: predict, then update (identical per axis).
        kx += delta.x;
        ky += delta.y;
        kp += q;
        let gain = kp / (kp + r);
        kx += gain * (z.x - kx);
        ky += gain * (z.y - ky);
        kp *= 1.0 - gain;

        pf.predict(delta, 0.0);
        let report = pf.update(&mut Fix { z, r });
        assert!(report.recovery.is_none());
        let p = pf.particles();
        let m = weights::mean(&p.x, &p.y, &p.log_weight);
        let c = weights::covariance(&p.x, &p.y, &p.log_weight);
        let s = kp.sqrt();
        assert!(
            (m.x - kx).abs() <= 0.05 * s,
            "step {step}: x {} vs {kx} (σ {s})",
            m.x
        );
        assert!(
            (m.y - ky).abs() <= 0.05 * s,
            "step {step}: y {} vs {ky} (σ {s})",
            m.y
        );
        assert!(
            (c[0][0] / kp - 1.0).abs() <= 0.05,
            "step {step}: var x {} vs {kp}",
            c[0][0]
        );
        assert!(
            (c[1][1] / kp - 1.0).abs() <= 0.05,
            "step {step}: var y {} vs {kp}",
            c[1][1]
        );
        assert!(
            c[0][1].abs() <= 0.05 * kp,
            "step {step}: cov xy {}",
            c[0][1]
        );
    }
}
