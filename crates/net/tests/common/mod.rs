//! Helpers shared by the integration tests (each test uses some of them).
#![allow(dead_code)]

use burn::tensor::{Device, Tensor};

/// Seeded N(0, 1)-ish inputs (independent of the device's global RNG).
pub fn noise<const D: usize>(shape: [usize; D], seed: u64, device: &Device) -> Tensor<D> {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let n: usize = shape.iter().product();
    let v: Vec<f32> = (0..n)
        .map(|_| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            ((s >> 40) as f32 / (1u64 << 24) as f32 - 0.5) * 3.4
        })
        .collect();
    Tensor::from_data(burn::tensor::TensorData::new(v, shape), device)
}

/// The small network at 64 × 64 tiles and 32 × 64 views: what the tests
/// of how weights are used (mirror, central crop, tone curve) build on.
pub fn small_config() -> rewag_net::NetConfig {
    let mut config = rewag_net::NetConfig::small();
    config.sat_size = [64, 64];
    config.ground_size = [32, 64];
    config
}

/// Random pixels, so that an image, its mirror image and its centre differ.
pub fn textured(w: u32, h: u32, seed: u64) -> image::RgbImage {
    let mut s = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    image::RgbImage::from_fn(w, h, |_, _| {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        image::Rgb([(s >> 8) as u8, (s >> 24) as u8, (s >> 40) as u8])
    })
}

/// A tensor's values, row-major.
pub fn to_vec(t: Tensor<2>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .as_slice::<f32>()
        .unwrap()
        .to_vec()
}
