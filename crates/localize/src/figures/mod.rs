//! The figures of a run as PNG rasters, each readable on its own (axis
//! titles, legends, scale bar, north arrow; text in a real font, see
//! [`text`]):
//! - [`map::track`]: the true and estimated tracks with the spread, over
//!   the satellite map;
//! - [`map::particles`]: the particle cloud at one frame;
//! - [`map::similarity`]: one frame's similarity over the search area;
//! - [`plot::error_plot`]: error and particle RMSE against frame;
//! - [`retrieval::panel`]: a query view beside its best tiles and its true
//!   tile.
//!
//! Plain pixels: a canvas, lines, discs and filled boxes, alpha-blended.

pub mod map;
pub mod plot;
pub mod retrieval;
pub mod text;

pub use map::{particles, similarity, track};
pub use plot::{error_plot, line_plot, Plot, Series, YScale};

use image::{imageops, Rgb, RgbImage};
use rewag_geo::Enu;

pub const TRUTH: Rgb<u8> = Rgb([40, 220, 60]);
pub const ESTIMATE: Rgb<u8> = Rgb([235, 40, 40]);
pub const SPREAD: Rgb<u8> = Rgb([255, 200, 0]);
pub const PARTICLE: Rgb<u8> = Rgb([0, 200, 255]);
pub const WHITE: Rgb<u8> = Rgb([255, 255, 255]);
pub const BLACK: Rgb<u8> = Rgb([0, 0, 0]);

/// A north-up raster over an ENU rectangle.
pub struct Canvas {
    pub image: RgbImage,
    min: Enu,
    max: Enu,
}

impl Canvas {
    /// The part `view` (west–south, east–north corners) of `map`, which
    /// covers `bounds`, resampled so that its longer side is `longest`
    /// pixels and dimmed so that the drawing stands out. `view` is clipped
    /// to `bounds`.
    pub fn over_map(map: &RgbImage, bounds: (Enu, Enu), view: (Enu, Enu), longest: u32) -> Self {
        let (lo, hi) = bounds;
        let min = Enu::new(view.0.x.max(lo.x), view.0.y.max(lo.y));
        let max = Enu::new(view.1.x.min(hi.x), view.1.y.min(hi.y));
        let (mw, mh) = (f64::from(map.width()), f64::from(map.height()));
        let col = |x: f64| ((x - lo.x) / (hi.x - lo.x) * mw).clamp(0.0, mw);
        let row = |y: f64| ((hi.y - y) / (hi.y - lo.y) * mh).clamp(0.0, mh);
        // The crop's size is rounded from the view's, not from its snapped
        // edges, so that a square view gives a square figure.
        let cw = (col(max.x) - col(min.x)).round().clamp(1.0, mw);
        let ch = (row(min.y) - row(max.y)).round().clamp(1.0, mh);
        let x0 = col(min.x).floor().min(mw - cw);
        let y0 = row(max.y).floor().min(mh - ch);
        let (x1, y1) = (x0 + cw, y0 + ch);
        let (cw, ch) = (cw as u32, ch as u32);
        let crop = imageops::crop_imm(map, x0 as u32, y0 as u32, cw, ch).to_image();
        let s = f64::from(longest) / f64::from(cw.max(ch));
        let (w, h) = (
            ((f64::from(cw) * s).round() as u32).max(1),
            ((f64::from(ch) * s).round() as u32).max(1),
        );
        let image = imageops::resize(&crop, w, h, imageops::FilterType::Triangle);
        // Softened, dimmed and cut to 32 levels a channel: the drawing
        // stands out, and the PNG stays a few hundred kilobytes (the
        // texture of a satellite map does not compress).
        let mut image = imageops::blur(&image, 1.4);
        for p in image.pixels_mut() {
            for c in &mut p.0 {
                *c = ((f32::from(*c) * 0.6) as u8 & !7) | 4;
            }
        }
        // The pixel rectangle taken, back in metres.
        let x = |c: f64| lo.x + c / mw * (hi.x - lo.x);
        let y = |r: f64| hi.y - r / mh * (hi.y - lo.y);
        Self {
            image,
            min: Enu::new(x(x0), y(y1)),
            max: Enu::new(x(x1), y(y0)),
        }
    }

    pub fn pixel(&self, p: Enu) -> (f64, f64) {
        let (w, h) = (
            f64::from(self.image.width()),
            f64::from(self.image.height()),
        );
        (
            (p.x - self.min.x) / (self.max.x - self.min.x) * w,
            (self.max.y - p.y) / (self.max.y - self.min.y) * h,
        )
    }

    pub fn metres_per_pixel(&self) -> f64 {
        (self.max.x - self.min.x) / f64::from(self.image.width())
    }

    pub fn dot(&mut self, p: Enu, radius: f64, colour: Rgb<u8>) {
        let (x, y) = self.pixel(p);
        disc(&mut self.image, (x, y), radius + 1.5, BLACK, 1.0);
        disc(&mut self.image, (x, y), radius, colour, 1.0);
    }

    /// A line through `points`, outlined in black so it reads on any map.
    pub fn polyline(&mut self, points: &[Enu], colour: Rgb<u8>) {
        let px: Vec<(f64, f64)> = points.iter().map(|&p| self.pixel(p)).collect();
        for w in px.windows(2) {
            line(&mut self.image, w[0], w[1], 2.5, BLACK, 0.6);
        }
        for w in px.windows(2) {
            line(&mut self.image, w[0], w[1], 1.5, colour, 1.0);
        }
    }

    /// A circle of `radius` metres.
    pub fn circle(&mut self, centre: Enu, radius: f64, colour: Rgb<u8>) {
        let (x, y) = self.pixel(centre);
        let r = radius / self.metres_per_pixel();
        ring(&mut self.image, (x, y), r, 0.8, colour);
    }
}

/// A figure as PNG bytes, compressed hard (a map figure halves against the
/// default level; figures are written once and read many times).
pub fn png(img: &RgbImage) -> Result<Vec<u8>, image::ImageError> {
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    let mut out = Vec::new();
    img.write_with_encoder(PngEncoder::new_with_quality(
        &mut out,
        CompressionType::Best,
        FilterType::Adaptive,
    ))?;
    Ok(out)
}

/// Blends `c` into the pixel at (x, y) with opacity `alpha` (0…1); outside
/// the image, nothing.
fn blend(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>, alpha: f32) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        let p = img.get_pixel_mut(x as u32, y as u32);
        let a = alpha.clamp(0.0, 1.0);
        for (v, &t) in p.0.iter_mut().zip(&c.0) {
            *v = (f32::from(*v) * (1.0 - a) + f32::from(t) * a).round() as u8;
        }
    }
}

fn disc(img: &mut RgbImage, (x, y): (f64, f64), r: f64, c: Rgb<u8>, alpha: f32) {
    let ri = r.ceil() as i64;
    for dy in -ri..=ri {
        for dx in -ri..=ri {
            if ((dx * dx + dy * dy) as f64) <= r * r + 0.25 {
                blend(img, x as i64 + dx, y as i64 + dy, c, alpha);
            }
        }
    }
}

/// A filled axis-aligned box from its top-left corner and size.
fn fill_rect(img: &mut RgbImage, (x, y): (f64, f64), (w, h): (f64, f64), c: Rgb<u8>, alpha: f32) {
    for py in y.round() as i64..(y + h).round() as i64 {
        for px in x.round() as i64..(x + w).round() as i64 {
            blend(img, px, py, c, alpha);
        }
    }
}

fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), half_width: f64, c: Rgb<u8>, alpha: f32) {
    let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
    if !len.is_finite() {
        return;
    }
    // Each pixel once, so that a translucent line is evenly translucent.
    let (x0, x1) = (
        a.0.min(b.0) - half_width - 1.0,
        a.0.max(b.0) + half_width + 1.0,
    );
    let (y0, y1) = (
        a.1.min(b.1) - half_width - 1.0,
        a.1.max(b.1) + half_width + 1.0,
    );
    let (w, h) = (f64::from(img.width()), f64::from(img.height()));
    if x1 < 0.0 || y1 < 0.0 || x0 > w || y0 > h {
        return;
    }
    let d = (b.0 - a.0, b.1 - a.1);
    let l2 = (d.0 * d.0 + d.1 * d.1).max(1e-12);
    for py in y0.max(0.0) as i64..=y1.min(h) as i64 {
        for px in x0.max(0.0) as i64..=x1.min(w) as i64 {
            let (qx, qy) = (px as f64 - a.0, py as f64 - a.1);
            let t = ((qx * d.0 + qy * d.1) / l2).clamp(0.0, 1.0);
            let (ex, ey) = (qx - t * d.0, qy - t * d.1);
            if ex * ex + ey * ey <= half_width * half_width + 0.25 {
                blend(img, px, py, c, alpha);
            }
        }
    }
}

/// The outline of a square of half-side `h` pixels around (x, y).
fn square(img: &mut RgbImage, (x, y): (f64, f64), h: f64, c: Rgb<u8>) {
    let corners = [
        (x - h, y - h),
        (x + h, y - h),
        (x + h, y + h),
        (x - h, y + h),
    ];
    for k in 0..4 {
        line(img, corners[k], corners[(k + 1) % 4], 1.5, c, 1.0);
    }
}

/// A circle of `r` pixels around (x, y).
fn ring(img: &mut RgbImage, (x, y): (f64, f64), r: f64, half_width: f64, c: Rgb<u8>) {
    let n = (r * 0.8).clamp(16.0, 720.0) as usize;
    let at = |k: usize| {
        let a = k as f64 / n as f64 * std::f64::consts::TAU;
        (x + r * a.cos(), y + r * a.sin())
    };
    for k in 0..n {
        line(img, at(k), at(k + 1), half_width, c, 1.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_view_of_the_map_keeps_its_metres_per_pixel_and_corners() {
        // A 300 × 300 px map of 3 km: 10 m per pixel; the view's middle
        // kilometre at 600 px is 1.667 m per pixel.
        let map = RgbImage::from_pixel(300, 300, Rgb([100, 100, 100]));
        let bounds = (Enu::new(0.0, 0.0), Enu::new(3000.0, 3000.0));
        let c = Canvas::over_map(
            &map,
            bounds,
            (Enu::new(1000.0, 1000.0), Enu::new(2000.0, 2000.0)),
            600,
        );
        assert_eq!(c.image.dimensions(), (600, 600));
        assert!((c.metres_per_pixel() - 1000.0 / 600.0).abs() < 1e-9);
        let (x, y) = c.pixel(Enu::new(1000.0, 2000.0));
        assert!(x.abs() < 1e-9 && y.abs() < 1e-9, "{x} {y}");
        let (x, y) = c.pixel(Enu::new(1500.0, 1250.0));
        assert!((x - 300.0).abs() < 1e-9 && (y - 450.0).abs() < 1e-9);
        // Dimmed to 60% (and cut to 32 levels).
        assert_eq!(c.image.get_pixel(10, 10).0, [60, 60, 60]);
        // A view reaching past the map is clipped to it.
        let c = Canvas::over_map(
            &map,
            bounds,
            (Enu::new(-500.0, 2500.0), Enu::new(500.0, 3500.0)),
            100,
        );
        assert_eq!(c.image.dimensions(), (100, 100));
        assert!((c.metres_per_pixel() - 5.0).abs() < 1e-9);
    }

    #[test]
    fn translucent_lines_blend_each_pixel_once() {
        let mut img = RgbImage::from_pixel(20, 20, Rgb([0, 0, 0]));
        line(&mut img, (2.0, 10.0), (18.0, 10.0), 2.0, WHITE, 0.5);
        assert_eq!(img.get_pixel(10, 10).0, [128, 128, 128]);
        assert_eq!(img.get_pixel(10, 2).0, [0, 0, 0]);
    }
}
