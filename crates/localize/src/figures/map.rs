//! Figures over the satellite map: the track, the particle cloud and one
//! frame's similarity, each with a legend, a scale bar and a north arrow.

use super::plot::{legend, Mark};
use super::text::{self, Anchor};
use super::{
    fill_rect, line, ring, square, Canvas, BLACK, ESTIMATE, PARTICLE, SPREAD, TRUTH, WHITE,
};
use image::{Rgb, RgbImage};
use rewag_geo::{Enu, TileGrid};

/// The longer side of the map figures, pixels: readable, and a PNG of a
/// few hundred kilobytes.
pub const LONGEST: u32 = 800;

/// The tracks' bounding box with a margin of a tenth of its size (at least
/// 150 m), squared up so that a straight drive does not give a sliver.
fn around(points: impl Iterator<Item = Enu>) -> Option<(Enu, Enu)> {
    let (mut lo, mut hi) = (Enu::new(f64::MAX, f64::MAX), Enu::new(f64::MIN, f64::MIN));
    let mut any = false;
    for p in points.filter(|p| p.x.is_finite() && p.y.is_finite()) {
        (lo.x, lo.y, hi.x, hi.y) = (lo.x.min(p.x), lo.y.min(p.y), hi.x.max(p.x), hi.y.max(p.y));
        any = true;
    }
    any.then(|| {
        let side = (hi.x - lo.x).max(hi.y - lo.y);
        let half = side / 2.0 + (side * 0.1).max(150.0);
        let c = Enu::new((lo.x + hi.x) / 2.0, (lo.y + hi.y) / 2.0);
        (
            Enu::new(c.x - half, c.y - half),
            Enu::new(c.x + half, c.y + half),
        )
    })
}

/// The paper's track figure: truth (green), estimate (red) and the spread
/// as circles (yellow) every `every` frames; start and end marked; the view
/// cropped to the tracks.
pub fn track(
    map: &RgbImage,
    bounds: (Enu, Enu),
    truth: &[Enu],
    estimates: &[Enu],
    spreads: &[f64],
    every: usize,
) -> RgbImage {
    let view = around(truth.iter().chain(estimates).copied()).unwrap_or(bounds);
    let mut c = Canvas::over_map(map, bounds, view, LONGEST);
    for (k, (&e, &s)) in estimates.iter().zip(spreads).enumerate() {
        if k % every.max(1) == 0 || k + 1 == estimates.len() {
            c.circle(e, s, SPREAD);
        }
    }
    c.polyline(truth, TRUTH);
    c.polyline(estimates, ESTIMATE);
    for (track, colour) in [(truth, TRUTH), (estimates, ESTIMATE)] {
        if let (Some(&first), Some(&last)) = (track.first(), track.last()) {
            start_mark(&mut c, first);
            c.dot(last, 5.0, colour);
        }
    }
    map_legend(
        &mut c,
        &[
            ("truth", TRUTH, Mark::Line),
            ("estimate", ESTIMATE, Mark::Line),
            ("spread (1σ)", SPREAD, Mark::Ring),
            ("start", WHITE, Mark::Ring),
            ("end", BLACK, Mark::Dot),
        ],
    );
    decorate(&mut c);
    c.image
}

/// The legend at the top right, left of the north arrow.
fn map_legend(c: &mut Canvas, entries: &[(&str, Rgb<u8>, Mark)]) {
    let right = f64::from(c.image.width()) - 56.0;
    legend(&mut c.image, entries, (right, 10.0), 14.0);
}

fn start_mark(c: &mut Canvas, p: Enu) {
    let at = c.pixel(p);
    ring(&mut c.image, at, 7.0, 2.2, BLACK);
    ring(&mut c.image, at, 7.0, 1.2, WHITE);
}

/// The particle cloud at one frame over the whole search area: each
/// particle a dot whose opacity grows with its weight, outlined so that it
/// reads on any background; truth and estimate marked; `caption` (frame,
/// time) at the top.
pub fn particles(
    map: &RgbImage,
    bounds: (Enu, Enu),
    particles: &[(Enu, f64)],
    truth: Option<Enu>,
    estimate: Enu,
    caption: &str,
) -> RgbImage {
    let mut c = Canvas::over_map(map, bounds, bounds, LONGEST);
    let top = particles.iter().map(|p| p.1).fold(0.0, f64::max);
    for &(p, w) in particles {
        let alpha = if top > 0.0 {
            0.25 + 0.75 * (w / top) as f32
        } else {
            1.0
        };
        let at = c.pixel(p);
        super::disc(&mut c.image, at, 2.0, BLACK, 0.5 * alpha);
        super::disc(&mut c.image, at, 1.0, PARTICLE, alpha);
    }
    if let Some(t) = truth {
        c.dot(t, 5.0, TRUTH);
    }
    c.dot(estimate, 4.0, ESTIMATE);
    let mut entries = vec![("particle (opacity: weight)", PARTICLE, Mark::Dot)];
    if truth.is_some() {
        entries.push(("truth", TRUTH, Mark::Dot));
    }
    entries.push(("estimate", ESTIMATE, Mark::Dot));
    map_legend(&mut c, &entries);
    text::label(&mut c.image, caption, (10.0, 20.0), 16.0, BLACK, WHITE);
    decorate(&mut c);
    c.image
}

/// One frame's similarity over the search area: each tile's cell coloured
/// by its score (dark blue lowest, yellow highest), the best tile outlined
/// in red, the true position in green.
pub fn similarity(
    map: &RgbImage,
    grid: &TileGrid,
    scores: &[f32],
    truth: Option<Enu>,
    caption: &str,
) -> RgbImage {
    let bounds = grid.bounds();
    let mut c = Canvas::over_map(map, bounds, bounds, LONGEST);
    let finite = || scores.iter().copied().filter(|s| s.is_finite());
    let lo = finite().fold(f32::INFINITY, f32::min);
    let hi = finite().fold(f32::NEG_INFINITY, f32::max);
    let span = (hi - lo).max(1e-9);
    let cell = grid.stride() / c.metres_per_pixel();
    let mut best = None;
    for (t, &s) in grid.tiles().zip(scores) {
        if !s.is_finite() {
            continue;
        }
        let (x, y) = c.pixel(grid.centre(t));
        let colour = ramp((s - lo) / span);
        fill_rect(
            &mut c.image,
            (x - cell / 2.0, y - cell / 2.0),
            (cell, cell),
            colour,
            0.7,
        );
        if best.is_none_or(|(_, b)| s > b) {
            best = Some(((x, y), s));
        }
    }
    if let Some(((x, y), _)) = best {
        let h = (grid.tile_side() / c.metres_per_pixel() / 2.0).max(4.0);
        square(&mut c.image, (x, y), h, ESTIMATE);
    }
    if let Some(t) = truth {
        c.dot(t, 5.0, TRUTH);
    }
    let mut entries = vec![("best tile", ESTIMATE, Mark::Square)];
    if truth.is_some() {
        entries.push(("true position", TRUTH, Mark::Dot));
    }
    map_legend(&mut c, &entries);
    colour_bar(&mut c.image, (lo, hi));
    text::label(&mut c.image, caption, (10.0, 20.0), 16.0, BLACK, WHITE);
    decorate(&mut c);
    c.image
}

/// Dark blue → teal → green → yellow (after viridis), `t` in 0…1.
pub fn ramp(t: f32) -> Rgb<u8> {
    const STOPS: [[f32; 3]; 5] = [
        [68.0, 1.0, 84.0],
        [59.0, 82.0, 139.0],
        [33.0, 145.0, 140.0],
        [94.0, 201.0, 98.0],
        [253.0, 231.0, 37.0],
    ];
    let x = t.clamp(0.0, 1.0) * 4.0;
    let k = (x.floor() as usize).min(3);
    let f = x - k as f32;
    let (a, b) = (STOPS[k], STOPS[k + 1]);
    Rgb(std::array::from_fn(|i| {
        (a[i] + (b[i] - a[i]) * f).round() as u8
    }))
}

/// The ramp from `lo` to `hi`, labelled, at the bottom right.
fn colour_bar(img: &mut RgbImage, (lo, hi): (f32, f32)) {
    let (w, h) = (f64::from(img.width()), f64::from(img.height()));
    let (bw, bh) = (200.0, 14.0);
    let (x0, y0) = (w - bw - 30.0, h - 50.0);
    fill_rect(img, (x0 - 12.0, y0 - 24.0), (bw + 24.0, 62.0), WHITE, 0.85);
    for k in 0..bw as usize {
        let colour = ramp(k as f32 / (bw as f32 - 1.0));
        fill_rect(img, (x0 + k as f64, y0), (1.0, bh), colour, 1.0);
    }
    text::draw(
        img,
        "similarity",
        (x0 + bw / 2.0, y0 - 12.0),
        14.0,
        Anchor::Centre,
        BLACK,
    );
    let at = y0 + bh + 12.0;
    text::draw(
        img,
        &format!("{lo:.2}"),
        (x0, at),
        13.0,
        Anchor::Left,
        BLACK,
    );
    text::draw(
        img,
        &format!("{hi:.2}"),
        (x0 + bw, at),
        13.0,
        Anchor::Right,
        BLACK,
    );
}

/// A scale bar at the bottom left and a north arrow at the top right.
fn decorate(c: &mut Canvas) {
    let (w, h) = (f64::from(c.image.width()), f64::from(c.image.height()));
    let mpp = c.metres_per_pixel();
    let metres = nice_length(w / 4.0 * mpp);
    let len = metres / mpp;
    let (x0, y0) = (20.0, h - 24.0);
    fill_rect(
        &mut c.image,
        (x0 - 10.0, y0 - 32.0),
        (len + 20.0, 44.0),
        WHITE,
        0.85,
    );
    fill_rect(&mut c.image, (x0, y0 - 3.0), (len, 6.0), BLACK, 1.0);
    fill_rect(
        &mut c.image,
        (x0, y0 - 3.0),
        (len / 2.0, 6.0),
        Rgb([120, 120, 120]),
        1.0,
    );
    let label = if metres >= 1000.0 {
        format!("{} km", metres / 1000.0)
    } else {
        format!("{metres} m")
    };
    text::draw(
        &mut c.image,
        &label,
        (x0 + len / 2.0, y0 - 17.0),
        15.0,
        Anchor::Centre,
        BLACK,
    );
    // North arrow.
    let (ax, ay) = (w - 28.0, 16.0);
    fill_rect(
        &mut c.image,
        (ax - 16.0, ay - 6.0),
        (32.0, 74.0),
        WHITE,
        0.85,
    );
    text::draw(
        &mut c.image,
        "N",
        (ax, ay + 8.0),
        18.0,
        Anchor::Centre,
        BLACK,
    );
    for (a, b) in [
        ((ax, ay + 24.0), (ax, ay + 62.0)),
        ((ax, ay + 22.0), (ax - 7.0, ay + 36.0)),
        ((ax, ay + 22.0), (ax + 7.0, ay + 36.0)),
    ] {
        line(&mut c.image, a, b, 1.5, BLACK, 1.0);
    }
}

/// The largest 1, 2 or 5 × 10ᵏ metres not above `at_most`.
fn nice_length(at_most: f64) -> f64 {
    let p = 10f64.powf(at_most.max(1.0).log10().floor());
    [5.0, 2.0, 1.0]
        .into_iter()
        .map(|m| m * p)
        .find(|l| *l <= at_most)
        .unwrap_or(p)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scale_bars_are_round_lengths() {
        assert_eq!(nice_length(780.0), 500.0);
        assert_eq!(nice_length(2400.0), 2000.0);
        assert_eq!(nice_length(120.0), 100.0);
        assert_eq!(nice_length(0.3), 1.0);
    }

    #[test]
    fn the_view_is_squared_around_the_tracks() {
        let (lo, hi) = around([Enu::new(0.0, 0.0), Enu::new(1000.0, 200.0)].into_iter()).unwrap();
        assert!((hi.x - lo.x - (hi.y - lo.y)).abs() < 1e-9);
        assert!((hi.x - lo.x - 1300.0).abs() < 1e-9, "{lo:?} {hi:?}");
        assert!(around(std::iter::empty()).is_none());
    }

    #[test]
    fn the_ramp_runs_from_dark_to_bright() {
        let lum = |c: Rgb<u8>| c.0.iter().map(|&v| u32::from(v)).sum::<u32>();
        let l: Vec<u32> = (0..=10).map(|k| lum(ramp(k as f32 / 10.0))).collect();
        assert!(l.windows(2).all(|w| w[1] > w[0]), "{l:?}");
        assert_eq!(ramp(-1.0), ramp(0.0));
        assert_eq!(ramp(2.0).0, [253, 231, 37]);
    }
}
