//! `localize --rerun`: with the `rerun` feature, the recording opens in the
//! Rerun SDK (Python `rerun-sdk`, from the venv `.ci/test-rerun` makes)
//! with every entity logged at every frame; without it, the flag is
//! refused before any work.

use std::path::Path;
use std::process::Command;

fn rewag(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rewag"))
        .args(args)
        .output()
        .expect("run rewag")
}

fn model() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../models/synthetic-bins16-120m.safetensors")
        .to_string_lossy()
        .into_owned()
}

/// `localize` of an 8-frame drive through a 1 km city into `out`, with
/// `extra` flags.
fn localize(dir: &Path, extra: &[&str]) -> std::process::Output {
    let db = dir.join("db.safetensors");
    let out = dir.join("out");
    let model = model();
    let mut args = vec![
        "localize",
        "--model",
        &model,
        "--db",
        db.to_str().unwrap(),
        "--city",
        "5",
        "--size-km",
        "1",
        "--drive-seed",
        "2",
        "--frames",
        "8",
        "--prior-offset",
        "100,-50",
        "--sigma",
        "200",
        "--particles",
        "3000",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(extra);
    rewag(&args)
}

#[cfg(not(feature = "rerun"))]
#[test]
fn without_the_feature_the_flag_is_refused_before_any_work() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = dir.path().join("run.rrd");
    let o = localize(dir.path(), &["--rerun", rrd.to_str().unwrap()]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "accepted: {err}");
    assert!(err.contains("--features rerun"), "{err}");
    // Refused before the database was even opened (it does not exist).
    assert!(!err.contains("db.safetensors"), "{err}");
    assert!(!rrd.exists());
}

#[cfg(feature = "rerun")]
#[test]
fn the_recording_holds_every_entity_at_every_frame() {
    let dir = tempfile::tempdir().unwrap();
    let db = dir.path().join("db.safetensors");
    let o = rewag(&[
        "build-db",
        "--model",
        &model(),
        "--city",
        "5",
        "--size-km",
        "1",
        "--out",
        db.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rrd = dir.path().join("run.rrd");
    let o = localize(dir.path(), &["--rerun", rrd.to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));

    let python = std::env::var("REWAG_RERUN_PYTHON").unwrap_or_else(|_| {
        panic!(
            "REWAG_RERUN_PYTHON must name a Python with rerun-sdk 0.36 (run .ci/test-rerun, \
             which makes target/rerunvenv)"
        )
    });
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tools/rrd_summary.py");
    let o = Command::new(&python)
        .arg(&script)
        .arg(&rrd)
        .output()
        .unwrap_or_else(|e| panic!("running {python}: {e}"));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let every: Vec<u64> = (0..8).collect();
    for entity in [
        "/camera",
        "/map/estimate",
        "/map/truth",
        "/map/track/estimate",
        "/map/track/truth",
        "/particles",
        "/metrics/spread",
        "/metrics/ess",
        "/metrics/error",
        "/metrics/particle_rmse",
        "/latency/backbone_ms",
        "/latency/shortcut_ms",
        "/latency/filter_ms",
    ] {
        let frames: Vec<u64> = summary[entity]
            .as_array()
            .unwrap_or_else(|| panic!("{entity} missing from {summary}"))
            .iter()
            .map(|v| v.as_u64().unwrap())
            .collect();
        assert_eq!(frames, every, "{entity}");
    }
}
