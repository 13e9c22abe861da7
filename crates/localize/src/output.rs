//! A localized track on disk: the per-step CSV, GeoJSON and GPX tracks
//! (estimate and, when known, truth), plus the paper-style summary and the
//! latency.

use crate::{StepRecord, Timing};
use chrono::{DateTime, SecondsFormat, TimeDelta, Utc};
use rewag_filter::{RunSummary, StepMetrics};
use rewag_geo::{Enu, LatLon, LocalFrame};
use serde::Serialize;
use std::fmt::Write as _;
use std::time::Duration;

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |v| format!("{v:.3}"))
}

/// One row per frame: estimate (ENU and lat/lon), spread, ESS, error and
/// particle RMSE (empty without truth), resampling, recovery, the tempering
/// factor (empty when the measurement was not tempered), the particles'
/// heading and its circular spread in degrees (empty when they share the
/// compass's) and timings.
pub fn csv(steps: &[StepRecord]) -> String {
    let mut s = String::from(
        "step,time,east,north,lat,lon,spread,ess,error,particle_rmse,resampled,recovery,tempering,heading,heading_spread,backbone_ms,shortcut_ms,filter_ms\n",
    );
    let deg = |v: Option<f64>| v.map_or(String::new(), |v| format!("{:.2}", v.to_degrees()));
    for r in steps {
        let _ = writeln!(
            s,
            "{},{:.3},{:.3},{:.3},{:.8},{:.8},{:.3},{:.1},{},{},{},{},{},{},{},{:.3},{:.3},{:.3}",
            r.index,
            r.time,
            r.estimate.mean.x,
            r.estimate.mean.y,
            r.latlon.lat,
            r.latlon.lon,
            r.estimate.spread,
            r.estimate.ess,
            opt(r.error),
            opt(r.particle_rmse),
            u8::from(r.resampled),
            r.recovery
                .map_or(String::new(), |r| format!("{r:?}").to_lowercase()),
            r.tempering.map_or(String::new(), |l| format!("{l:.6}")),
            deg(r.estimate.heading),
            deg(r.estimate.heading_spread),
            r.timing.backbone.as_secs_f64() * 1e3,
            r.timing.shortcut.as_secs_f64() * 1e3,
            r.timing.filter.as_secs_f64() * 1e3,
        );
    }
    s
}

fn coords(points: impl Iterator<Item = LatLon>) -> String {
    let v: Vec<String> = points
        .map(|p| format!("[{:.8},{:.8}]", p.lon, p.lat))
        .collect();
    v.join(",")
}

/// A FeatureCollection: the estimated track, the true track when known.
/// A track of one position is a Point (RFC 7946 wants two or more positions
/// in a LineString); no positions, no feature.
pub fn geojson(steps: &[StepRecord], frame: &LocalFrame) -> String {
    let estimate: Vec<LatLon> = steps.iter().map(|r| r.latlon).collect();
    let truth: Vec<LatLon> = steps
        .iter()
        .filter_map(|r| r.truth.map(|t| frame.to_latlon(t)))
        .collect();
    let features: Vec<String> = [("estimate", estimate), ("truth", truth)]
        .into_iter()
        .filter_map(|(name, track)| {
            let geometry = match track.len() {
                0 => return None,
                1 => format!(
                    r#"{{"type":"Point","coordinates":{}}}"#,
                    coords(track.into_iter())
                ),
                _ => format!(
                    r#"{{"type":"LineString","coordinates":[{}]}}"#,
                    coords(track.into_iter())
                ),
            };
            Some(format!(
                r#"{{"type":"Feature","properties":{{"name":"{name}"}},"geometry":{geometry}}}"#
            ))
        })
        .collect();
    format!(
        r#"{{"type":"FeatureCollection","features":[{}]}}"#,
        features.join(",")
    )
}

/// The namespace of rewag's GPX extension fields (`<rewag:spread>`).
pub const GPX_EXTENSION_NS: &str = "https://github.com/rewag/rewag/gpx/1";

/// A GPX 1.1 file: the estimated track, with each point's spread (metres)
/// as the extension field `<rewag:spread>`, and the true track when known.
/// Each point's `<time>` is `start` plus the frame's timestamp (seconds),
/// in UTC to the millisecond.
pub fn gpx(steps: &[StepRecord], frame: &LocalFrame, start: DateTime<Utc>) -> String {
    let mut s = format!(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<gpx version=\"1.1\" creator=\"rewag\" xmlns=\"http://www.topografix.com/GPX/1/1\" xmlns:rewag=\"{GPX_EXTENSION_NS}\">\n"
    );
    let time = |t: f64| {
        let at = start + TimeDelta::milliseconds((t * 1e3).round() as i64);
        at.to_rfc3339_opts(SecondsFormat::Millis, true)
    };
    let point = |s: &mut String, p: LatLon, t: f64, extension: Option<f64>| {
        let _ = write!(
            s,
            "<trkpt lat=\"{:.8}\" lon=\"{:.8}\"><time>{}</time>",
            p.lat,
            p.lon,
            time(t)
        );
        if let Some(spread) = extension {
            let _ = write!(
                s,
                "<extensions><rewag:spread>{spread:.3}</rewag:spread></extensions>"
            );
        }
        s.push_str("</trkpt>\n");
    };
    s.push_str("<trk><name>rewag estimate</name><trkseg>\n");
    for r in steps {
        point(&mut s, r.latlon, r.time, Some(r.estimate.spread));
    }
    s.push_str("</trkseg></trk>\n");
    if steps.iter().any(|r| r.truth.is_some()) {
        s.push_str("<trk><name>truth</name><trkseg>\n");
        for r in steps {
            if let Some(t) = r.truth {
                point(&mut s, frame.to_latlon(t), r.time, None);
            }
        }
        s.push_str("</trkseg></trk>\n");
    }
    s.push_str("</gpx>\n");
    s
}

/// Median per-frame time of each stage, milliseconds.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Latency {
    pub backbone: f64,
    pub shortcut: f64,
    pub filter: f64,
    /// Median of the frames' totals (not the sum of the medians).
    pub total: f64,
}

impl Latency {
    pub fn of(steps: &[StepRecord]) -> Self {
        let median = |f: &dyn Fn(&Timing) -> Duration| {
            let mut v: Vec<f64> = steps
                .iter()
                .map(|r| f(&r.timing).as_secs_f64() * 1e3)
                .collect();
            v.sort_by(f64::total_cmp);
            match v.len() {
                0 => f64::NAN,
                n if n % 2 == 1 => v[n / 2],
                n => (v[n / 2 - 1] + v[n / 2]) / 2.0,
            }
        };
        Self {
            backbone: median(&|t| t.backbone),
            shortcut: median(&|t| t.shortcut),
            filter: median(&|t| t.filter),
            total: median(&|t| t.backbone + t.shortcut + t.filter),
        }
    }

    /// "backbone 1.23 ms, shortcut …": the line `demo` and `localize` print.
    pub fn line(&self, particles: usize) -> String {
        format!(
            "per frame (medians): backbone {:.2} ms, shortcut {:.2} ms, filter {:.2} ms, total {:.2} ms ({particles} particles)",
            self.backbone, self.shortcut, self.filter, self.total
        )
    }
}

/// summary.json: the frame count, the paper's columns when the run has
/// truth, and the latency.
#[derive(Debug, Clone, Serialize)]
pub struct Report {
    pub frames: usize,
    /// `None` (absent from the JSON) without truth.
    #[serde(flatten)]
    pub accuracy: Option<RunSummary>,
    pub latency_ms: Latency,
}

/// The paper's columns for a run with truth; `None` without truth.
pub fn summary(steps: &[StepRecord]) -> Option<RunSummary> {
    let metrics: Option<Vec<StepMetrics>> = steps
        .iter()
        .map(|r| {
            Some(StepMetrics {
                estimate: r.estimate,
                truth: r.truth?,
                error: r.error?,
                particle_rmse: r.particle_rmse?,
            })
        })
        .collect();
    RunSummary::from_steps(&metrics?)
}

/// A table row in the paper's columns.
pub fn table_header() -> String {
    format!(
        "| {:<34} | {:>15} | {:>13} | {:>20} | {:>17} |\n|{}|{}|{}|{}|{}|",
        "run",
        "final error (m)",
        "final std (m)",
        "convergence (frames)",
        "average error (m)",
        "-".repeat(36),
        "-".repeat(17),
        "-".repeat(15),
        "-".repeat(22),
        "-".repeat(19)
    )
}

pub fn table_row(name: &str, s: &RunSummary) -> String {
    format!(
        "| {:<34} | {:>15.1} | {:>13.1} | {:>20} | {:>17.1} |",
        name,
        s.final_error,
        s.final_spread,
        s.convergence_step
            .map_or("–".to_string(), |k| k.to_string()),
        s.average_error
    )
}

/// Positions of a track in the grid frame, for figures.
pub fn estimates(steps: &[StepRecord]) -> Vec<Enu> {
    steps.iter().map(|r| r.estimate.mean).collect()
}
