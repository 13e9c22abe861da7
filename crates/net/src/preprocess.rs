//! Images to network input.

use crate::config::{NetConfig, Normalization};
use burn::tensor::{Device, Tensor, TensorData};
use image::RgbImage;
use rayon::prelude::*;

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

/// The tile branch's input batch [B, 3, H, W] of `config.sat_size`: each
/// tile as it is, or its sector in front ([`sector`]) with
/// `config.tile_sector_deg` (resampled in parallel: a training step turns
/// a few hundred tiles).
pub fn tiles(tiles: &[&RgbImage], config: &NetConfig, device: &Device) -> Tensor<4> {
    let a = config.tile_sector_deg;
    if a <= 0.0 {
        return batch(tiles, config.sat_size, config.normalization, device);
    }
    let sectors: Vec<RgbImage> = tiles
        .par_iter()
        .map(|t| sector(t, a, config.sat_size))
        .collect();
    let refs: Vec<&RgbImage> = sectors.iter().collect();
    batch(&refs, config.sat_size, config.normalization, device)
}

/// The sector of a square tile in front of its centre, `half_angle_deg`
/// either side of straight up, out to the middle of its edges, as an
/// image of [height, width]: column c looks along the bearing
/// −A + 2A·(c + ½)/width from up (clockwise, so left to right as in a
/// ground view), row r at the distance 1 − (r + ½)/height of the half
/// side from the centre (far at the top, near at the bottom, as the
/// ground before a camera). Bilinear, edge pixels repeated.
pub fn sector(tile: &RgbImage, half_angle_deg: f64, [height, width]: [usize; 2]) -> RgbImage {
    let (tw, th) = (f64::from(tile.width()), f64::from(tile.height()));
    let a = half_angle_deg.to_radians();
    let directions: Vec<(f64, f64)> = (0..width)
        .map(|c| (-a + 2.0 * a * (c as f64 + 0.5) / width as f64).sin_cos())
        .collect();
    RgbImage::from_fn(width as u32, height as u32, |c, r| {
        let d = 1.0 - (f64::from(r) + 0.5) / height as f64;
        let (sin, cos) = directions[c as usize];
        // Pixel k of the tile covers [k, k + 1): its centre is at k + ½.
        let x = tw / 2.0 * (1.0 + d * sin) - 0.5;
        let y = th / 2.0 * (1.0 - d * cos) - 0.5;
        image::Rgb(bilinear(tile, x, y))
    })
}

/// A pinhole view of horizontal FOV `fov_deg` as the camera with the same
/// heading and focal length and a `canvas_deg` FOV would show it, at the
/// view's own size ([`crate::NetConfig::ground_canvas_deg`]). The two
/// images differ by the scale r = tan(fov/2) / tan(canvas/2) about their
/// centres: a narrower view (r < 1) is shrunk by r and centred, the
/// canvas around it filled with its mean colour (what per-image
/// normalization maps to 0); a wider one (r > 1) is cut to its central
/// 1/r and scaled up. Stretching every view to one size instead hands the
/// network a 60° view's street at 1.7 times the scale of a 90° one's.
pub fn canvas(view: &RgbImage, fov_deg: f64, canvas_deg: f64) -> RgbImage {
    use image::imageops::{crop_imm, replace, resize, FilterType};
    let (w, h) = view.dimensions();
    let half_tan = |deg: f64| (deg.clamp(1.0, 179.0).to_radians() / 2.0).tan();
    let r = half_tan(fov_deg) / half_tan(canvas_deg);
    let scaled = |side: u32, by: f64| ((f64::from(side) * by).round() as u32).clamp(1, side);
    if r > 1.0 {
        let (cw, ch) = (scaled(w, 1.0 / r), scaled(h, 1.0 / r));
        let centre = crop_imm(view, (w - cw) / 2, (h - ch) / 2, cw, ch).to_image();
        return resize(&centre, w, h, FilterType::Triangle);
    }
    let (cw, ch) = (scaled(w, r), scaled(h, r));
    if (cw, ch) == (w, h) {
        return view.clone();
    }
    let small = resize(view, cw, ch, FilterType::Triangle);
    let mut out = RgbImage::from_pixel(w, h, image::Rgb(mean_colour(&small)));
    replace(
        &mut out,
        &small,
        i64::from((w - cw) / 2),
        i64::from((h - ch) / 2),
    );
    out
}

/// An image's mean colour, each channel rounded: what per-image
/// normalization maps to 0, so a patch of it carries no signal.
pub fn mean_colour(img: &RgbImage) -> [u8; 3] {
    let n = f64::from(img.width()) * f64::from(img.height());
    let mut sum = [0.0f64; 3];
    for px in img.pixels() {
        for (s, &v) in sum.iter_mut().zip(&px.0) {
            *s += f64::from(v);
        }
    }
    sum.map(|s| (s / n.max(1.0)).round() as u8)
}

/// The view as `config`'s ground branch takes it: on its canvas
/// ([`canvas`]) when the model has one, else as it is.
pub fn ground_view(view: RgbImage, fov_deg: f64, config: &NetConfig) -> RgbImage {
    if config.ground_canvas_deg > 0.0 {
        canvas(&view, fov_deg, config.ground_canvas_deg)
    } else {
        view
    }
}

/// `view` through the tone curve v ↦ v^γ (v in [0, 1], each channel, to
/// the nearest level): [`crate::NetConfig::ground_gamma`].
pub fn tone(view: &RgbImage, gamma: f64) -> RgbImage {
    let levels: [u8; 256] = std::array::from_fn(|v| {
        ((v as f64 / 255.0).powf(gamma) * 255.0)
            .round()
            .clamp(0.0, 255.0) as u8
    });
    let mut out = view.clone();
    for px in out.pixels_mut() {
        for c in px.0.iter_mut() {
            *c = levels[usize::from(*c)];
        }
    }
    out
}

/// The central `fraction` × `fraction` of a view (each side rounded, at
/// least one pixel): the pinhole view of the same camera with its FOV's
/// half-tangent times `fraction` ([`crate::NetConfig::ground_crop`]).
pub fn central_crop(view: &RgbImage, fraction: f64) -> RgbImage {
    let (w, h) = view.dimensions();
    let side = |s: u32| ((f64::from(s) * fraction).round() as u32).clamp(1, s);
    let (cw, ch) = (side(w), side(h));
    image::imageops::crop_imm(view, (w - cw) / 2, (h - ch) / 2, cw, ch).to_image()
}

/// `img` at the fractional pixel (x, y), pixel centres at whole numbers.
fn bilinear(img: &RgbImage, x: f64, y: f64) -> [u8; 3] {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = (x - x0, y - y0);
    let at = |i: i64, j: i64| {
        img.get_pixel(i.clamp(0, w - 1) as u32, j.clamp(0, h - 1) as u32)
            .0
    };
    let (i, j) = (x0 as i64, y0 as i64);
    let (p00, p10, p01, p11) = (at(i, j), at(i + 1, j), at(i, j + 1), at(i + 1, j + 1));
    std::array::from_fn(|k| {
        let top = f64::from(p00[k]) * (1.0 - fx) + f64::from(p10[k]) * fx;
        let bottom = f64::from(p01[k]) * (1.0 - fx) + f64::from(p11[k]) * fx;
        (top * (1.0 - fy) + bottom * fy).round().clamp(0.0, 255.0) as u8
    })
}

#[cfg(test)]
mod tests {
    use super::{canvas, sector};
    use image::{Rgb, RgbImage};

    /// A 64 × 32 pinhole view of FOV `fov_deg` whose red and green are the
    /// tangents of each pixel's direction right of and below the axis.
    fn tangents(fov_deg: f64) -> RgbImage {
        let f = 32.0 / (fov_deg.to_radians() / 2.0).tan();
        let code = |t: f64| (128.0 + 100.0 * t).round().clamp(0.0, 255.0) as u8;
        RgbImage::from_fn(64, 32, |x, y| {
            let tx = (f64::from(x) + 0.5 - 32.0) / f;
            let ty = (f64::from(y) + 0.5 - 16.0) / f;
            Rgb([code(tx), code(ty), 60])
        })
    }

    /// Asserts that `a` and `b` code the same directions (red, green within 3)
    /// at each of `points`.
    fn looks_alike(a: &RgbImage, b: &RgbImage, points: &[(u32, u32)]) {
        for &(x, y) in points {
            let (pa, pb) = (a.get_pixel(x, y).0, b.get_pixel(x, y).0);
            for c in 0..2 {
                assert!(
                    (pa[c] as i32 - pb[c] as i32).abs() <= 3,
                    "({x}, {y}): {pa:?} vs {pb:?}"
                );
            }
        }
    }

    #[test]
    fn a_view_on_its_canvas_looks_where_the_canvas_camera_looks() {
        let wide = tangents(90.0);
        // A 60° view on a 90° canvas: its pixels look where the 90° view's
        // do, inside the central tan 30° / tan 45° of the image, and the
        // canvas around it is one flat colour.
        let narrow = canvas(&tangents(60.0), 60.0, 90.0);
        assert_eq!(narrow.dimensions(), (64, 32));
        looks_alike(&narrow, &wide, &[(32, 16), (16, 10), (45, 20), (22, 12)]);
        let margin = narrow.get_pixel(2, 2).0;
        assert_eq!(narrow.get_pixel(61, 29).0, margin);
        assert_eq!(narrow.get_pixel(2, 29).0, margin);
        assert_eq!(margin[2], 60, "the fill is the view's mean colour");
        // A 100° view is cut to 90°: the 90° view, everywhere but its rim.
        let cut = canvas(&tangents(100.0), 100.0, 90.0);
        looks_alike(&cut, &wide, &[(4, 4), (32, 16), (60, 28)]);
        // At the canvas's own FOV nothing changes.
        assert_eq!(canvas(&wide, 90.0, 90.0), wide);
    }

    /// A 64-px tile whose red is its column and green its row (×4).
    fn coordinates() -> RgbImage {
        RgbImage::from_fn(64, 64, |x, y| Rgb([(x * 4) as u8, (y * 4) as u8, 0]))
    }

    #[test]
    fn a_sector_looks_up_the_tile_from_its_centre() {
        let tile = coordinates();
        let s = sector(&tile, 90.0, [16, 33]);
        assert_eq!(s.dimensions(), (33, 16));
        let px = |c: u32, r: u32| s.get_pixel(c, r).0;
        // The middle column looks straight up: the tile's middle column
        // (x ≈ 31.5 → red ≈ 126), from near its top edge (far, row 0) to
        // near its centre (row 15).
        let [red, top, _] = px(16, 0);
        assert!((red as i32 - 126).abs() <= 2, "red {red}");
        assert!(top <= 8, "green {top}: the top row is the far edge");
        let [_, near, _] = px(16, 15);
        assert!(
            (near as i32 - 126).abs() <= 10,
            "green {near}: near the centre"
        );
        // At ±90° the sector looks along the middle row: left (x small)
        // in the first column, right (x large) in the last.
        let [left, g_left, _] = px(0, 0);
        let [right, g_right, _] = px(32, 0);
        assert!(left <= 12 && right >= 240, "left {left}, right {right}");
        assert!((g_left as i32 - 126).abs() <= 12 && (g_right as i32 - 126).abs() <= 12);
        // Narrower sectors see less of the sides.
        let narrow = sector(&tile, 30.0, [16, 33]);
        let [left30, ..] = narrow.get_pixel(0, 0).0;
        assert!(
            left30 > 60 && left30 < 126,
            "a 30° half-angle: red {left30}"
        );
    }
}
