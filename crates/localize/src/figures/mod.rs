//! The paper's figures as PNG rasters: the true and estimated tracks with
//! the spread over the satellite map, the particle cloud at a step, and
//! error / particle RMSE against step. Plain pixels and a 3×5 digit font:
//! no plotting dependency for three kinds of picture.

use image::{Rgb, RgbImage};
use rewag_geo::Enu;

pub const TRUTH: Rgb<u8> = Rgb([40, 220, 60]);
pub const ESTIMATE: Rgb<u8> = Rgb([235, 40, 40]);
pub const SPREAD: Rgb<u8> = Rgb([255, 200, 0]);
pub const PARTICLE: Rgb<u8> = Rgb([0, 200, 255]);

/// A north-up raster over an ENU rectangle.
pub struct Canvas {
    pub image: RgbImage,
    min: Enu,
    max: Enu,
}

impl Canvas {
    /// `map` covers `min..max` (west–south to east–north); it is dimmed so
    /// that the drawing stands out.
    pub fn over_map(map: &RgbImage, min: Enu, max: Enu) -> Self {
        let mut image = map.clone();
        for p in image.pixels_mut() {
            for c in &mut p.0 {
                *c = (f32::from(*c) * 0.6) as u8;
            }
        }
        Self { image, min, max }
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

    fn metres_per_pixel(&self) -> f64 {
        (self.max.x - self.min.x) / f64::from(self.image.width())
    }

    pub fn dot(&mut self, p: Enu, radius: f64, colour: Rgb<u8>) {
        let (x, y) = self.pixel(p);
        disc(&mut self.image, x, y, radius, colour);
    }

    pub fn polyline(&mut self, points: &[Enu], colour: Rgb<u8>) {
        for w in points.windows(2) {
            let (a, b) = (self.pixel(w[0]), self.pixel(w[1]));
            line(&mut self.image, a, b, 1.5, colour);
        }
    }

    /// A circle of `radius` metres.
    pub fn circle(&mut self, centre: Enu, radius: f64, colour: Rgb<u8>) {
        let (x, y) = self.pixel(centre);
        let r = radius / self.metres_per_pixel();
        let n = (r * 0.8).clamp(16.0, 720.0) as usize;
        let at = |k: usize| {
            let a = k as f64 / n as f64 * std::f64::consts::TAU;
            (x + r * a.cos(), y + r * a.sin())
        };
        for k in 0..n {
            line(&mut self.image, at(k), at(k + 1), 0.8, colour);
        }
    }
}

fn put(img: &mut RgbImage, x: i64, y: i64, c: Rgb<u8>) {
    if x >= 0 && y >= 0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, c);
    }
}

fn disc(img: &mut RgbImage, x: f64, y: f64, r: f64, c: Rgb<u8>) {
    let ri = r.ceil() as i64;
    for dy in -ri..=ri {
        for dx in -ri..=ri {
            if ((dx * dx + dy * dy) as f64) <= r * r + 0.25 {
                put(img, x as i64 + dx, y as i64 + dy, c);
            }
        }
    }
}

fn line(img: &mut RgbImage, a: (f64, f64), b: (f64, f64), half_width: f64, c: Rgb<u8>) {
    let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
    if !len.is_finite() {
        return;
    }
    let n = (len.ceil() as usize).clamp(1, 100_000);
    for k in 0..=n {
        let t = k as f64 / n as f64;
        disc(
            img,
            a.0 + (b.0 - a.0) * t,
            a.1 + (b.1 - a.1) * t,
            half_width,
            c,
        );
    }
}

/// The paper's track figure: truth (green), estimate (red) and the spread
/// as circles (yellow) every `every` steps.
pub fn track(
    map: &RgbImage,
    bounds: (Enu, Enu),
    truth: &[Enu],
    estimates: &[Enu],
    spreads: &[f64],
    every: usize,
) -> RgbImage {
    let mut c = Canvas::over_map(map, bounds.0, bounds.1);
    for (k, (&e, &s)) in estimates.iter().zip(spreads).enumerate() {
        if k % every.max(1) == 0 || k + 1 == estimates.len() {
            c.circle(e, s, SPREAD);
        }
    }
    c.polyline(truth, TRUTH);
    c.polyline(estimates, ESTIMATE);
    if let Some(&t) = truth.last() {
        c.dot(t, 4.0, TRUTH);
    }
    if let Some(&e) = estimates.last() {
        c.dot(e, 4.0, ESTIMATE);
    }
    c.image
}

/// The particle cloud (cyan) with the truth (green) and estimate (red).
pub fn particles(
    map: &RgbImage,
    bounds: (Enu, Enu),
    positions: impl Iterator<Item = Enu>,
    truth: Option<Enu>,
    estimate: Enu,
) -> RgbImage {
    let mut c = Canvas::over_map(map, bounds.0, bounds.1);
    for p in positions {
        let (x, y) = c.pixel(p);
        put(&mut c.image, x as i64, y as i64, PARTICLE);
    }
    if let Some(t) = truth {
        c.dot(t, 4.0, TRUTH);
    }
    c.dot(estimate, 3.0, ESTIMATE);
    c.image
}

const DIGITS: [[u8; 5]; 10] = [
    [0b111, 0b101, 0b101, 0b101, 0b111],
    [0b010, 0b110, 0b010, 0b010, 0b111],
    [0b111, 0b001, 0b111, 0b100, 0b111],
    [0b111, 0b001, 0b111, 0b001, 0b111],
    [0b101, 0b101, 0b111, 0b001, 0b001],
    [0b111, 0b100, 0b111, 0b001, 0b111],
    [0b111, 0b100, 0b111, 0b101, 0b111],
    [0b111, 0b001, 0b010, 0b010, 0b010],
    [0b111, 0b101, 0b111, 0b101, 0b111],
    [0b111, 0b101, 0b111, 0b001, 0b111],
];

/// Writes a non-negative integer with its right edge at `x`.
fn number(img: &mut RgbImage, value: u64, x: i64, y: i64, c: Rgb<u8>) {
    let text = value.to_string();
    let scale = 2;
    let w = text.len() as i64 * 4 * scale;
    for (k, ch) in text.bytes().enumerate() {
        let d = DIGITS[(ch - b'0') as usize];
        for (row, bits) in d.iter().enumerate() {
            for col in 0..3 {
                if bits & (0b100 >> col) != 0 {
                    for sy in 0..scale {
                        for sx in 0..scale {
                            put(
                                img,
                                x - w + (k as i64 * 4 + col) * scale + sx,
                                y + row as i64 * scale + sy,
                                c,
                            );
                        }
                    }
                }
            }
        }
    }
}

fn nice_step(range: f64) -> f64 {
    let raw = range / 5.0;
    let p = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * p)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * p)
}

/// Error (red) and particle RMSE (cyan) in metres against step, with the
/// tile side as a grey line; axes labelled with step and metre ticks.
pub fn error_plot(error: &[f64], rmse: &[f64], tile_side: f64) -> RgbImage {
    let pts = |v: &[f64]| -> Vec<(f64, f64)> {
        v.iter().enumerate().map(|(i, &y)| (i as f64, y)).collect()
    };
    line_plot(
        &[(pts(rmse), PARTICLE), (pts(error), ESTIMATE)],
        Some(tile_side),
        tile_side * 1.5,
    )
}

/// One line of a plot: its (x, y) points and colour.
pub type Series = (Vec<(f64, f64)>, Rgb<u8>);

/// Lines of (x, y) points on one pair of axes starting at 0, ticks
/// labelled; `reference` draws a grey horizontal line, and the y axis
/// reaches at least `y_min_top`.
pub fn line_plot(series: &[Series], reference: Option<f64>, y_min_top: f64) -> RgbImage {
    let (w, h) = (800u32, 400u32);
    let (left, right, top, bottom) = (60i64, 20i64, 20i64, 40i64);
    let mut img = RgbImage::from_pixel(w, h, Rgb([255, 255, 255]));
    let finite = |p: &&(f64, f64)| p.0.is_finite() && p.1.is_finite();
    let all = || series.iter().flat_map(|(s, _)| s.iter()).filter(finite);
    let xmax = all().map(|p| p.0).fold(1.0, f64::max);
    let ymax = all().map(|p| p.1).fold(y_min_top, f64::max);
    let pw = f64::from(w) - (left + right) as f64;
    let ph = f64::from(h) - (top + bottom) as f64;
    let px = |x: f64| left as f64 + x / xmax * pw;
    let py = |y: f64| top as f64 + (1.0 - y / ymax) * ph;
    let grey = Rgb([215, 215, 215]);
    let black = Rgb([0, 0, 0]);
    let ys = nice_step(ymax);
    let mut v = 0.0;
    while v <= ymax {
        line(&mut img, (px(0.0), py(v)), (px(xmax), py(v)), 0.4, grey);
        number(&mut img, v as u64, left - 6, py(v) as i64 - 5, black);
        v += ys;
    }
    let xs = nice_step(xmax).max(1.0);
    let mut x = 0.0;
    while x <= xmax {
        line(
            &mut img,
            (px(x), py(0.0)),
            (px(x), py(0.0) + 5.0),
            0.4,
            black,
        );
        number(
            &mut img,
            x as u64,
            px(x) as i64 + 8,
            py(0.0) as i64 + 10,
            black,
        );
        x += xs;
    }
    line(
        &mut img,
        (px(0.0), py(0.0)),
        (px(xmax), py(0.0)),
        0.6,
        black,
    );
    line(
        &mut img,
        (px(0.0), py(0.0)),
        (px(0.0), py(ymax)),
        0.6,
        black,
    );
    if let Some(r) = reference {
        line(
            &mut img,
            (px(0.0), py(r)),
            (px(xmax), py(r)),
            0.6,
            Rgb([140, 140, 140]),
        );
    }
    for (points, colour) in series {
        for w in points.windows(2) {
            if finite(&&w[0]) && finite(&&w[1]) {
                line(
                    &mut img,
                    (px(w[0].0), py(w[0].1)),
                    (px(w[1].0), py(w[1].1)),
                    1.0,
                    *colour,
                );
            }
        }
    }
    img
}
