//! `rewag train` killed mid-epoch resumes from its checkpoint and ends with
//! exactly the model an uninterrupted run makes: no batch repeated or
//! skipped, Adam's state, the mining pool and the average of the weights
//! (`ema_decay`; the model saved is that average) restored.

use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

const TINY: &str = r#"
seed = 3
batch = 4
learning_rate = 1e-3
epoch_steps = 15
triplet_epochs = 2
trinomial_epochs = 2
validation_queries = 0
ema_decay = 0.9
mining_pool = 12
cities = 2

[city]
seed = 11
style = "grid"
size = 800.0

[validation_city]
seed = 12
style = "organic"
size = 600.0

[pairs]
tile_side = 60.0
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

fn config(dir: &Path, name: &str) -> std::path::PathBuf {
    let p = dir.join(format!("{name}.toml"));
    let out = dir.join(format!("{name}.safetensors"));
    std::fs::write(&p, format!("out = {:?}\n{TINY}", out.to_str().unwrap())).unwrap();
    p
}

fn train(cfg: &Path) -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rewag"));
    c.args(["train", "--config", cfg.to_str().unwrap()]);
    c
}

#[test]
fn killed_training_resumes_where_it_stopped() {
    let dir = tempfile::tempdir().unwrap();
    let whole = config(dir.path(), "whole");
    let out = train(&whole).output().unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // `--curve-only` redraws the same curve from the logs alone.
    let png = dir.path().join("whole.curve.png");
    let drawn = std::fs::read(&png).unwrap();
    std::fs::remove_file(&png).unwrap();
    let redraw = train(&whole).arg("--curve-only").output().unwrap();
    assert!(redraw.status.success());
    assert!(
        std::fs::read(&png).unwrap() == drawn,
        "redrawn curve differs"
    );
    let none = train(&whole)
        .args(["--curve-only", "--out"])
        .arg(dir.path().join("absent.safetensors"))
        .output()
        .unwrap();
    assert!(!none.status.success(), "a curve of no logs was drawn");
    assert!(String::from_utf8_lossy(&none.stderr).contains("absent.steps.csv"));

    // Kill the second run a few steps after its first checkpoint.
    let cut = config(dir.path(), "cut");
    let mut child = train(&cut).stderr(Stdio::piped()).spawn().unwrap();
    let stderr = BufReader::new(child.stderr.take().unwrap());
    let start = Instant::now();
    let mut seen_checkpoint = false;
    for line in stderr.lines() {
        let line = line.unwrap();
        if line.starts_with("checkpoint at step 15") {
            seen_checkpoint = true;
        }
        // The next progress line is step 20, mid-epoch 2.
        if seen_checkpoint && line.contains("step     20/60") {
            child.kill().unwrap();
            break;
        }
        assert!(start.elapsed() < Duration::from_secs(300), "training hangs");
    }
    let status = child.wait().unwrap();
    assert!(seen_checkpoint, "no checkpoint was reported");
    assert!(!status.success(), "the run finished before it was killed");
    assert!(
        !dir.path().join("cut.safetensors").exists(),
        "a killed run must not leave a final model"
    );

    let resumed = train(&cut).output().unwrap();
    let log = String::from_utf8_lossy(&resumed.stderr);
    assert!(resumed.status.success(), "{log}");
    assert!(
        log.contains("at step 15"),
        "did not resume at the checkpoint:\n{log}"
    );
    assert!(
        !log.contains("step     10/60"),
        "repeated steps before the checkpoint:\n{log}"
    );
    // The log reads as one run: each step once, with the same batch.
    let steps = |name: &str| -> Vec<(String, String)> {
        std::fs::read_to_string(dir.path().join(format!("{name}.steps.csv")))
            .unwrap()
            .lines()
            .skip(1)
            .map(|l| {
                let f: Vec<&str> = l.split(',').collect();
                (f[0].to_string(), f[3].to_string())
            })
            .collect()
    };
    let (ws, cs) = (steps("whole"), steps("cut"));
    assert_eq!(ws.len(), 60);
    assert_eq!(ws, cs);
    let a = std::fs::read(dir.path().join("whole.safetensors")).unwrap();
    let b = std::fs::read(dir.path().join("cut.safetensors")).unwrap();
    assert!(
        a == b,
        "the resumed run's model differs from the uninterrupted one"
    );

    // A checkpoint of another configuration is refused, not silently used.
    let text = std::fs::read_to_string(&cut)
        .unwrap()
        .replace("seed = 3", "seed = 4");
    std::fs::write(&cut, text).unwrap();
    let other = train(&cut).output().unwrap();
    assert!(!other.status.success());
    assert!(
        String::from_utf8_lossy(&other.stderr).contains("another training configuration"),
        "{}",
        String::from_utf8_lossy(&other.stderr)
    );
}

#[test]
fn a_mirrored_recipe_trains_the_plain_model_and_saves_it_mirrored() {
    // `[net] mirror` is how the weights are used: the run (mining,
    // validation, checkpoints) is the plain recipe's, the file says mirror.
    let dir = tempfile::tempdir().unwrap();
    let plain = config(dir.path(), "plain");
    let mirrored = config(dir.path(), "mirrored");
    let text = std::fs::read_to_string(&mirrored)
        .unwrap()
        .replace("[net]\n", "[net]\nmirror = true\n");
    std::fs::write(&mirrored, text).unwrap();
    for cfg in [&plain, &mirrored] {
        let out = train(cfg).output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    let load = |name: &str| {
        rewag_net::Model::load(
            &dir.path().join(format!("{name}.safetensors")),
            None,
            &burn::tensor::Device::flex(),
        )
        .unwrap()
    };
    let (plain, mut mirrored) = (load("plain"), load("mirrored"));
    assert!(mirrored.config.mirror && !plain.config.mirror);
    assert_ne!(mirrored.hash(), plain.hash());
    mirrored.config.mirror = false;
    assert_eq!(mirrored.hash(), plain.hash(), "the weights differ");
}

#[test]
fn a_snapshot_is_the_file_a_run_ending_there_saves() {
    // TINY has a constant learning rate: its first two epochs (30 steps)
    // are the whole of a run of two epochs, so the 60-step run's snapshot
    // at step 30 must be that run's file byte for byte — the average of
    // the weights, the tiling and the usage (`mirror`) included. Adding
    // snapshots to a recipe does not change what resumes it.
    let dir = tempfile::tempdir().unwrap();
    let with_mirror = |name: &str, edit: &dyn Fn(String) -> String| {
        let cfg = config(dir.path(), name);
        let text = std::fs::read_to_string(&cfg)
            .unwrap()
            .replace("[net]\n", "[net]\nmirror = true\n");
        std::fs::write(&cfg, edit(text)).unwrap();
        cfg
    };
    let long = with_mirror("long", &|t| format!("snapshots = [20, 30]\n{t}"));
    let short = with_mirror("short", &|t| {
        t.replace("trinomial_epochs = 2", "trinomial_epochs = 0")
    });
    for cfg in [&long, &short] {
        let out = train(cfg).output().unwrap();
        let log = String::from_utf8_lossy(&out.stderr);
        assert!(out.status.success(), "{log}");
        if cfg == &long {
            for step in [20, 30] {
                let path = dir.path().join(format!("long.step-{step}.safetensors"));
                assert!(
                    log.contains(&format!("snapshot at step {step}: {}", path.display())),
                    "{log}"
                );
            }
        }
    }
    let read = |name: &str| std::fs::read(dir.path().join(name)).unwrap();
    assert!(
        read("long.step-30.safetensors") == read("short.safetensors"),
        "the snapshot at step 30 differs from the file of the run that ends there"
    );
    assert!(read("long.step-20.safetensors") != read("long.step-30.safetensors"));
    assert!(read("long.step-30.safetensors") != read("long.safetensors"));
    let snapshot = rewag_net::Model::load(
        &dir.path().join("long.step-20.safetensors"),
        None,
        &burn::tensor::Device::flex(),
    )
    .unwrap();
    assert!(snapshot.config.mirror && snapshot.tiling.is_some());
}

#[test]
fn bench_train_times_the_plain_step_of_a_mirrored_recipe() {
    // The shipped recipe says `mirror` and `turn_blend`: the step `bench
    // train` times is the one `train` takes, of the plain network.
    let dir = tempfile::tempdir().unwrap();
    let cfg = config(dir.path(), "mirrored");
    let text = std::fs::read_to_string(&cfg)
        .unwrap()
        .replace("[net]\n", "[net]\nmirror = true\n");
    std::fs::write(&cfg, text).unwrap();
    let out = Command::new(env!("CARGO_BIN_EXE_rewag"))
        .args(["bench", "train", "--config", cfg.to_str().unwrap()])
        .args(["--steps", "1"])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(stdout.contains("batch 4"), "{stdout}");
}
