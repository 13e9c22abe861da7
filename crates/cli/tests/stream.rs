//! `localize --stream` against the batch `localize` on the same frames, and
//! `--no-compass` on a synthetic drive, through the binary as a user runs it.

use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

fn rewag(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rewag"))
        .args(args)
        .output()
        .expect("run rewag")
}

fn ok(o: &std::process::Output) {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

fn model() -> String {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../models/synthetic-bins16-120m.safetensors")
        .to_string_lossy()
        .into_owned()
}

/// `rewag localize --stream` fed `input`; stdout's lines as JSON.
fn stream(db: &Path, input: &str, rest: &[&str]) -> Vec<serde_json::Value> {
    let mut child = Command::new(env!("CARGO_BIN_EXE_rewag"))
        .args([
            "localize",
            "--model",
            &model(),
            "--db",
            db.to_str().unwrap(),
            "--stream",
            "--uniform",
            "--particles",
            "4000",
            "--seed",
            "3",
        ])
        .args(rest)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("run rewag");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(input.as_bytes())
        .unwrap();
    let out = child.wait_with_output().unwrap();
    ok(&out);
    String::from_utf8(out.stdout)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap_or_else(|e| panic!("{l:?}: {e}")))
        .collect()
}

/// The exported sequence's rows as stream frames (image paths absolute).
fn frames(seq: &Path) -> Vec<serde_json::Value> {
    let csv = std::fs::read_to_string(seq.join("sequence.csv")).unwrap();
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    assert_eq!(
        header,
        rewag_world::export::SEQUENCE_HEADER_VEHICLE
            .split(',')
            .collect::<Vec<_>>()
    );
    lines
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            let num = |k: usize| v[k].parse::<f64>().unwrap();
            serde_json::json!({
                "t": num(0),
                "image": seq.join(v[1]),
                "heading": num(4),
                "odom": {"forward": num(5), "left": num(6), "yaw_deg": num(7)},
            })
        })
        .collect()
}

fn lines(values: &[serde_json::Value]) -> String {
    values.iter().map(|v| format!("{v}\n")).collect()
}

/// A 1 km city, its database and a 12-frame sequence with vehicle-frame
/// odometry.
fn setup(dir: &Path) -> (PathBuf, PathBuf) {
    let w = dir.join("w");
    ok(&rewag(&[
        "world",
        "--seed",
        "7",
        "--size-km",
        "1",
        "--frames",
        "12",
        "--samples",
        "0",
        "--sequence",
        "--vehicle-odometry",
        "--out",
        w.to_str().unwrap(),
    ]));
    let db = dir.join("db.safetensors");
    ok(&rewag(&[
        "build-db",
        "--model",
        &model(),
        "--city",
        "7",
        "--size-km",
        "1",
        "--out",
        db.to_str().unwrap(),
    ]));
    (db, w.join("sequence"))
}

#[test]
fn the_stream_gives_the_batch_estimates_and_survives_bad_lines() {
    let tmp = tempfile::tempdir().unwrap();
    let (db, seq) = setup(tmp.path());
    let batch = tmp.path().join("batch");
    let batch_run = rewag(&[
        "localize",
        "--model",
        &model(),
        "--db",
        db.to_str().unwrap(),
        "--sequence",
        seq.join("sequence.csv").to_str().unwrap(),
        "--uniform",
        "--particles",
        "4000",
        "--seed",
        "3",
        "--out",
        batch.to_str().unwrap(),
    ]);
    ok(&batch_run);
    // With a compass, the heading-bins model's no-compass note stays out
    // (though 4,000 particles are fewer than it asks for without one).
    let notes = String::from_utf8_lossy(&batch_run.stderr);
    assert!(!notes.contains("place and heading together"), "{notes}");
    let track = std::fs::read_to_string(batch.join("track.csv")).unwrap();
    let batch_en: Vec<(f64, f64)> = track
        .lines()
        .skip(1)
        .map(|l| {
            let v: Vec<&str> = l.split(',').collect();
            (v[2].parse().unwrap(), v[3].parse().unwrap())
        })
        .collect();
    assert_eq!(batch_en.len(), 12);

    // The same frames, with a line that is not JSON, one that is not a
    // frame and one out of time order among them: each gets an error
    // object, none touches the filter.
    let good = frames(&seq);
    let mut input = lines(&good[..4]);
    input.push_str("this is not json\n");
    input.push_str("{\"t\": 99, \"picture\": \"a.png\"}\n");
    input.push_str(&lines(&good[4..7]));
    input.push_str(&format!(
        "{}\n",
        serde_json::json!({"t": 0.5, "image": "x.png", "odom": {"east": 1.0, "north": 0.0}})
    ));
    input.push('\n');
    input.push_str(&lines(&good[7..]));
    let out = stream(&db, &input, &[]);
    let (errors, estimates): (Vec<_>, Vec<_>) = out.iter().partition(|v| v.get("error").is_some());
    assert_eq!(errors.len(), 3, "{errors:?}");
    assert_eq!(errors[0]["line"], 5);
    assert!(
        errors[1]["error"].as_str().unwrap().contains("picture"),
        "{errors:?}"
    );
    assert!(
        errors[2]["error"]
            .as_str()
            .unwrap()
            .contains("out of time order"),
        "{errors:?}"
    );
    assert!(errors.iter().all(|e| e["predicted"] == false));
    assert_eq!(estimates.len(), 12);
    for (k, (e, (east, north))) in estimates.iter().zip(&batch_en).enumerate() {
        assert_eq!(e["frame"], k);
        let (x, y) = (e["east"].as_f64().unwrap(), e["north"].as_f64().unwrap());
        // track.csv and the stream both round to millimetres.
        assert!(
            (x - east).abs() < 1.5e-3 && (y - north).abs() < 1.5e-3,
            "frame {k}: stream ({x}, {y}), batch ({east}, {north})"
        );
        for key in ["lat", "lon", "spread_m", "ess", "converged", "latency_ms"] {
            assert!(e.get(key).is_some(), "{key} missing from {e}");
        }
    }

    // An image that cannot be read: an error object, the filter predicts
    // through it, and the stream goes on to the end.
    let mut broken = good.clone();
    let junk = tmp.path().join("junk.png");
    std::fs::write(&junk, b"not a png").unwrap();
    broken[5]["image"] = serde_json::json!(junk);
    let out = stream(&db, &lines(&broken), &[]);
    let errors: Vec<_> = out.iter().filter(|v| v.get("error").is_some()).collect();
    assert_eq!(errors.len(), 1, "{out:?}");
    assert!(errors[0]["error"].as_str().unwrap().contains("junk.png"));
    assert_eq!(errors[0]["predicted"], true);
    let frames_out: Vec<u64> = out.iter().filter_map(|v| v["frame"].as_u64()).collect();
    assert_eq!(frames_out, [0, 1, 2, 3, 4, 6, 7, 8, 9, 10, 11]);

    // Dropping to the newest frame: every frame is either estimated or
    // counted as skipped, and the last is always estimated.
    let out = stream(&db, &lines(&good), &["--queue", "newest"]);
    let skipped: u64 = out.iter().map(|v| v["skipped"].as_u64().unwrap()).sum();
    assert_eq!(out.len() as u64 + skipped, 12, "{out:?}");
    assert_eq!(out.last().unwrap()["frame"], 11);
}

#[test]
fn without_a_compass_a_seeded_drive_converges_and_finds_its_heading() {
    let tmp = tempfile::tempdir().unwrap();
    let city = ["--city", "31", "--size-km", "2"];
    let build = |db: &Path, stride: &[&str]| {
        ok(&rewag(
            &[
                &[
                    "build-db",
                    "--model",
                    &model(),
                    "--out",
                    db.to_str().unwrap(),
                ][..],
                stride,
                &city,
            ]
            .concat(),
        ))
    };
    // The model's own tiles (120 m every 60 m) overlap; tiles every
    // 120 m do not.
    let db = tmp.path().join("db.safetensors");
    let apart = tmp.path().join("apart.safetensors");
    build(&db, &[]);
    build(&apart, &["--tile-stride", "120"]);
    let out = tmp.path().join("run");
    let localize = |db: &Path, out: &Path, frames: &str, particles: &[&str]| {
        rewag(
            &[
                &[
                    "localize",
                    "--model",
                    &model(),
                    "--db",
                    db.to_str().unwrap(),
                    "--out",
                    out.to_str().unwrap(),
                    "--no-compass",
                    "--drive-seed",
                    "1004",
                    "--frames",
                    frames,
                    "--prior-offset",
                    "400,-300",
                    "--sigma",
                    "500",
                ][..],
                particles,
                &city,
            ]
            .concat(),
        )
    };
    // Not told how many, a heading-bins model without a compass runs on
    // twice the paper's particles, and says so; on overlapping tiles it
    // asks for no others.
    let short = localize(&db, &tmp.path().join("short"), "3", &[]);
    ok(&short);
    let stderr = String::from_utf8_lossy(&short.stderr);
    assert!(
        stderr.contains("60000 particles: a heading-bins model")
            && !stderr.contains("place and heading together")
            && !stderr.contains("build-db --tile-stride"),
        "{stderr}"
    );
    // Tiles that do not overlap converge less often without a compass:
    // the run says so, and which stride to build instead.
    let short = localize(&apart, &tmp.path().join("apart"), "3", &[]);
    ok(&short);
    let stderr = String::from_utf8_lossy(&short.stderr);
    assert!(
        stderr.contains("build-db --tile-stride 60"),
        "no overlap note: {stderr}"
    );
    let run = localize(&db, &out, "150", &["--particles", "20000"]);
    ok(&run);
    // The shipped model has heading bins, which without a compass need
    // more particles than the 20,000 given: the run says so.
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains("must find place and heading together")
            && stderr.contains("58 of 60 on 60000"),
        "no particles note: {stderr}"
    );
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert!(
        summary["convergence_step"].as_u64().is_some(),
        "did not converge: {summary}"
    );
    assert!(summary["final_error"].as_f64().unwrap() < 30.0, "{summary}");
    // The last row's heading against the drive's true final heading, from
    // the same drive written by `rewag world`.
    let track = std::fs::read_to_string(out.join("track.csv")).unwrap();
    let header: Vec<&str> = track.lines().next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let last: Vec<&str> = track.lines().last().unwrap().split(',').collect();
    let heading: f64 = last[col("heading")].parse().unwrap();
    let spread: f64 = last[col("heading_spread")].parse().unwrap();
    assert!(spread < 30.0, "heading spread {spread}°");
    let drive = rewag_world::City::new(rewag_world::CityConfig {
        seed: 31,
        style: rewag_world::Style::Grid,
        size: 2000.0,
        origin: None,
    })
    .unwrap()
    .drive(rewag_world::DriveConfig {
        seed: 1004,
        frames: 150,
        ..rewag_world::DriveConfig::default()
    })
    .unwrap();
    let truth = drive.frames.last().unwrap().camera_heading.to_degrees();
    let err = rewag_geo::heading::diff_deg(heading, truth).abs();
    assert!(err < 5.0, "final heading {heading:.1}°, truth {truth:.1}°");
}
