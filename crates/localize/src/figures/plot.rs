//! Line plots with titled axes, a legend and a linear or log y scale.

use super::text::{self, Anchor};
use super::{disc, fill_rect, line, ring, square, BLACK, ESTIMATE, PARTICLE, WHITE};
use image::{Rgb, RgbImage};
use rewag_filter::CONVERGED_WITHIN;

/// The y axis of a [`Plot`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum YScale {
    /// From 0 to the data's maximum, and at least to `top_at_least`.
    Linear { top_at_least: f64 },
    /// Decades from below the smallest positive value to above the
    /// largest; values at or below zero are drawn on the bottom. A run's error falls from
    /// hundreds of metres to a few, and both phases stay readable.
    Log,
}

/// One named line of a plot.
#[derive(Debug, Clone)]
pub struct Series {
    pub name: String,
    pub points: Vec<(f64, f64)>,
    pub colour: Rgb<u8>,
}

/// Lines on one pair of axes (x from 0), with a horizontal reference line.
#[derive(Debug, Clone)]
pub struct Plot {
    pub x_title: String,
    pub y_title: String,
    pub scale: YScale,
    pub series: Vec<Series>,
    /// A grey horizontal line at a value, with its legend name.
    pub reference: Option<(f64, String)>,
}

const GREY: Rgb<u8> = Rgb([140, 140, 140]);
const GRID: Rgb<u8> = Rgb([225, 225, 225]);
const FAINT: Rgb<u8> = Rgb([242, 242, 242]);

/// Error and particle RMSE in metres against frame, with the convergence
/// distance for reference, on a log scale.
pub fn error_plot(error: &[f64], rmse: &[f64]) -> RgbImage {
    let pts = |v: &[f64]| -> Vec<(f64, f64)> {
        v.iter().enumerate().map(|(i, &y)| (i as f64, y)).collect()
    };
    line_plot(&Plot {
        x_title: "frame".into(),
        y_title: "metres (log scale)".into(),
        scale: YScale::Log,
        series: vec![
            Series {
                name: "particle RMSE".into(),
                points: pts(rmse),
                colour: PARTICLE,
            },
            Series {
                name: "error of the estimate".into(),
                points: pts(error),
                colour: ESTIMATE,
            },
        ],
        reference: Some((
            CONVERGED_WITHIN,
            format!("converged ({CONVERGED_WITHIN} m)"),
        )),
    })
}

/// "Nice" tick spacing: 1, 2 or 5 × 10ᵏ, about five ticks over `range`.
fn nice_step(range: f64) -> f64 {
    let raw = (range / 5.0).max(1e-12);
    let p = 10f64.powf(raw.log10().floor());
    [1.0, 2.0, 5.0, 10.0]
        .into_iter()
        .map(|m| m * p)
        .find(|s| *s >= raw)
        .unwrap_or(10.0 * p)
}

/// A tick label with as many decimals as the spacing needs.
fn tick_label(v: f64, step: f64) -> String {
    let decimals = (-step.log10().floor()).max(0.0) as usize;
    format!("{v:.decimals$}")
}

/// The y axis: value → fraction of the plot height (0 bottom, 1 top), and
/// the ticks (value, label, major).
struct Axis {
    lo: f64,
    hi: f64,
    log: bool,
}

impl Axis {
    fn new(scale: YScale, values: impl Iterator<Item = f64> + Clone) -> Self {
        match scale {
            YScale::Linear { top_at_least } => Self {
                lo: 0.0,
                hi: values.fold(top_at_least, f64::max).max(1e-9),
                log: false,
            },
            YScale::Log => {
                let pos = values.filter(|v| *v > 0.0);
                let min = pos.clone().fold(f64::INFINITY, f64::min);
                let max = pos.fold(0.0, f64::max);
                if !min.is_finite() {
                    return Self {
                        lo: 1.0,
                        hi: 10.0,
                        log: true,
                    };
                }
                // A minimum on a decade gets the decade below, so that the
                // lowest line is not drawn on the axis.
                let lo = (min * 0.9).log10().floor();
                let hi = max.log10().ceil().max(lo + 1.0);
                Self {
                    lo: 10f64.powf(lo),
                    hi: 10f64.powf(hi),
                    log: true,
                }
            }
        }
    }

    fn fraction(&self, v: f64) -> f64 {
        if self.log {
            (v.max(self.lo).log10() - self.lo.log10()) / (self.hi.log10() - self.lo.log10())
        } else {
            v / self.hi
        }
    }

    fn ticks(&self) -> Vec<(f64, Option<String>)> {
        if self.log {
            let mut t = Vec::new();
            let mut decade = self.lo;
            while decade <= self.hi * 1.0001 {
                t.push((decade, Some(tick_label(decade, decade))));
                for m in 2..10 {
                    let v = decade * f64::from(m);
                    if v < self.hi {
                        t.push((v, None));
                    }
                }
                decade *= 10.0;
            }
            t
        } else {
            let step = nice_step(self.hi);
            (0..)
                .map(|k| f64::from(k) * step)
                .take_while(|v| *v <= self.hi * 1.0001)
                .map(|v| (v, Some(tick_label(v, step))))
                .collect()
        }
    }
}

pub fn line_plot(plot: &Plot) -> RgbImage {
    let (w, h) = (860u32, 440u32);
    let (left, right, top, bottom) = (78.0, 24.0, 20.0, 56.0);
    let mut img = RgbImage::from_pixel(w, h, WHITE);
    let finite = |p: &&(f64, f64)| p.0.is_finite() && p.1.is_finite();
    let points = || {
        plot.series
            .iter()
            .flat_map(|s| s.points.iter())
            .filter(finite)
    };
    let xmax = points().map(|p| p.0).fold(1.0, f64::max);
    let refs = plot.reference.iter().map(|r| r.0);
    let axis = Axis::new(plot.scale, points().map(|p| p.1).chain(refs));
    let pw = f64::from(w) - left - right;
    let ph = f64::from(h) - top - bottom;
    let px = |x: f64| left + x / xmax * pw;
    let py = |y: f64| top + (1.0 - axis.fraction(y)) * ph;
    let size = 15.0;
    for (v, label) in axis.ticks() {
        let y = py(v);
        let colour = if label.is_some() { GRID } else { FAINT };
        line(&mut img, (left, y), (left + pw, y), 0.5, colour, 1.0);
        line(&mut img, (left - 5.0, y), (left, y), 0.5, BLACK, 1.0);
        if let Some(l) = label {
            text::draw(&mut img, &l, (left - 8.0, y), size, Anchor::Right, BLACK);
        }
    }
    let xs = nice_step(xmax).max(1.0);
    let mut x = 0.0;
    while x <= xmax * 1.0001 {
        line(
            &mut img,
            (px(x), top + ph),
            (px(x), top + ph + 5.0),
            0.5,
            BLACK,
            1.0,
        );
        let label = tick_label(x, xs);
        text::draw(
            &mut img,
            &label,
            (px(x), top + ph + 16.0),
            size,
            Anchor::Centre,
            BLACK,
        );
        x += xs;
    }
    line(
        &mut img,
        (left, top + ph),
        (left + pw, top + ph),
        0.6,
        BLACK,
        1.0,
    );
    line(&mut img, (left, top), (left, top + ph), 0.6, BLACK, 1.0);
    text::draw(
        &mut img,
        &plot.x_title,
        (left + pw / 2.0, f64::from(h) - 14.0),
        16.0,
        Anchor::Centre,
        BLACK,
    );
    text::draw_vertical(&mut img, &plot.y_title, (16.0, top + ph / 2.0), 16.0, BLACK);
    if let Some((r, _)) = &plot.reference {
        line(
            &mut img,
            (left, py(*r)),
            (left + pw, py(*r)),
            0.8,
            GREY,
            1.0,
        );
    }
    for s in &plot.series {
        for seg in s.points.windows(2) {
            if finite(&&seg[0]) && finite(&&seg[1]) {
                let (a, b) = ((px(seg[0].0), py(seg[0].1)), (px(seg[1].0), py(seg[1].1)));
                line(&mut img, a, b, 1.2, s.colour, 1.0);
            }
        }
    }
    let mut entries: Vec<(&str, Rgb<u8>, Mark)> = plot
        .series
        .iter()
        .map(|s| (s.name.as_str(), s.colour, Mark::Line))
        .collect();
    if let Some((_, name)) = &plot.reference {
        entries.push((name, GREY, Mark::Line));
    }
    legend(&mut img, &entries, (left + pw - 8.0, top + 8.0), 14.0);
    img
}

/// How a legend entry shows its colour.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mark {
    Line,
    Ring,
    Dot,
    Square,
}

/// A legend box whose top-right corner is at `corner`: each entry's mark
/// in its colour and its name.
pub(super) fn legend(
    img: &mut RgbImage,
    entries: &[(&str, Rgb<u8>, Mark)],
    corner: (f64, f64),
    size: f32,
) {
    let row = f64::from(size) * 1.45;
    let sample = 26.0;
    let widest = entries
        .iter()
        .map(|(n, _, _)| text::width(n, size))
        .fold(0.0, f64::max);
    let bw = widest + sample + 26.0;
    let bh = row * entries.len() as f64 + 8.0;
    let (x0, y0) = (corner.0 - bw, corner.1);
    fill_rect(img, (x0, y0), (bw, bh), WHITE, 0.9);
    for (k, &(name, colour, mark)) in entries.iter().enumerate() {
        let y = y0 + 4.0 + row * (k as f64 + 0.5);
        let mid = (x0 + 8.0 + sample / 2.0, y);
        match mark {
            Mark::Line => line(img, (x0 + 8.0, y), (x0 + 8.0 + sample, y), 1.5, colour, 1.0),
            Mark::Ring => {
                ring(img, mid, 6.0, 2.2, BLACK);
                ring(img, mid, 6.0, 1.2, colour);
            }
            Mark::Dot => {
                disc(img, mid, 6.0, BLACK, 1.0);
                disc(img, mid, 4.5, colour, 1.0);
            }
            Mark::Square => square(img, mid, 6.0, colour),
        }
        text::draw(
            img,
            name,
            (x0 + 16.0 + sample, y),
            size,
            Anchor::Left,
            BLACK,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn log_axis_spans_whole_decades_and_clips_below() {
        let a = Axis::new(YScale::Log, [3.0, 900.0, 0.0, -1.0].into_iter());
        assert_eq!((a.lo, a.hi), (1.0, 1000.0));
        assert!((a.fraction(10.0) - 1.0 / 3.0).abs() < 1e-12);
        assert_eq!(a.fraction(0.0), 0.0);
        let labels: Vec<String> = a.ticks().into_iter().filter_map(|t| t.1).collect();
        assert_eq!(labels, ["1", "10", "100", "1000"]);
        // Nothing positive: one decade from 1.
        let a = Axis::new(YScale::Log, [0.0].into_iter());
        assert_eq!((a.lo, a.hi), (1.0, 10.0));
    }

    #[test]
    fn linear_axis_ticks_are_nice_and_labelled_to_their_step() {
        let a = Axis::new(
            YScale::Linear { top_at_least: 50.0 },
            [0.3, 42.0].into_iter(),
        );
        assert_eq!(a.hi, 50.0);
        let labels: Vec<String> = a.ticks().into_iter().filter_map(|t| t.1).collect();
        assert_eq!(labels, ["0", "10", "20", "30", "40", "50"]);
        assert_eq!(tick_label(0.25, 0.05), "0.25");
        assert_eq!(nice_step(0.9), 0.2);
    }

    #[test]
    fn the_error_plot_draws_both_phases_of_a_run() {
        // 900 m falling to 10 m: on a log scale the converged phase sits a
        // third of the height above the bottom, not on the axis.
        let error: Vec<f64> = (0..100)
            .map(|k| 900.0 * 0.9f64.powi(k).max(10.0 / 900.0))
            .collect();
        let img = error_plot(&error, &error);
        assert_eq!(img.dimensions(), (860, 440));
        let red_rows: Vec<u32> = img
            .enumerate_pixels()
            .filter(|(x, _, p)| *x > 700 && *x < 830 && p.0 == ESTIMATE.0)
            .map(|(_, y, _)| y)
            .collect();
        assert!(!red_rows.is_empty());
        let plot_bottom = 440.0 - 56.0;
        let mean = red_rows.iter().map(|&y| f64::from(y)).sum::<f64>() / red_rows.len() as f64;
        // 10 m of 1…1000 m: a third of the 364-pixel height up.
        assert!((plot_bottom - mean - 364.0 / 3.0).abs() < 6.0, "row {mean}");
    }
}
