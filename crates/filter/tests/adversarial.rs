//! Whatever a measurement model returns, the weights stay a probability
//! distribution: no NaN, no panic, and a recovery is reported when needed.

use proptest::prelude::*;
use rewag_filter::{
    FilterConfig, Initialization, MeasurementModel, ParticleFilter, Particles, RecoveryReason,
};
use rewag_geo::Enu;

struct Fixed(Vec<f64>);

impl MeasurementModel for Fixed {
    fn log_likelihoods(&mut self, _p: &Particles, out: &mut [f64]) {
        for (o, v) in out.iter_mut().zip(self.0.iter().cycle()) {
            *o = *v;
        }
    }
}

fn filter(n: usize) -> ParticleFilter {
    let config = FilterConfig {
        particles: n,
        seed: 5,
        ..FilterConfig::default()
    };
    let prior = Initialization::Gaussian {
        centre: Enu::new(100.0, -50.0),
        sigma: 300.0,
    };
    ParticleFilter::new(config, prior).unwrap()
}

fn assert_distribution(pf: &ParticleFilter) {
    let lw = &pf.particles().log_weight;
    assert!(
        lw.iter().all(|w| !w.is_nan() && *w <= 1e-12),
        "bad log weight"
    );
    let total: f64 = lw.iter().map(|w| w.exp()).sum();
    assert!((total - 1.0).abs() < 1e-9, "weights sum to {total}");
    let e = pf.estimate();
    assert!(e.mean.x.is_finite() && e.mean.y.is_finite() && e.spread.is_finite());
    assert!(e.ess >= 1.0 - 1e-9 && e.ess <= pf.particles().len() as f64 + 1e-6);
}

#[test]
fn all_impossible_nan_or_infinite_is_discarded_and_reported() {
    for bad in [f64::NEG_INFINITY, f64::NAN, f64::INFINITY] {
        let mut pf = filter(1000);
        let before = pf.estimate().mean;
        let report = pf.update(&mut Fixed(vec![bad]));
        let rec = report.recovery.expect("recovery reported");
        assert_eq!(rec.reason, RecoveryReason::NoPlausibleParticle, "{bad}");
        assert_eq!(rec.reseeded, 100);
        let expect_invalid = if bad.is_nan() || bad == f64::INFINITY {
            1000
        } else {
            0
        };
        assert_eq!(report.invalid, expect_invalid);
        assert_distribution(&pf);
        // The measurement was thrown away; the cloud is still the prior's.
        assert!(pf.estimate().mean.distance(before) < 60.0);
    }
}

#[test]
fn infinite_likelihoods_do_not_take_over() {
    let mut pf = filter(100);
    let mut v = vec![0.0; 100];
    v[3] = f64::INFINITY;
    v[4] = f64::NAN;
    let report = pf.update(&mut Fixed(v));
    assert_eq!(report.invalid, 2);
    assert!(report.recovery.is_none());
    assert_distribution(&pf);
}

#[test]
fn huge_dynamic_range_and_collapse() {
    let mut pf = filter(500);
    let v: Vec<f64> = (0..500)
        .map(|i| if i == 7 { 0.0 } else { -1e300 })
        .collect();
    let report = pf.update(&mut Fixed(v));
    assert_eq!(
        report.recovery.map(|r| r.reason),
        Some(RecoveryReason::Collapsed)
    );
    assert!((report.ess - 1.0).abs() < 1e-9);
    assert_distribution(&pf);
    let v: Vec<f64> = (0..500)
        .map(|i| if i % 2 == 0 { 1e308 } else { -1e308 })
        .collect();
    pf.update(&mut Fixed(v));
    assert_distribution(&pf);
}

#[test]
fn a_huge_constant_likelihood_leaves_the_weights_as_they_were() {
    // Found by the property test below: 2.5e13 + ln w rounded every log
    // weight to a multiple of 0.004, and the weights summed to 1.0015.
    let mut pf = filter(37);
    pf.update(&mut Fixed((0..37).map(|i| -0.1 * i as f64).collect()));
    let before = pf.particles().log_weight.clone();
    pf.update(&mut Fixed(vec![25360979720766.44]));
    assert_distribution(&pf);
    for (a, b) in pf.particles().log_weight.iter().zip(&before) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
}

#[test]
fn a_single_particle_filter_works() {
    let mut pf = filter(1);
    pf.predict(Enu::new(1.0, 1.0), 0.0);
    let r = pf.update(&mut Fixed(vec![-3.0]));
    assert!(r.recovery.is_none());
    assert_distribution(&pf);
}

fn special() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(f64::NAN),
        Just(f64::INFINITY),
        Just(f64::NEG_INFINITY),
        Just(f64::MAX),
        Just(f64::MIN),
        Just(0.0),
        -1e6..1e6f64,
        prop::num::f64::ANY,
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(200))]
    #[test]
    fn any_likelihoods_keep_the_weights_valid(
        frames in prop::collection::vec(prop::collection::vec(special(), 1..40), 1..6)
    ) {
        let mut pf = filter(37);
        for v in frames {
            pf.predict(Enu::new(5.0, 0.0), 0.0);
            pf.update(&mut Fixed(v));
            assert_distribution(&pf);
        }
    }
}
