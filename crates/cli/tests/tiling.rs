//! A model trained on tiles wider than their cells (`[pairs] tile_stride`)
//! records its tiling, and every command that makes tiles for it uses that
//! tiling by default and refuses another side.

use std::path::Path;
use std::process::{Command, Output};

const TINY: &str = r#"
seed = 3
batch = 4
learning_rate = 1e-3
epoch_steps = 4
triplet_epochs = 1
trinomial_epochs = 0
validation_queries = 0
mining_pool = 0
cities = 1

[city]
seed = 11
style = "grid"
size = 800.0

[validation_city]
seed = 12
style = "organic"
size = 600.0

[pairs]
tile_side = 90.0
tile_stride = 60.0
tile_px = 32
ground_size = [32, 16]

[net]
heads = 2
pose = "full"
sat_size = [32, 32]
ground_size = [16, 32]
normalization = "image_net"

[net.backbone]
kind = "small"
layers = [{ conv = 4 }, "pool", { conv = 8 }, "pool"]
"#;

fn rewag(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_rewag"))
        .args(args)
        .output()
        .expect("run rewag")
}

fn ok(out: &Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "{err}");
    err
}

/// Writes a config of `reach` and returns (config, model path).
fn config(dir: &Path, name: &str, reach: f64) -> (String, String) {
    let p = dir.join(format!("{name}.toml"));
    let out = dir.join(format!("{name}.safetensors"));
    let text = format!("out = {:?}\n{TINY}", out.to_str().unwrap()).replace(
        "tile_stride = 60.0",
        &format!("tile_stride = 60.0\npositive_reach = {reach}"),
    );
    std::fs::write(&p, text).unwrap();
    (p.display().to_string(), out.display().to_string())
}

#[test]
fn a_model_of_wide_tiles_gets_its_own_tiles_everywhere() {
    let dir = tempfile::tempdir().unwrap();
    // 90 m tiles every 60 m: a positive centred within 30 m of the pose.
    let (bad, _) = config(dir.path(), "bad", 0.5);
    let r = rewag(&["train", "--config", &bad]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("pairs.positive_reach") && err.contains("0.3333"),
        "{err}"
    );
    let (cfg, model) = config(dir.path(), "wide", 0.3333);
    ok(&rewag(&["train", "--config", &cfg]));

    let city = ["--city", "5", "--size-km", "0.6"];
    let build = |name: &str, rest: &[&str]| {
        let db = dir.path().join(name);
        let db = db.to_str().unwrap();
        rewag(
            &[
                &["build-db", "--model", &model, "--out", db][..],
                &city,
                rest,
            ]
            .concat(),
        )
    };
    let err = ok(&build("own.db", &[]));
    assert!(err.contains("10 × 10 tiles of 90 m every 60 m"), "{err}");
    let r = build("sixty.db", &["--tile-side", "60"]);
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(
        !r.status.success() && err.contains("trained on tiles of 90 m"),
        "{err}"
    );
    // Its own side with another stride is the user's to choose.
    let err = ok(&build("thirty.db", &["--tile-stride", "30"]));
    assert!(err.contains("20 × 20 tiles of 90 m every 30 m"), "{err}");

    let err = ok(&rewag(&["calibrate", "--model", &model, "--views", "20"]));
    assert!(err.contains("tiles of 90 m every 60 m"), "{err}");
}
