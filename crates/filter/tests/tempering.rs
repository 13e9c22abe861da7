//! Tempering (`FilterConfig::tempering_ess`): a measurement too sharp for
//! the cloud is weakened just enough to leave the target ESS; a mild one is
//! left alone.

use rewag_filter::{
    FilterConfig, FilterError, Initialization, MeasurementModel, ParticleFilter, Particles,
};
use rewag_geo::Enu;

/// A position fix at (30, 0) with standard deviation `sigma` metres.
struct Fix {
    sigma: f64,
}

impl MeasurementModel for Fix {
    fn log_likelihoods(&mut self, p: &Particles, out: &mut [f64]) {
        for ((o, &x), &y) in out.iter_mut().zip(&p.x).zip(&p.y) {
            let dx = x - 30.0;
            *o = -(dx * dx + y * y) / (2.0 * self.sigma * self.sigma);
        }
    }
}

fn filter(tempering_ess: Option<f64>) -> ParticleFilter {
    let config = FilterConfig {
        particles: 20_000,
        tempering_ess,
        seed: 3,
        ..FilterConfig::default()
    };
    let prior = Initialization::Gaussian {
        centre: Enu::new(0.0, 0.0),
        sigma: 100.0,
    };
    ParticleFilter::new(config, prior).unwrap()
}

#[test]
fn a_sharp_measurement_is_tempered_to_the_target_ess() {
    let n = 20_000.0;
    // A 2 m fix on a 100 m cloud keeps about (2/100)²·N ≈ 0.1% of the mass.
    let full = filter(None).update(&mut Fix { sigma: 2.0 });
    assert!(full.ess < 0.01 * n, "untempered ESS {}", full.ess);
    assert_eq!(full.tempering, None);

    let r = filter(Some(0.5)).update(&mut Fix { sigma: 2.0 });
    let lambda = r.tempering.expect("tempered");
    assert!(
        (r.ess / n - 0.5).abs() < 0.01,
        "tempered ESS {:.0} ({:.3} of N), λ = {lambda:.5}",
        r.ess,
        r.ess / n
    );
    // The same λ by hand: the prior is N(0, s²) per axis (s = 100 m) and the
    // tempered fix exp(−a·(x − c)²) with a = λ/(2σ²), so per axis
    // E[w]²/E[w²] = √(1 + 4as²)/(1 + 2as²) · exp(2ac²/(1 + 4as²) − 2ac²/(1 + 2as²)),
    // and ESS/N is the product over the axes (c = 30 m east, 0 north).
    let fraction = |lambda: f64| {
        let (s2, a) = (100.0f64 * 100.0, lambda / (2.0 * 4.0));
        let axis = |c: f64| {
            (1.0 + 4.0 * a * s2).sqrt() / (1.0 + 2.0 * a * s2)
                * (2.0 * a * c * c / (1.0 + 4.0 * a * s2) - 2.0 * a * c * c / (1.0 + 2.0 * a * s2))
                    .exp()
        };
        axis(30.0) * axis(0.0)
    };
    let (mut lo, mut hi) = (1e-8f64, 1.0f64);
    for _ in 0..60 {
        let mid = (lo * hi).sqrt();
        if fraction(mid) >= 0.5 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    assert!(
        (lambda / lo - 1.0).abs() < 0.05,
        "λ = {lambda:.6}, by hand {lo:.6}"
    );
}

#[test]
fn a_mild_measurement_is_left_alone() {
    let mut plain = filter(None);
    let mut tempered = filter(Some(0.5));
    let a = plain.update(&mut Fix { sigma: 300.0 });
    let b = tempered.update(&mut Fix { sigma: 300.0 });
    assert_eq!(b.tempering, None);
    assert_eq!(a.ess, b.ess);
    assert_eq!(plain.particles().x, tempered.particles().x);
    assert_eq!(
        plain.particles().log_weight,
        tempered.particles().log_weight
    );
}

#[test]
fn the_target_must_be_a_fraction() {
    for tau in [0.0, -0.5, 1.5, f64::NAN] {
        let config = FilterConfig {
            tempering_ess: Some(tau),
            ..FilterConfig::default()
        };
        let prior = Initialization::Gaussian {
            centre: Enu::new(0.0, 0.0),
            sigma: 10.0,
        };
        match ParticleFilter::new(config, prior) {
            Err(FilterError::Config { field, .. }) => assert_eq!(field, "tempering_ess"),
            other => panic!("τ = {tau}: {other:?}"),
        }
    }
}
