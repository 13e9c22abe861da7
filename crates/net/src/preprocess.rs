//! Images to network input.

use crate::config::Normalization;
use burn::tensor::{Device, Tensor, TensorData};
use image::RgbImage;

/// CHW floats of an image resized (bilinear) to [height, width].
pub fn chw(img: &RgbImage, size: [usize; 2], norm: Normalization) -> Vec<f32> {
    let [h, w] = size;
    let resized;
    let img = if (img.height() as usize, img.width() as usize) == (h, w) {
        img
    } else {
        resized = image::imageops::resize(
            img,
            w as u32,
            h as u32,
            image::imageops::FilterType::Triangle,
        );
        &resized
    };
    let mut out = vec![0.0f32; 3 * h * w];
    for (i, px) in img.pixels().enumerate() {
        for c in 0..3 {
            let v = f32::from(px.0[c]);
            let (plane, value) = match norm {
                Normalization::ImageNet => {
                    const MEAN: [f32; 3] = [0.485, 0.456, 0.406];
                    const STD: [f32; 3] = [0.229, 0.224, 0.225];
                    (c, (v / 255.0 - MEAN[c]) / STD[c])
                }
                Normalization::VigorBgr => {
                    const MEAN_BGR: [f32; 3] = [103.939, 116.779, 123.68];
                    (2 - c, v - MEAN_BGR[2 - c])
                }
                Normalization::PerImage => (c, v / 255.0),
            };
            out[plane * h * w + i] = value;
        }
    }
    if norm == Normalization::PerImage {
        standardize_channels(&mut out, h * w);
    }
    out
}

/// `Normalization::PerImage`: each plane of `n` values of `chw` (in [0, 1])
/// minus its mean, over its deviation. The deviation has a floor of 2/255,
/// so that a flat channel (a black frame, a uniform sky) is centred, not
/// amplified noise.
fn standardize_channels(chw: &mut [f32], n: usize) {
    if n == 0 {
        return;
    }
    for plane in chw.chunks_mut(n) {
        let mean = plane.iter().map(|&v| f64::from(v)).sum::<f64>() / n as f64;
        let var = plane
            .iter()
            .map(|&v| (f64::from(v) - mean).powi(2))
            .sum::<f64>()
            / n as f64;
        let std = var.sqrt().max(2.0 / 255.0);
        for o in plane.iter_mut() {
            *o = ((f64::from(*o) - mean) / std) as f32;
        }
    }
}

/// A batch [B, 3, H, W] of images.
pub fn batch(
    images: &[&RgbImage],
    size: [usize; 2],
    norm: Normalization,
    device: &Device,
) -> Tensor<4> {
    let [h, w] = size;
    let data: Vec<f32> = images.iter().flat_map(|img| chw(img, size, norm)).collect();
    Tensor::from_data(TensorData::new(data, [images.len(), 3, h, w]), device)
}
