//! Test-time central crop (`NetConfig::ground_crop`): a cropping model
//! describes a view by the sum of the head's outputs on the view and on its
//! central part, cut from the view as given, before normalization.

use burn::tensor::Device;
use image::RgbImage;
use rewag_net::shortcut::FrameScorer;
use rewag_net::{preprocess, Model, NetConfig};
mod common;
use common::{small_config, textured, to_vec};

fn model(crop: f64) -> Model {
    let mut config = small_config();
    config.ground_crop = crop;
    Model::new(config, &Device::flex(), 5).unwrap()
}

#[test]
fn a_central_crop_is_the_middle_of_the_view() {
    let view = textured(64, 32, 1);
    let crop = preprocess::central_crop(&view, 0.5);
    assert_eq!(crop.dimensions(), (32, 16));
    for (x, y, px) in crop.enumerate_pixels() {
        assert_eq!(px, view.get_pixel(x + 16, y + 8), "at ({x}, {y})");
    }
    // Never empty, however small the fraction or the view.
    assert_eq!(
        preprocess::central_crop(&textured(3, 2, 2), 0.01).dimensions(),
        (1, 1)
    );
}

#[test]
fn a_cropping_model_sums_the_views_and_its_centres_descriptors() {
    let (cropping, plain) = (model(0.6), model(0.0));
    // A view larger than the input, so the crop is cut before resizing.
    let view = textured(128, 64, 3);
    let tile = textured(64, 64, 4);
    let t = cropping.tile_descriptors(&[&tile]);
    // Tiles are described as without the crop.
    assert_eq!(t, plain.tile_descriptors(&[&tile]));
    let c = &plain.config;
    let head_out = |image: &RgbImage, u: [f32; 4]| {
        let frame = plain.view_frame(image, 90.0);
        let poses = plain.pose_tensor(&[u]);
        to_vec(
            plain
                .net
                .ground_head
                .descriptors_shared(frame.features[0].clone(), None, poses),
        )
    };
    let frame = cropping.view_frame(&view, 90.0);
    assert_eq!((frame.features.len(), frame.mirrored.len()), (2, 0));
    let scorer = FrameScorer::new(cropping.pose_basis(&frame));
    let centre = preprocess::central_crop(&view, 0.6);
    for (heading, dx, dy) in [(0.3f32, 0.2f32, -0.1f32), (-2.0, -0.4, 0.35)] {
        let u = c.pose.encode(heading, dx, dy);
        let sum: Vec<f32> = head_out(&view, u)
            .iter()
            .zip(head_out(&centre, u))
            .map(|(a, b)| a + b)
            .collect();
        let norm = sum.iter().map(|v| v * v).sum::<f32>().sqrt();
        let want: f32 = sum.iter().zip(&t).map(|(a, b)| a * b / norm).sum();
        let got = scorer.similarity(&scorer.tile(&t), u);
        assert!((got - want).abs() < 1e-5, "{got} against {want} at {u:?}");
        // The same weights without the crop score otherwise, so the
        // equality above is the crop's doing.
        let alone = FrameScorer::new(plain.pose_basis(&plain.view_frame(&view, 90.0)));
        let without = alone.similarity(&alone.tile(&t), u);
        assert!((got - without).abs() > 1e-4, "{got} against {without}");
    }
}

/// A model told the FOV gives a view's centre the centre's own, narrower
/// FOV: 2·atan(r·tan(FOV/2)).
#[test]
fn a_crop_is_told_its_own_narrower_fov() {
    let mut config = model(0.6).config;
    config.fov_input = true;
    let told = rewag_net::Model::new(config, &burn::tensor::Device::flex(), 3).unwrap();
    let frame = told.view_frame(&textured(128, 64, 3), 90.0);
    let centre = 2.0 * 0.6f64.atan().to_degrees(); // 61.9°
    let want = [told.config.fov_code(90.0), told.config.fov_code(centre)];
    assert_eq!(frame.fov_codes, want);
    assert_eq!(want[0], Some(0.0));
    assert!((want[1].unwrap() + 0.936).abs() < 1e-3, "{want:?}");
}

#[test]
fn a_crop_outside_zero_to_one_is_refused() {
    for crop in [1.0, 1.5, -0.2, f64::NAN] {
        let mut config = NetConfig::small();
        config.ground_crop = crop;
        let err = config.validate().expect_err("refused");
        assert!(err.contains("ground_crop"), "{err}");
    }
    let mut config = NetConfig::small();
    config.ground_crop = 0.8;
    config.ground_canvas_deg = 90.0;
    assert!(config.validate().unwrap_err().contains("canvas"));
}
