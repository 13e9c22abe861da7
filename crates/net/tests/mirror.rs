//! Test-time mirroring (`NetConfig::mirror`): a mirrored model scores a
//! view and a tile as it scores their mirror images at the mirrored pose,
//! and its descriptors are the plain model's beside its mirror image's.

use burn::tensor::Device;
use image::{imageops::flip_horizontal, RgbImage};
use rewag_net::shortcut::FrameScorer;
use rewag_net::Model;

mod common;
use common::{small_config, textured};

fn model(mirror: bool) -> Model {
    let mut config = small_config();
    config.mirror = mirror;
    Model::new(config, &Device::flex(), 11).unwrap()
}

/// The model's similarity of `view` to `tile` at pose u, through the shortcut.
fn score(model: &Model, view: &RgbImage, tile: &RgbImage, u: [f32; 4]) -> f32 {
    let scorer = FrameScorer::new(model.pose_basis(&model.view_frame(view, 90.0)));
    scorer.similarity(&scorer.tile(&model.tile_descriptors(&[tile])), u)
}

#[test]
fn mirror_images_at_the_mirrored_pose_score_alike() {
    let (mirrored, plain) = (model(true), model(false));
    // Images at the input sizes exactly, so no resampling comes between
    // the mirror image and the network.
    let [h, w] = mirrored.config.ground_size;
    let view = textured(w as u32, h as u32, 3);
    let tile = textured(64, 64, 4);
    for (heading, dx, dy) in [
        (0.3f32, 0.2f32, -0.1f32),
        (-2.0, -0.4, 0.35),
        (3.0, 0.0, 0.0),
    ] {
        let u = mirrored.config.pose.encode(heading, dx, dy);
        let mu = mirrored.config.mirror_pose(u);
        let s = score(&mirrored, &view, &tile, u);
        let s_mirror = score(
            &mirrored,
            &flip_horizontal(&view),
            &flip_horizontal(&tile),
            mu,
        );
        assert!(
            (s - s_mirror).abs() < 1e-5,
            "{s} against {s_mirror} at {u:?}"
        );
        // Without mirroring the same weights tell the two apart, so the
        // equality above is the mirroring's doing.
        let p = score(&plain, &view, &tile, u);
        let p_mirror = score(&plain, &flip_horizontal(&view), &flip_horizontal(&tile), mu);
        assert!(
            (p - p_mirror).abs() > 1e-4,
            "{p} against {p_mirror} at {u:?}"
        );
    }
}

#[test]
fn a_mirrored_tile_descriptor_is_the_plain_one_beside_its_mirror_images() {
    let (mirrored, plain) = (model(true), model(false));
    let tile = textured(64, 64, 9);
    let d = plain.config.descriptor_dim();
    assert_eq!(mirrored.config.descriptor_dim(), 2 * d);
    let both = mirrored.tile_descriptors(&[&tile]);
    let first = plain.tile_descriptors(&[&tile]);
    let second = plain.tile_descriptors(&[&flip_horizontal(&tile)]);
    let half = std::f32::consts::FRAC_1_SQRT_2;
    for (got, want) in both.iter().zip(first.iter().chain(&second)) {
        assert!(
            (got - want * half).abs() < 1e-6,
            "{got} against {}",
            want * half
        );
    }
    let norm: f32 = both.iter().map(|v| v * v).sum::<f32>().sqrt();
    assert!((norm - 1.0).abs() < 1e-5, "norm {norm}");
}
