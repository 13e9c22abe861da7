//! Per-image normalization: what it removes (a global exposure, contrast or
//! colour change) and what it keeps (the scene).

use image::{Rgb, RgbImage};
use rewag_net::config::Normalization;
use rewag_net::preprocess::chw;

/// A scene with structure in every channel.
fn scene() -> RgbImage {
    RgbImage::from_fn(32, 16, |x, y| {
        Rgb([
            (40 + 5 * x + y) as u8,
            (60 + 3 * y + (x % 7) * 9) as u8,
            (90 + ((x * y) % 50)) as u8,
        ])
    })
}

/// `img` with each channel scaled and shifted: a darker, redder light.
fn relit(img: &RgbImage, gain: [f32; 3], offset: [f32; 3]) -> RgbImage {
    let mut out = img.clone();
    for px in out.pixels_mut() {
        for c in 0..3 {
            px.0[c] = (f32::from(px.0[c]) * gain[c] + offset[c]).round() as u8;
        }
    }
    out
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

#[test]
fn per_image_input_is_centred_and_unit_per_channel() {
    let v = chw(&scene(), [16, 32], Normalization::PerImage);
    for plane in v.chunks(16 * 32) {
        let mean = plane.iter().sum::<f32>() / plane.len() as f32;
        let var = plane.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / plane.len() as f32;
        assert!(mean.abs() < 1e-5, "channel mean {mean}");
        assert!((var - 1.0).abs() < 1e-4, "channel variance {var}");
    }
}

#[test]
fn per_image_input_ignores_a_change_of_light_that_image_net_does_not() {
    let a = scene();
    // Dusk-like: half as bright, red kept, blue cut, a little lift.
    let b = relit(&a, [0.9, 0.5, 0.4], [10.0, 5.0, 0.0]);
    let per = max_diff(
        &chw(&a, [16, 32], Normalization::PerImage),
        &chw(&b, [16, 32], Normalization::PerImage),
    );
    let imagenet = max_diff(
        &chw(&a, [16, 32], Normalization::ImageNet),
        &chw(&b, [16, 32], Normalization::ImageNet),
    );
    // Only the rounding of the relit pixels to bytes is left.
    assert!(per < 0.1, "per-image input moved by {per}");
    assert!(imagenet > 1.0, "ImageNet input moved by only {imagenet}");
}

#[test]
fn per_image_input_keeps_the_scene() {
    let a = scene();
    let mut b = scene();
    for x in 0..16 {
        b.put_pixel(x, 8, Rgb([250, 10, 10]));
    }
    let d = max_diff(
        &chw(&a, [16, 32], Normalization::PerImage),
        &chw(&b, [16, 32], Normalization::PerImage),
    );
    assert!(d > 1.0, "a changed row moved the input by only {d}");
}

#[test]
fn a_flat_image_is_centred_not_amplified() {
    let flat = RgbImage::from_pixel(8, 8, Rgb([30, 30, 30]));
    let v = chw(&flat, [8, 8], Normalization::PerImage);
    assert!(v.iter().all(|x| x.is_finite() && x.abs() < 1e-6), "{v:?}");
    let empty = RgbImage::new(0, 0);
    assert!(chw(&empty, [0, 0], Normalization::PerImage).is_empty());
}
