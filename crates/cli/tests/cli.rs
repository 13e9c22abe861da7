//! The binary end to end, as a user runs it.

use std::process::Command;

fn rewag(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rewag"))
        .args(args)
        .output()
        .expect("run rewag")
}

/// A run's standard output, once it is known to have succeeded (else its
/// output and errors are the failure's message).
fn stdout_of_success(o: &std::process::Output) -> String {
    let text = String::from_utf8_lossy(&o.stdout).into_owned();
    assert!(
        o.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&o.stderr)
    );
    text
}

/// The demo's arguments for a 1 km city, 3 frames and 500 particles.
fn short_demo<'a>(model: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "demo",
        "--model",
        model,
        "--size-km",
        "1",
        "--frames",
        "3",
        "--particles",
        "500",
        "--out",
        out,
    ]
}

#[test]
fn help_lists_every_subcommand() {
    let out = rewag(&["--help"]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    for cmd in [
        "grid",
        "locate",
        "world",
        "train",
        "build-db",
        "localize",
        "demo",
        "eval",
        "calibrate",
        "ensemble",
        "bench",
    ] {
        assert!(
            text.lines().any(|l| l.trim_start().starts_with(cmd)),
            "{cmd} missing from --help"
        );
    }
}

#[test]
fn grid_writes_geojson_and_locate_finds_the_tile() {
    let dir = tempfile::tempdir().unwrap();
    let gj = dir.path().join("tiles.geojson");
    // A 600 m × 300 m area in Chicago, then the flags of each call.
    let area = ["--origin", "41.8781,-87.6298", "--extent", "600,300"];
    let with_area = |cmd: &str, rest: &[&str]| rewag(&[&[cmd][..], &area, rest].concat());
    let out = with_area("grid", &["--geojson", gj.to_str().unwrap()]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(String::from_utf8_lossy(&out.stdout).contains("10 × 5 = 50"));
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&gj).unwrap()).unwrap();
    assert_eq!(doc["features"].as_array().unwrap().len(), 50);

    let out = with_area("locate", &["--point", "41.8781,-87.6298"]);
    assert!(out.status.success());
    assert!(String::from_utf8_lossy(&out.stdout).contains("col 5, row 2"));
    // Outside, and malformed input: clear errors, no panic.
    let out = with_area("locate", &["--point", "42.0,-87.6298"]);
    assert!(
        !out.status.success() && String::from_utf8_lossy(&out.stderr).contains("outside the grid")
    );
    // Half-stride tiles: four times as many, still 60 m each; a stride
    // past the side is refused with the flag named.
    let out = with_area("grid", &["--tile-stride", "30"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.contains("20 × 10 = 200"),
        "{text}"
    );
    assert!(
        text.contains("tile side   60 m") && text.contains("stride      30 m"),
        "{text}"
    );
    let out = rewag(&["grid", "--origin", "0,0", "--tile-stride", "90"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("--tile-stride") && err.contains("gaps"),
        "{err}"
    );
    let out = rewag(&["grid", "--origin", "41.8781,abc"]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        !out.status.success() && err.contains("--origin") && err.contains("abc"),
        "{err}"
    );
    assert!(!err.contains("panicked"));
}

#[test]
fn world_writes_every_product_and_is_reproducible() {
    let dir = tempfile::tempdir().unwrap();
    let run = |out: &std::path::Path| {
        let o = rewag(&[
            "world",
            "--seed",
            "7",
            "--style",
            "organic",
            "--size-km",
            "1",
            "--out",
            out.to_str().unwrap(),
            "--frames",
            "6",
            "--samples",
            "2",
            "--vigor",
            "--vigor-size",
            "64,32",
            "--sequence",
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    run(&a);
    run(&b);
    for f in [
        "overview.png",
        "drive.png",
        "drive.csv",
        "samples/00_tile.png",
        "samples/00_view90.png",
        "samples/00_view72.png",
        "samples/01_pano.png",
        "sequence/sequence.csv",
    ] {
        let (x, y) = (
            std::fs::read(a.join(f)).unwrap(),
            std::fs::read(b.join(f)).unwrap(),
        );
        assert_eq!(x, y, "{f} differs between two runs with the same seed");
    }
    assert!(a
        .join("vigor/splits/Synth7/pano_label_balanced.txt")
        .exists());
}

#[test]
fn eval_retrieval_says_which_grid_it_measured_on() {
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().to_str().unwrap();
    // Retrieval runs no filter, so a filter setting that `eval c1` would
    // refuse (no particles) is no reason to refuse it.
    let small = [
        "--retrieval-size-km",
        "0.3",
        "--queries",
        "3",
        "--out",
        dir,
        "--particles",
        "0",
    ];
    for (stride, header) in [
        // The shipped model's own tiles: 120 m images every 60 m.
        (None, "25 tiles of 120 m every 60 m (1% = 1 tile), 3 views"),
        (Some("30"), "100 tiles of 120 m every 30 m (1% = 1 tile)"),
    ] {
        let mut args = vec!["eval", "retrieval"];
        args.extend(small);
        if let Some(s) = stride {
            args.extend(["--tile-stride", s]);
        }
        let o = rewag(&args);
        let text = stdout_of_success(&o);
        assert!(text.lines().next().unwrap().contains(header), "{text}");
        // The shipped pose-aware and no-pose models, sunny and overcast,
        // each with eight rates that are percentages, an offset span (none
        // for the model without the offset input) and the bottom-half share
        // of the views near their tile's edge — none on the overlapping
        // grid, whose nearest tile centre is within a quarter tile.
        let rows: Vec<&str> = text
            .lines()
            .filter(|l| l.starts_with("| pose-aware |") || l.starts_with("| no pose |"))
            .collect();
        assert_eq!(rows.len(), 4, "{text}");
        for row in &rows {
            let cells: Vec<&str> = row.split('|').map(str::trim).collect();
            let span: f64 = cells[cells.len() - 4].parse().unwrap();
            if cells[1] == "no pose" {
                assert_eq!(span, 0.0, "{row}");
            } else {
                assert!(span > 0.0 && span < 2.0, "{row}");
            }
            let (rates, near) = cells[cells.len() - 2].split_once(" / ").unwrap();
            let rates: Vec<f64> = cells[3..cells.len() - 4]
                .iter()
                .chain(&cells[cells.len() - 3..cells.len() - 2])
                .chain(&[rates])
                .flat_map(|c| c.split(" / "))
                .map(|c| c.strip_suffix('%').unwrap().parse().unwrap())
                .collect();
            assert_eq!(rates.len(), 8, "{row}");
            assert!(rates.iter().all(|r| (0.0..=100.0).contains(r)), "{row}");
            if stride.is_some() {
                assert_eq!(near, "– (no view near)", "{row}");
            } else if near != "– (no view near)" {
                let (b, share) = near
                    .strip_suffix("% of views)")
                    .unwrap()
                    .split_once("% (")
                    .unwrap();
                let (b, share): (f64, f64) = (b.parse().unwrap(), share.parse().unwrap());
                assert!(
                    (0.0..=100.0).contains(&b) && share > 0.0 && share <= 100.0,
                    "{row}"
                );
            }
        }
        // The figures of the first query: the panel (query at 360 × 180
        // beside six tiles of 180 px) and the heat map over the square city.
        assert!(text.contains("figures:"), "{text}");
        for (f, size) in [
            ("retrieval.png", (1608, 284)),
            ("similarity.png", (800, 800)),
        ] {
            let img = image::open(out.path().join(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
            assert_eq!((img.width(), img.height()), size, "{f}");
        }
    }
}

/// `eval retrieval` of a few sunny views on a small city, with `more`.
fn sunny_retrieval(
    size_km: &str,
    queries: &str,
    out: &std::path::Path,
    more: &[&str],
) -> std::process::Output {
    let mut args = vec![
        "eval",
        "retrieval",
        "--retrieval-size-km",
        size_km,
        "--queries",
        queries,
        "--condition",
        "sunny",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(more);
    rewag(&args)
}

#[test]
fn eval_retrieval_takes_its_views_along_drives_when_asked() {
    let out = tempfile::tempdir().unwrap();
    let o = sunny_retrieval(
        "0.6",
        "4",
        out.path(),
        &["--retrieval-views", "drives", "--retrieval-style", "grid"],
    );
    let text = stdout_of_success(&o);
    assert!(
        text.lines()
            .next()
            .unwrap()
            .contains("4 views along drives"),
        "{text}"
    );
    let rows = text
        .lines()
        .filter(|l| l.starts_with("| pose-aware | sunny |") || l.starts_with("| no pose | sunny |"))
        .count();
    assert_eq!(rows, 2, "pose-aware and no pose, sunny: {text}");
}

#[test]
fn eval_retrieval_measures_a_model_given_twice_once() {
    let out = tempfile::tempdir().unwrap();
    let shipped = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../models/synthetic-bins16-120m.safetensors"
    );
    let o = sunny_retrieval(
        "0.3",
        "3",
        out.path(),
        &["--model", shipped, "--nopose-model", shipped],
    );
    let text = stdout_of_success(&o);
    assert!(
        text.contains("not measured twice: no pose is the pose-aware model"),
        "{text}"
    );
    let rows: Vec<&str> = text.lines().filter(|l| l.starts_with("| ")).collect();
    // The header, then one model in one light.
    assert_eq!(rows.len(), 2, "{text}");
    assert!(rows[1].starts_with("| pose-aware | sunny |"), "{text}");
}

#[test]
fn bad_filter_settings_are_refused_before_any_database_is_built() {
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().to_str().unwrap();
    // Refused by the argument parser (the flag and the range named), or by
    // the filter's own check (the setting and the flags named).
    for (args, flag, why) in [
        (
            vec!["demo", "--particles", "0"],
            "--particles",
            "at least 1",
        ),
        (
            vec!["demo", "--similarity-sigma", "0"],
            "--similarity-sigma",
            "> 0",
        ),
        (
            vec!["eval", "c1", "--similarity-sigma=-1"],
            "--similarity-sigma",
            "similarity.sigma",
        ),
        (
            vec!["eval", "c1", "--tempering-ess", "2"],
            "--similarity-sigma",
            "tempering_ess",
        ),
    ] {
        let mut args = args.clone();
        args.extend(["--out", dir]);
        let o = rewag(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{args:?} ran");
        assert!(err.contains(why) && err.contains(flag), "{args:?}: {err}");
        let written: Vec<_> = std::fs::read_dir(out.path()).unwrap().collect();
        assert!(written.is_empty(), "{args:?} wrote {written:?}");
    }
}

#[test]
fn calibrate_writes_a_sigma_that_the_demo_then_uses() {
    let out = tempfile::tempdir().unwrap();
    let dir = out.path().to_str().unwrap();
    let shipped = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../models/synthetic-bins16-120m.safetensors");
    // The shipped weights without their stored σ: calibrate must add one.
    let device = burn::tensor::Device::flex();
    let mut original = rewag_net::Model::load(&shipped, None, &device).unwrap();
    original.similarity_sigma = None;
    let model = out.path().join("m.safetensors");
    original.save(&model).unwrap();
    assert_eq!(
        rewag_net::Model::load(&model, None, &device)
            .unwrap()
            .similarity_sigma,
        None
    );
    let m = model.to_str().unwrap();

    let o = rewag(&["calibrate", "--model", m, "--views", "40", "--write"]);
    let text = stdout_of_success(&o);
    let written: f64 = text
        .lines()
        .find_map(|l| l.strip_prefix("wrote σ = "))
        .and_then(|l| l.split_whitespace().next())
        .unwrap_or_else(|| panic!("no σ written: {text}"))
        .parse()
        .unwrap();
    assert!(written > 0.0 && written < 2.0, "{written}");
    let back = rewag_net::Model::load(&model, None, &device).unwrap();
    assert_eq!(back.similarity_sigma, Some(written));
    // The weights are untouched: the same hash, so its databases stay valid.
    assert_eq!(back.hash(), original.hash());

    // The demo takes the model's σ unless told otherwise.
    let demo = |extra: &[&str]| {
        let mut args = short_demo(m, dir);
        args.extend(extra);
        let o = rewag(&args);
        let err = String::from_utf8_lossy(&o.stderr).into_owned();
        assert!(o.status.success(), "{err}");
        err
    };
    let own = demo(&[]);
    assert!(
        own.contains(&format!("similarity σ = {written} (the model's own")),
        "{own}"
    );
    let asked = demo(&["--similarity-sigma", "0.2"]);
    assert!(
        asked.contains("similarity σ = 0.2 (--similarity-sigma)"),
        "{asked}"
    );
}

/// `rewag ensemble` joins models of one architecture into a file the demo
/// runs with, and refuses models that cannot be averaged, writing nothing.
#[test]
fn ensemble_joins_models_that_the_demo_then_runs_with() {
    let out = tempfile::tempdir().unwrap();
    let models = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../models");
    let shipped = models.join("synthetic-bins16-120m.safetensors");
    let shipped = shipped.to_str().unwrap();
    let joined = out.path().join("pair.safetensors");
    let pair = joined.to_str().unwrap();
    let o = rewag(&["ensemble", shipped, shipped, "--out", pair]);
    let text = stdout_of_success(&o);
    assert!(
        text.contains("2 networks") && text.contains("rewag calibrate"),
        "{text}"
    );
    let device = burn::tensor::Device::flex();
    let back = rewag_net::Model::load(&joined, None, &device).unwrap();
    let one = rewag_net::Model::load(std::path::Path::new(shipped), None, &device).unwrap();
    assert_eq!(back.ensemble.len(), 1);
    assert_eq!(back.descriptor_len(), 2 * one.descriptor_len());
    assert_eq!(
        back.similarity_sigma, None,
        "the mean's σ is not a member's"
    );
    let dir = out.path().join("demo");
    stdout_of_success(&rewag(&short_demo(pair, dir.to_str().unwrap())));

    let small = models.join("synthetic-small.safetensors");
    let other = out.path().join("other.safetensors");
    let o = rewag(&[
        "ensemble",
        shipped,
        small.to_str().unwrap(),
        "--out",
        other.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("model 2 has another architecture"),
        "{err}"
    );
    assert!(!other.exists());
    let o = rewag(&["ensemble", shipped, pair, "--out", pair]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("one of the models joined"),
        "{err}"
    );
}

/// Flags whose values cannot mean anything are refused by the parser,
/// before a model is loaded or a database built (#22), naming the range.
#[test]
fn meaningless_numbers_are_refused_before_any_work() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let out = out.to_str().unwrap();
    let localize = |flag: &str, value: &str| {
        rewag(&[
            "localize",
            "--model",
            "no-such.safetensors",
            "--db",
            "no-such.db",
            "--city",
            "7",
            "--prior-offset",
            "0,0",
            "--out",
            out,
            flag,
            value,
        ])
    };
    for (flag, value, says) in [
        ("--odometry-sigma", "nan", "finite"),
        ("--odometry-sigma", "-1", "≥ 0"),
        ("--compass-sigma", "nan", "finite"),
        ("--mount-yaw", "nan", "finite"),
        ("--fov", "0", "1…180"),
        ("--fov", "400", "1…180"),
        ("--sigma", "0", "> 0"),
        ("--similarity-sigma", "-0.1", "> 0"),
        ("--frames", "0", "at least 1"),
        ("--particles", "0", "at least 1"),
    ] {
        let r = localize(flag, value);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success(), "{flag} {value} was accepted");
        assert!(
            err.contains(flag) && err.contains(says),
            "{flag} {value}: {err}"
        );
        // Refused by the parser: the missing model was never opened.
        assert!(!err.contains("no-such"), "{flag} {value}: {err}");
    }
    for args in [
        &["demo", "--frames", "0"][..],
        &[
            "build-db",
            "--model",
            "m",
            "--out",
            "o",
            "--city",
            "7",
            "--tile-px",
            "0",
        ],
        &[
            "build-db", "--model", "m", "--out", "o", "--city", "7", "--batch", "0",
        ],
        &["calibrate", "--model", "m", "--fov", "0"],
        &["eval", "retrieval", "--fov", "180"],
        &["world", "--out", out, "--mount-yaw", "inf"],
    ] {
        let r = rewag(args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success(), "{args:?} was accepted");
        assert!(err.contains("invalid value"), "{args:?}: {err}");
    }
    assert!(
        !std::path::Path::new(out).exists(),
        "a refused run wrote {out}"
    );
}

/// A user error prints its message, once per cause, and no backtrace even
/// with `RUST_BACKTRACE=1` in the environment (#22).
#[test]
fn user_errors_print_their_message_not_a_backtrace() {
    let out = Command::new(env!("CARGO_BIN_EXE_rewag"))
        .args(["demo", "--model", "no-such-model.safetensors"])
        .env("RUST_BACKTRACE", "1")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(err.starts_with("Error: loading the model"), "{err}");
    assert!(!err.to_lowercase().contains("backtrace"), "{err}");
    assert_eq!(err.matches("No such file").count(), 1, "{err}");
    assert!(err.lines().count() <= 3, "{err}");
}

/// A database of another city than the frames', and a prior far outside
/// the database, are refused before the first frame (#22): both used to
/// run to the end and report a track hundreds of metres off.
#[test]
fn frames_from_another_city_and_a_prior_outside_the_database_are_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let db = tmp.path().join("city7.db.safetensors");
    let model = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../models/synthetic-bins16-120m.safetensors");
    let model = model.to_str().unwrap();
    let built = rewag(&[
        "build-db",
        "--model",
        model,
        "--city",
        "7",
        "--size-km",
        "0.6",
        "--out",
        db.to_str().unwrap(),
    ]);
    assert!(
        built.status.success(),
        "{}",
        String::from_utf8_lossy(&built.stderr)
    );
    let out = tmp.path().join("run");
    let localize = |rest: &[&str]| {
        rewag(
            &[
                &["localize", "--model", model, "--db", db.to_str().unwrap()][..],
                &["--out", out.to_str().unwrap(), "--frames", "2"],
                rest,
            ]
            .concat(),
        )
    };
    for city in [
        &["--city", "8", "--size-km", "0.6"][..],
        &["--city", "7", "--size-km", "1"],
        &["--city", "7", "--size-km", "0.6", "--style", "organic"],
    ] {
        let r = localize(&[city, &["--prior-offset", "0,0", "--sigma", "100"]].concat());
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success(), "{city:?} was accepted");
        assert!(
            err.contains("was built from") && err.contains("seed 7"),
            "{city:?}: {err}"
        );
    }
    let same = ["--city", "7", "--size-km", "0.6"];
    let r = localize(&[&same[..], &["--prior-offset", "1e9,0", "--sigma", "100"]].concat());
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("3σ outside the database"),
        "{err}"
    );
    // Right city, prior inside: it runs.
    let r = localize(&[&same[..], &["--prior-offset", "50,0", "--sigma", "100"]].concat());
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    // A real sequence recorded somewhere else (0° N, 0° E) is refused
    // before the first frame.
    let seq = tmp.path().join("seq");
    std::fs::create_dir_all(&seq).unwrap();
    for k in 0..2 {
        image::RgbImage::from_pixel(64, 32, image::Rgb([90, 90, 90]))
            .save(seq.join(format!("{k}.png")))
            .unwrap();
    }
    let csv = seq.join("frames.csv");
    std::fs::write(
        &csv,
        "timestamp,image,lat,lon,heading,odom_east,odom_north\n0,0.png,0.0,0.0,0,0,0\n1,1.png,0.0001,0.0,0,0,11\n",
    )
    .unwrap();
    let r = rewag(&[
        "localize",
        "--model",
        model,
        "--db",
        db.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--sequence",
        csv.to_str().unwrap(),
        "--uniform",
    ]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success(), "{err}");
    assert!(err.contains("none of the 2 frames"), "{err}");
}

/// Output paths that cannot be written and particle counts beyond memory
/// are refused before the model is even read (#22): they used to fail after
/// the whole build or drive, or abort the process.
#[test]
fn unwritable_outputs_and_too_many_particles_are_refused_first() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().to_str().unwrap();
    let file = tmp.path().join("a-file");
    std::fs::write(&file, b"x").unwrap();
    let file = file.to_str().unwrap();
    // A localize run whose model and database do not exist: anything that
    // reads them first fails on them instead.
    const LOCALIZE: &[&str] = &[
        "localize",
        "--model",
        "no-such-model",
        "--db",
        "d",
        "--city",
        "7",
        "--uniform",
    ];
    let cases: [(Vec<&str>, &str); 3] = [
        (
            vec![
                "build-db",
                "--model",
                "no-such-model",
                "--city",
                "7",
                "--out",
                dir,
            ],
            "is a folder",
        ),
        ([LOCALIZE, &["--out", file]].concat(), "is a file"),
        (
            vec!["demo", "--model", "no-such-model", "--out", file],
            "is a file",
        ),
    ];
    for (args, says) in cases {
        let r = rewag(&args);
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(!r.status.success() && err.contains(says), "{args:?}: {err}");
        assert!(
            !err.contains("no-such-model"),
            "{args:?} read the model first: {err}"
        );
    }
    if std::path::Path::new("/proc/meminfo").exists() {
        let r = rewag(&[LOCALIZE, &["--particles", "10000000000", "--out", dir]].concat());
        let err = String::from_utf8_lossy(&r.stderr);
        assert!(
            !r.status.success() && err.contains("GB are available"),
            "{err}"
        );
    }
}

/// A GeoTIFF that misses the area would give identical blank descriptors
/// that match nothing: `build-db` refuses it before any tile, and writes
/// nothing (#22).
#[test]
fn a_geotiff_that_misses_the_area_is_refused() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    let tiff = root.join("../shared/data/geotiff/cogeo.tif");
    assert!(tiff.exists(), "missing shared data {}", tiff.display());
    let model = root.join("models/synthetic-bins16-120m.safetensors");
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("db.safetensors");
    let build_at = |origin: &str| {
        rewag(&[
            "build-db",
            "--model",
            model.to_str().unwrap(),
            "--geotiff",
            tiff.to_str().unwrap(),
            "--origin",
            origin,
            "--extent",
            "300,300",
            "--out",
            out.to_str().unwrap(),
        ])
    };
    let r = build_at("10,10");
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(!r.status.success(), "{err}");
    assert!(err.contains("covers none of the 25 tiles"), "{err}");
    assert!(!err.contains("tiles/s"), "tiles were computed: {err}");
    assert!(!out.exists());
    // Centred on the raster's north-west corner (GDAL: 37°40'14.80" N,
    // 128°39'19.42" E), part of the area has imagery: built, with a warning
    // that counts the tiles outside it.
    let r = build_at("37.670778,128.655394");
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(r.status.success(), "{err}");
    assert!(err.contains("of 25 tiles lie outside the imagery"), "{err}");
    assert!(out.exists());
}
