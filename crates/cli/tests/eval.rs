//! `rewag eval` is glue over `rewag_eval`: its table rows are the
//! library's results, printed.

use rewag_eval::{Experiment, Models, Settings};
use rewag_localize::output::table_row;
use std::path::Path;
use std::process::Command;

#[test]
fn eval_prints_the_libraries_results() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_rewag"))
        .args([
            "eval",
            "kitti",
            "--runs",
            "2",
            "--particles",
            "5000",
            "--out",
            out,
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        o.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&o.stderr)
    );

    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../models/synthetic-bins16-120m.safetensors");
    let model = rewag_net::Model::load(&path, None, &burn::tensor::Device::flex()).unwrap();
    let settings = Settings {
        out: dir.path().to_path_buf(),
        runs: 2,
        particles: 5_000,
        ..Settings::default()
    };
    let models = Models {
        main: &model,
        nopose: None,
        heading: None,
        no_pca: None,
    };
    let arms = settings
        .run(Experiment::Kitti, &models, &mut |_| {})
        .unwrap();
    let arm = &arms[0];
    for d in &arm.drives {
        let row = table_row(&format!("KITTI-like, drive {}", d.run), &d.summary);
        assert!(stdout.contains(&row), "{row}\nnot in\n{stdout}");
    }
    let mean = table_row("**KITTI-like, mean**", &arm.mean);
    assert!(stdout.contains(&mean), "{mean}\nnot in\n{stdout}");
}
