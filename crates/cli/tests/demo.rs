//! The main job as a user runs it: `rewag demo` with the shipped weights
//! converges on a city the model never saw, and `rewag build-db` killed
//! mid-build resumes into the same database.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn rewag() -> Command {
    Command::new(env!("CARGO_BIN_EXE_rewag"))
}

fn shipped_model() -> PathBuf {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../models/synthetic-bins16-120m.safetensors");
    assert!(p.exists(), "the shipped model is missing: {}", p.display());
    p
}

#[test]
fn demo_converges_within_30_m() {
    let dir = tempfile::tempdir().unwrap();
    let out = rewag()
        .args(["demo", "--out", dir.path().to_str().unwrap()])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let row = text
        .lines()
        .find(|l| l.starts_with("| demo"))
        .unwrap_or_else(|| panic!("no table row in:\n{text}"));
    let cells: Vec<&str> = row.split('|').map(str::trim).collect();
    let final_error: f64 = cells[2].parse().unwrap();
    let convergence = cells[4];
    assert!(
        final_error <= 30.0,
        "final error {final_error} m > 30 m:\n{text}"
    );
    assert!(
        convergence.parse::<usize>().is_ok(),
        "did not converge:\n{text}"
    );
    for f in [
        "track.csv",
        "track.geojson",
        "track.gpx",
        "track.png",
        "error.png",
        "summary.json",
    ] {
        assert!(dir.path().join(f).exists(), "{f} was not written");
    }
    let clouds = std::fs::read_dir(dir.path())
        .unwrap()
        .filter(|e| {
            let n = e.as_ref().unwrap().file_name();
            n.to_string_lossy().starts_with("particles-")
        })
        .count();
    assert!(clouds >= 3, "{clouds} particle-cloud figures");
    // The figures are real PNGs of their stated size (the map figures
    // 800 px on their longer side, the demo city square), none over 500 kB.
    for (f, size) in [
        ("track.png", (800, 800)),
        ("error.png", (860, 440)),
        ("particles-0000.png", (800, 800)),
        ("particles-0149.png", (800, 800)),
    ] {
        let path = dir.path().join(f);
        let img = image::open(&path).unwrap_or_else(|e| panic!("{f}: {e}"));
        assert_eq!((img.width(), img.height()), size, "{f}");
        let bytes = std::fs::metadata(&path).unwrap().len();
        assert!(bytes <= 500 * 1024, "{f} is {bytes} bytes");
    }
    // The summary has the paper's columns and the latency split.
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.path().join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(summary["frames"], 150);
    assert!((summary["final_error"].as_f64().unwrap() - final_error).abs() < 0.05);
    for stage in ["backbone", "shortcut", "filter", "total"] {
        let ms = summary["latency_ms"][stage].as_f64().unwrap();
        assert!(ms > 0.0 && ms < 10_000.0, "{stage}: {ms} ms");
    }
    // A second run reuses the database (same model, grid and city) and
    // gives the same table row.
    let again = rewag()
        .args(["demo", "--out", dir.path().to_str().unwrap()])
        .output()
        .unwrap();
    assert!(again.status.success());
    let log = String::from_utf8_lossy(&again.stderr);
    assert!(
        log.contains("reusing") && !log.contains("build-db:"),
        "{log}"
    );
    let text2 = String::from_utf8_lossy(&again.stdout);
    assert!(text2.lines().any(|l| l == row), "{text2}");
}

fn build_db(out: &Path) -> Command {
    let mut c = rewag();
    c.args([
        "build-db",
        "--model",
        shipped_model().to_str().unwrap(),
        "--city",
        "5",
        "--size-km",
        "1.5",
        "--batch",
        "8",
        "--out",
        out.to_str().unwrap(),
    ]);
    c
}

#[test]
fn killed_build_db_resumes_to_the_same_database() {
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole.safetensors");
    let r = build_db(&whole).output().unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));

    let cut = dir.path().join("cut.safetensors");
    let mut child = build_db(&cut).stderr(Stdio::piped()).spawn().unwrap();
    let lines = BufReader::new(child.stderr.take().unwrap()).lines();
    let mut progress = 0;
    for line in lines {
        let line = line.unwrap();
        if line.contains("tiles (") {
            progress += 1;
            // The third progress line is about 10% in.
            if progress == 3 {
                child.kill().unwrap();
                break;
            }
        }
    }
    let status = child.wait().unwrap();
    assert!(!status.success(), "the build finished before it was killed");
    assert!(!cut.exists());
    assert!(dir.path().join("cut.safetensors.partial").exists());

    let r = build_db(&cut).output().unwrap();
    let log = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{log}");
    assert!(log.contains("resuming an interrupted build"), "{log}");
    assert!(std::fs::read(&whole).unwrap() == std::fs::read(&cut).unwrap());

    // A localize run on city 5 from a uniform start, into `out`.
    let localize = |model: &Path, db: &Path, extra: &[&str], out: &str| {
        rewag()
            .args(["localize", "--model", model.to_str().unwrap()])
            .args([
                "--db",
                db.to_str().unwrap(),
                "--city",
                "5",
                "--size-km",
                "1.5",
            ])
            .args(["--uniform", "--frames", "3", "--particles", "5000"])
            .args(extra)
            .args(["--out", dir.path().join(out).to_str().unwrap()])
            .output()
            .unwrap()
    };

    // A database of one model is refused by another's localize run.
    let other = shipped_model().with_file_name("synthetic-small-nopose.safetensors");
    let r = localize(&other, &cut, &[], "run");
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("not by this model"), "{err}");

    // With tempering, the first frame of a uniform start is tempered when
    // its measurement is sharp (σ 0.02, far below any model's noise: alone
    // it would leave a few particles), and track.csv says by how much; a
    // target outside (0, 1] is refused.
    let r = localize(
        &shipped_model(),
        &whole,
        &["--tempering-ess", "0.9", "--similarity-sigma", "0.02"],
        "tempered",
    );
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let csv = std::fs::read_to_string(dir.path().join("tempered/track.csv")).unwrap();
    let mut rows = csv.lines().map(|l| l.split(',').collect::<Vec<_>>());
    let header = rows.next().unwrap();
    let column = header
        .iter()
        .position(|&c| c == "tempering")
        .expect("a tempering column");
    let first: f64 = rows.next().unwrap()[column].parse().unwrap();
    assert!(first > 0.0 && first < 1.0, "tempering factor {first}");
    let r = localize(
        &shipped_model(),
        &whole,
        &["--tempering-ess", "1.5"],
        "refused",
    );
    assert!(!r.status.success());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("tempering_ess"), "{err}");
}
