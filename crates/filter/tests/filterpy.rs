//! Each resampler against FilterPy 2.0.0, fed the very same uniform draws
//! (vectors recorded by `tools/fixtures/resampling.py`).
//!
//! Residual resampling is compared with FilterPy's `residual_resample` with
//! the one-line fix of rlabbe/filterpy#290 (its residual is `w − ⌊Nw⌋`
//! instead of `N·w − ⌊Nw⌋`); where no particle gets a deterministic copy the
//! bug is inert, and there we match the published function too.

use rewag_filter::resample::{Multinomial, Resampler, Residual, Stratified, Systematic};
use serde_json::Value;

fn cases() -> Vec<Value> {
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/resampling.json"
    );
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let v: Value = serde_json::from_str(&text).unwrap();
    v["cases"].as_array().unwrap().clone()
}

fn floats(v: &Value) -> Vec<f64> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect()
}

fn indices(v: &Value) -> Vec<u32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_u64().unwrap() as u32)
        .collect()
}

fn check(r: &dyn Resampler, key: &str) {
    let all = cases();
    assert!(all.len() >= 8);
    for case in all {
        let w = floats(&case["weights"]);
        let draws = floats(&case[key]["draws"]);
        assert_eq!(
            r.draws_needed(&w),
            draws.len(),
            "{key} {}: draw count",
            case["kind"]
        );
        let mut out = Vec::new();
        r.resample_with(&w, &draws, &mut out);
        assert_eq!(
            out,
            indices(&case[key]["indices"]),
            "{key} on {} weights",
            case["kind"]
        );
    }
}

#[test]
fn multinomial_matches_filterpy() {
    check(&Multinomial, "multinomial");
}

#[test]
fn systematic_matches_filterpy() {
    check(&Systematic, "systematic");
}

#[test]
fn stratified_matches_filterpy() {
    check(&Stratified, "stratified");
}

#[test]
fn residual_matches_filterpy_with_its_residual_fixed() {
    check(&Residual, "residual_fixed");
}

#[test]
fn residual_matches_published_filterpy_where_its_bug_is_inert() {
    let mut checked = 0;
    for case in cases() {
        let w = floats(&case["weights"]);
        let n = w.len() as f64;
        if w.iter().any(|&x| n * x >= 1.0) && w.iter().any(|&x| (n * x).fract() > 0.0) {
            continue; // FilterPy's residual weights are wrong here
        }
        let mut out = Vec::new();
        Residual.resample_with(&w, &floats(&case["residual"]["draws"]), &mut out);
        assert_eq!(out, indices(&case["residual"]["indices"]));
        checked += 1;
    }
    assert!(checked >= 2, "only {checked} cases exercised");
}
