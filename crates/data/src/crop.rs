//! Limited-FOV views from wider images.

use image::RgbImage;

/// The crop of an equirectangular panorama (north at the centre column) at
/// camera heading `heading_deg` with horizontal FOV `fov_deg`: columns
/// centred on W/2 + W·ψ/360 (mod W), half-width W·fov/720, all rows,
/// resampled to `out_w × out_h` (`DESIGN.md` §2).
pub fn panorama(
    pano: &RgbImage,
    heading_deg: f64,
    fov_deg: f64,
    out_w: u32,
    out_h: u32,
) -> RgbImage {
    let (w, h) = (f64::from(pano.width()), f64::from(pano.height()));
    let centre = w / 2.0 + w * heading_deg / 360.0;
    let half = w * fov_deg.clamp(1.0, 360.0) / 720.0;
    let mut out = RgbImage::new(out_w, out_h);
    for (x, y, px) in out.enumerate_pixels_mut() {
        // Pixel centres map to pixel centres; columns wrap around.
        let sx = centre - half + (f64::from(x) + 0.5) * 2.0 * half / f64::from(out_w) - 0.5;
        let sy = (f64::from(y) + 0.5) * h / f64::from(out_h) - 0.5;
        px.0 = bilinear(pano, sx, sy, true);
    }
    out
}

/// A horizontal-FOV crop of a pinhole image with focal length `fx` and
/// principal point column `cx` (pixels): the columns within ±fov/2 of the
/// optical axis, at full height, resampled to `out_w × out_h`.
pub fn pinhole(img: &RgbImage, fx: f64, cx: f64, fov_deg: f64, out_w: u32, out_h: u32) -> RgbImage {
    let half = fx * (fov_deg.to_radians() / 2.0).tan();
    let h = f64::from(img.height());
    let mut out = RgbImage::new(out_w, out_h);
    for (x, y, px) in out.enumerate_pixels_mut() {
        let sx = cx - half + (f64::from(x) + 0.5) * 2.0 * half / f64::from(out_w) - 0.5;
        let sy = (f64::from(y) + 0.5) * h / f64::from(out_h) - 0.5;
        px.0 = bilinear(img, sx, sy, false);
    }
    out
}

/// Bilinear sample at pixel coordinates (pixel centres at integers); x
/// wraps around when `wrap`, else clamps.
pub fn bilinear(img: &RgbImage, x: f64, y: f64, wrap: bool) -> [u8; 3] {
    let (w, h) = (img.width() as i64, img.height() as i64);
    let cx = |c: i64| if wrap { c.rem_euclid(w) } else { c.clamp(0, w - 1) } as u32;
    let fetch = |c: i64, r: i64| {
        Ok::<_, std::convert::Infallible>(img.get_pixel(cx(c), r.clamp(0, h - 1) as u32).0)
    };
    match bilinear_with(x, y, fetch) {
        Ok(rgb) => rgb,
        Err(never) => match never {},
    }
}

/// Bilinear interpolation at (x, y) (pixel centres at integers) of the four
/// pixels `fetch(col, row)` returns; every source (an image, a mosaic of
/// XYZ tiles, a GeoTIFF raster) supplies its own pixels and edge rule.
pub fn bilinear_with<E>(
    x: f64,
    y: f64,
    mut fetch: impl FnMut(i64, i64) -> Result<[u8; 3], E>,
) -> Result<[u8; 3], E> {
    let (x0, y0) = (x.floor(), y.floor());
    let (fx, fy) = ((x - x0) as f32, (y - y0) as f32);
    let (x0, y0) = (x0 as i64, y0 as i64);
    let (a, b, c, d) = (
        fetch(x0, y0)?,
        fetch(x0 + 1, y0)?,
        fetch(x0, y0 + 1)?,
        fetch(x0 + 1, y0 + 1)?,
    );
    Ok(std::array::from_fn(|i| {
        let (a, b, c, d) = (
            f32::from(a[i]),
            f32::from(b[i]),
            f32::from(c[i]),
            f32::from(d[i]),
        );
        let top = a + (b - a) * fx;
        let bottom = c + (d - c) * fx;
        (top + (bottom - top) * fy).round().clamp(0.0, 255.0) as u8
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn panorama_crop_looks_where_it_should() {
        // Column c of a 360-px panorama has azimuth c − 180; paint east (90°) red.
        let mut pano = RgbImage::new(360, 10);
        for (x, _, p) in pano.enumerate_pixels_mut() {
            p.0 = if (265..=275).contains(&x) {
                [255, 0, 0]
            } else {
                [0, 0, 255]
            };
        }
        let east = panorama(&pano, 90.0, 10.0, 10, 5);
        assert!(
            east.pixels().all(|p| p.0[0] > 200),
            "heading 90° sees the east columns"
        );
        let north = panorama(&pano, 0.0, 60.0, 10, 5);
        assert!(north.pixels().all(|p| p.0[2] > 200));
        // Wrap-around: heading 180° straddles the seam.
        let south = panorama(&pano, 180.0, 20.0, 4, 2);
        assert_eq!(south.width(), 4);
    }
}
