//! Ensembles (`Model::ensemble`): a model of several networks of one
//! architecture scores with their mean cosine, each member exact through
//! the shortcut in its own part of the tile descriptor, and its file keeps
//! every member.

use burn::tensor::Device;
use image::RgbImage;
use rewag_net::shortcut::FrameScorer;
use rewag_net::weights::NamedTensors;
use rewag_net::{Model, ModelError};

mod common;
use common::{small_config, textured};

/// A mirrored small model (so each member's part is itself two halves).
fn model(seed: u64) -> Model {
    let mut config = small_config();
    config.mirror = true;
    Model::new(config, &Device::flex(), seed).unwrap()
}

/// The model's score of `view` against `tile` at pose u, as a run scores.
fn score(model: &Model, view: &RgbImage, tile: &RgbImage, u: [f32; 4]) -> f32 {
    let scorer = model.frame_scorer(view, 90.0);
    scorer.similarity(&scorer.tile(&model.tile_descriptors(&[tile])), u)
}

fn poses(m: &Model) -> Vec<[f32; 4]> {
    [
        (0.3f32, 0.2f32, -0.1f32),
        (-2.0, -0.4, 0.35),
        (3.0, 0.0, 0.0),
    ]
    .iter()
    .map(|&(h, dx, dy)| m.config.pose.encode(h, dx, dy))
    .collect()
}

#[test]
fn an_ensemble_scores_the_mean_of_its_members() {
    let (a, b) = (model(11), model(12));
    let pair = Model::ensemble(vec![a.clone(), b.clone()]).unwrap();
    let view = textured(64, 32, 3);
    let tiles = [textured(64, 64, 4), textured(64, 64, 5)];
    for tile in &tiles {
        for u in poses(&pair) {
            let (sa, sb) = (score(&a, &view, tile, u), score(&b, &view, tile, u));
            let s = score(&pair, &view, tile, u);
            let mean = (sa + sb) / 2.0;
            assert!((s - mean).abs() < 1e-5, "{s} against ({sa} + {sb}) / 2");
            // The members disagree, so the mean is not either member's.
            assert!((sa - sb).abs() > 1e-3, "{sa} and {sb}");
        }
    }
    // A model's one-network scorer is the same as its ensemble-of-one's.
    let u = poses(&a)[0];
    let one = FrameScorer::new(a.pose_basis(&a.view_frame(&view, 90.0)));
    let s = one.similarity(&one.tile(&a.tile_descriptors(&[&tiles[0]])), u);
    assert_eq!(s, score(&a, &view, &tiles[0], u));
}

#[test]
fn an_ensemble_row_is_its_members_rows_end_to_end_and_of_unit_length() {
    let (a, b) = (model(11), model(12));
    let pair = Model::ensemble(vec![a.clone(), b.clone()]).unwrap();
    let tiles = [textured(64, 64, 7), textured(64, 64, 8)];
    let refs: Vec<&RgbImage> = tiles.iter().collect();
    let d = a.descriptor_len();
    assert_eq!(pair.descriptor_len(), 2 * d);
    let rows = pair.tile_descriptors(&refs);
    assert_eq!(rows.len(), 2 * 2 * d);
    let (ra, rb) = (a.tile_descriptors(&refs), b.tile_descriptors(&refs));
    let half = std::f32::consts::FRAC_1_SQRT_2;
    for t in 0..2 {
        let row = &rows[t * 2 * d..(t + 1) * 2 * d];
        let want = ra[t * d..(t + 1) * d].iter().chain(&rb[t * d..(t + 1) * d]);
        for (got, want) in row.iter().zip(want) {
            assert!(
                (got - want * half).abs() < 1e-6,
                "{got} against {want} / √2"
            );
        }
        let norm = row.iter().map(|v| v * v).sum::<f32>().sqrt();
        assert!((norm - 1.0).abs() < 1e-5, "row {t}: norm {norm}");
    }
}

#[test]
fn an_ensemble_file_keeps_every_member_and_its_sigma() {
    let dir = tempfile::tempdir().unwrap();
    let mut pair = Model::ensemble(vec![model(11), model(12), model(13)]).unwrap();
    assert_eq!(pair.ensemble.len(), 2);
    pair.similarity_sigma = Some(0.087);
    let path = dir.path().join("ensemble.safetensors");
    pair.save(&path).unwrap();
    let back = Model::load(&path, Some(&pair.config), &Device::flex()).unwrap();
    assert_eq!(back.ensemble.len(), 2);
    assert_eq!(back.hash(), pair.hash());
    assert_eq!(back.similarity_sigma, Some(0.087));
    let (view, tile) = (textured(64, 32, 3), textured(64, 64, 4));
    for u in poses(&pair) {
        assert_eq!(score(&back, &view, &tile, u), score(&pair, &view, &tile, u));
    }
    // The members' weights are in the hash: another third member, another model.
    let other = Model::ensemble(vec![model(11), model(12), model(14)]).unwrap();
    assert_ne!(other.hash(), pair.hash());
    // A one-network model's hash is as it was before ensembles existed.
    let single = model(11);
    assert_eq!(
        single.hash(),
        single
            .tensors()
            .content_hash(&serde_json::to_string(&single.config).unwrap())
    );
    assert!(single
        .tensors()
        .tensors
        .keys()
        .all(|k| !k.starts_with("member")));
}

#[test]
fn members_that_cannot_be_averaged_are_refused() {
    let mut plain = small_config();
    plain.mirror = false;
    let other = Model::new(plain, &Device::flex(), 12).unwrap();
    let err = Model::ensemble(vec![model(11), other]).unwrap_err();
    assert!(
        matches!(&err, ModelError::Ensemble { why } if why.contains("model 2 has another architecture")),
        "{err}"
    );
    let err = Model::ensemble(vec![model(11)]).unwrap_err();
    assert!(
        err.to_string()
            .contains("1 networks; an ensemble has 2 to 4"),
        "{err}"
    );
    let five = (0..5).map(|s| model(20 + s)).collect();
    assert!(Model::ensemble(five).is_err());
    let mut far = model(12);
    far.tiling = Some(rewag_geo::Tiling::new(120.0, 60.0).unwrap());
    let err = Model::ensemble(vec![model(11), far]).unwrap_err();
    assert!(err.to_string().contains("other tiles"), "{err}");
}

#[test]
fn a_file_whose_member_count_is_wrong_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("pair.safetensors");
    Model::ensemble(vec![model(11), model(12)])
        .unwrap()
        .save(&path)
        .unwrap();
    let mut t = NamedTensors::read(&path).unwrap();
    for (value, why) in [("0", "count of 1 to 4"), ("two", "count of 1 to 4")] {
        t.metadata.insert("rewag.members".into(), value.into());
        t.write(&path).unwrap();
        let err = Model::load(&path, None, &Device::flex()).unwrap_err();
        assert!(err.to_string().contains(why), "{value}: {err}");
    }
    // Three members claimed, two stored: the missing weights are named.
    t.metadata.insert("rewag.members".into(), "3".into());
    t.write(&path).unwrap();
    let err = Model::load(&path, None, &Device::flex()).unwrap_err();
    assert!(err.to_string().contains("member3."), "{err}");
}
