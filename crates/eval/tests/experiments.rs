//! The experiments library on the KITTI-like scenario (32 × 32 tiles, 34
//! frames: seconds), with the shipped model.

use rewag_eval::{Event, Experiment, Models, Settings};
use std::path::Path;

fn model() -> rewag_net::Model {
    let path = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../models/synthetic-bins16-120m.safetensors");
    rewag_net::Model::load(&path, None, &burn::tensor::Device::flex())
        .unwrap_or_else(|e| panic!("the shipped model {}: {e}", path.display()))
}

#[test]
fn a_rerun_reuses_the_database_and_repeats_every_drive() {
    let model = model();
    let dir = tempfile::tempdir().unwrap();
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
    let run = || {
        let (mut built, mut reused, mut drives) = (0, 0, Vec::new());
        let result = settings
            .run(Experiment::Kitti, &models, &mut |e| match e {
                Event::Database(p) => built = built.max(p.done),
                Event::Reused { .. } => reused += 1,
                Event::Drive { arm, drive } => drives.push((arm.to_string(), *drive)),
                Event::Sigma { sigma, .. } => assert_eq!(Some(sigma), model.similarity_sigma),
            })
            .unwrap();
        (result, built, reused, drives)
    };
    let (first, built, reused, reported) = run();
    assert_eq!(
        (built, reused),
        (32 * 32, 0),
        "the first run builds all 1,024 tiles"
    );
    assert_eq!(first.len(), 1);
    let arm = &first[0];
    assert_eq!(arm.name, "KITTI-like");
    assert_eq!(arm.drives.len(), 2);
    for (k, d) in arm.drives.iter().enumerate() {
        assert_eq!(d.run, k as u64);
        assert_eq!(d.summary.steps, 34);
        assert!(d.summary.final_error.is_finite() && d.summary.average_error > 0.0);
        assert_eq!(
            d.heading_error, None,
            "a trusted compass: no per-particle heading"
        );
        assert_eq!(
            reported[k],
            (arm.name.clone(), *d),
            "each drive is reported as it ends"
        );
    }
    // Two drives of other seeds and prior directions are two outcomes.
    assert_ne!(arm.drives[0].summary, arm.drives[1].summary);
    let mean = (arm.drives[0].summary.final_error + arm.drives[1].summary.final_error) / 2.0;
    assert!((arm.mean.final_error - mean).abs() < 1e-9);

    let (again, built, reused, _) = run();
    assert_eq!(
        (built, reused),
        (0, 1),
        "the second run reuses the database"
    );
    assert_eq!(again, first, "same settings, same drives, same results");
}

#[test]
fn experiments_name_the_models_they_lack_and_settings_are_checked() {
    let model = model();
    let only_main = Models {
        main: &model,
        nopose: None,
        heading: None,
        no_pca: None,
    };
    let err = Experiment::Pose.arms(&only_main).err().unwrap().to_string();
    assert!(err.contains("without pose input"), "{err}");
    let err = Experiment::FancyPca
        .arms(&only_main)
        .err()
        .unwrap()
        .to_string();
    assert!(err.contains("without Fancy PCA"), "{err}");
    let with = Models {
        nopose: Some(&model),
        ..only_main
    };
    let names: Vec<String> = Experiment::Pose
        .arms(&with)
        .unwrap()
        .into_iter()
        .map(|a| a.name)
        .collect();
    assert_eq!(names, ["C-1, pose-aware", "C-1, no pose (WAG)"]);

    assert_eq!("fancy_pca".parse::<Experiment>(), Ok(Experiment::FancyPca));
    assert!("c2".parse::<Experiment>().unwrap_err().contains("c1, c3"));
    for bad in [
        Settings {
            particles: 0,
            ..Settings::default()
        },
        Settings {
            calibrated_sigma_scale: Some(-1.0),
            ..Settings::default()
        },
        Settings {
            tempering_ess: Some(2.0),
            ..Settings::default()
        },
    ] {
        assert!(bad.validate().is_err(), "{bad:?} was accepted");
    }
    assert!(Settings::default().validate().is_ok());
}
