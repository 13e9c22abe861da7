//! The trainer reads a VIGOR dataset through the loader: here one exported
//! from the synthetic city in VIGOR's exact layout (panoramas, 640-px
//! tiles, label files), so every example can be checked against truth.

use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use rewag_data::vigor::{Protocol, Vigor};
use rewag_net::NetConfig;
use rewag_train::config::{TrainConfig, VigorConfig};
use rewag_train::pairs::PairConfig;
use rewag_train::trainer::{train, Event};
use rewag_train::vigor::VigorExamples;
use rewag_world::export::{self, VigorOptions};
use rewag_world::{City, CityConfig, DriveConfig, Style};

#[test]
fn training_reads_a_vigor_dataset() {
    let city = City::new(CityConfig {
        seed: 14,
        style: Style::Grid,
        size: 1200.0,
        origin: None,
    })
    .unwrap();
    let drive = city
        .drive(DriveConfig {
            seed: 2,
            frames: 20,
            ..DriveConfig::default()
        })
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    export::vigor(
        &city,
        &drive,
        dir.path(),
        &VigorOptions {
            city_name: "Synth14".into(),
            panorama_size: (256, 128),
            tile_px: 160,
            ..VigorOptions::default()
        },
    )
    .unwrap();

    // Examples: cropped panoramas of the asked size, offsets as labelled
    // (positives within a quarter tile, semi-positives within half).
    let pairs = PairConfig {
        ground_size: [32, 16],
        fov_deg: 90.0,
        ..PairConfig::default()
    };
    let ex = VigorExamples::open(
        Vigor::new(dir.path(), false),
        Protocol::SameArea,
        &["Synth14"],
    )
    .unwrap();
    assert!(ex.samples.len() >= 10);
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    for _ in 0..5 {
        let e = ex.example(&pairs, &mut rng).unwrap();
        assert_eq!(e.ground.dimensions(), (32, 16));
        assert_eq!(e.positive.dimensions(), (160, 160));
        assert!(
            e.positive_offset.iter().all(|v| v.abs() <= 0.25 + 1e-6),
            "{:?}",
            e.positive_offset
        );
        assert!(
            e.semi_offset.iter().all(|v| v.abs() <= 0.5 + 1e-6),
            "{:?}",
            e.semi_offset
        );
        assert!(
            Some(&e.positive) != e.hard.as_ref(),
            "the hard negative is another tile"
        );
    }

    // A few steps of the real loop on it.
    let cfg = TrainConfig {
        net: NetConfig::tiny(),
        pairs,
        batch: 4,
        epoch_steps: 3,
        triplet_epochs: 1,
        trinomial_epochs: 1,
        validation_queries: 0,
        vigor: Some(VigorConfig {
            root: dir.path().to_path_buf(),
            corrected: false,
            cross_area: false,
            cities: vec!["Synth14".into()],
        }),
        out: dir.path().join("m.safetensors"),
        ..TrainConfig::default()
    };
    let mut losses = Vec::new();
    train(&cfg, false, |e| {
        if let Event::Step { loss, .. } = e {
            losses.push(loss)
        }
    })
    .unwrap();
    assert_eq!(losses.len(), 6);
    assert!(losses.iter().all(|l| l.is_finite() && *l > 0.0));
    assert!(cfg.out.exists());

    // A missing dataset is an error naming the path.
    let mut bad = cfg.clone();
    bad.vigor.as_mut().unwrap().root = dir.path().join("nowhere");
    let e = train(&bad, false, |_| {}).err().unwrap();
    assert!(e.to_string().contains("nowhere"), "{e}");
}
