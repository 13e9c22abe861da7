//! Test-time tone curve (`NetConfig::ground_gamma`): a toned model sees
//! each view through v ↦ v^γ, describes its tiles as a plain one, and
//! keeps the hash of a plain model when off.

use burn::tensor::Device;
use image::RgbImage;
use rewag_net::shortcut::FrameScorer;
use rewag_net::{preprocess, Model, NetConfig};
mod common;
use common::{small_config, textured};

fn model(gamma: f64) -> Model {
    let mut config = small_config();
    config.ground_gamma = gamma;
    Model::new(config, &Device::flex(), 5).unwrap()
}

#[test]
fn the_tone_curve_lifts_dark_levels_by_hand() {
    let view = RgbImage::from_fn(4, 1, |x, _| image::Rgb([[0, 64, 128, 255][x as usize]; 3]));
    let lifted = preprocess::tone(&view, 0.5);
    // √(64/255)·255 = 127.75, √(128/255)·255 = 180.67; 0 and 255 stay.
    let levels: Vec<u8> = lifted.pixels().map(|p| p.0[0]).collect();
    assert_eq!(levels, [0, 128, 181, 255]);
    // γ = 1 changes nothing; γ > 1 darkens.
    assert_eq!(preprocess::tone(&view, 1.0), view);
    assert_eq!(preprocess::tone(&view, 2.0).get_pixel(2, 0).0[0], 64);
}

#[test]
fn a_toned_model_scores_a_view_as_a_plain_one_scores_it_toned() {
    let (toned, plain) = (model(0.5), model(0.0));
    let tile = textured(64, 64, 4);
    let t = toned.tile_descriptors(&[&tile]);
    assert_eq!(t, plain.tile_descriptors(&[&tile]), "tiles change");
    // A dark view, as at dusk.
    let mut view = textured(128, 64, 3);
    for px in view.pixels_mut() {
        px.0 = px.0.map(|v| v / 4);
    }
    let score = |m: &Model, v: &RgbImage, u: [f32; 4]| {
        let s = FrameScorer::new(m.pose_basis(&m.view_frame(v, 90.0)));
        s.similarity(&s.tile(&t), u)
    };
    let by_hand = preprocess::tone(&view, 0.5);
    for (heading, dx, dy) in [(0.3f32, 0.2f32, -0.1f32), (-2.0, -0.4, 0.35)] {
        let u = plain.config.pose.encode(heading, dx, dy);
        let got = score(&toned, &view, u);
        assert_eq!(got, score(&plain, &by_hand, u), "at {u:?}");
        // The same weights on the view as it came score otherwise.
        let untoned = score(&plain, &view, u);
        assert!((got - untoned).abs() > 1e-4, "{got} against {untoned}");
    }
}

#[test]
fn the_tone_curve_is_how_weights_are_used() {
    let (toned, plain) = (model(0.5), model(0.0));
    assert_ne!(toned.hash(), plain.hash());
    assert_eq!(toned.config.as_trained(), plain.config);
    assert_eq!(plain.config.used_as(&toned.config), toned.config);
    // Off, it is not written, so files without it keep their hash.
    let json = serde_json::to_string(&plain.config).unwrap();
    assert!(!json.contains("ground_gamma"), "{json}");
    for bad in [-0.5, f64::NAN, 5.0] {
        let mut config = NetConfig::small();
        config.ground_gamma = bad;
        let err = config.validate().expect_err("refused");
        assert!(err.contains("ground_gamma"), "{err}");
    }
}
