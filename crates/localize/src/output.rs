//! A localized track on disk: the per-step CSV, a GeoJSON track (estimate
//! and, when known, truth) and a GPX track, plus the paper-style summary.

use crate::StepRecord;
use rewag_filter::{RunSummary, StepMetrics};
use rewag_geo::{Enu, LatLon, LocalFrame};
use std::fmt::Write as _;

fn opt(v: Option<f64>) -> String {
    v.map_or(String::new(), |v| format!("{v:.3}"))
}

/// One row per frame: estimate (ENU and lat/lon), spread, ESS, error and
/// particle RMSE (empty without truth), resampling, recovery, the tempering
/// factor (empty when the measurement was not tempered) and timings.
pub fn csv(steps: &[StepRecord]) -> String {
    let mut s = String::from(
        "step,time,east,north,lat,lon,spread,ess,error,particle_rmse,resampled,recovery,tempering,backbone_ms,shortcut_ms,filter_ms\n",
    );
    for r in steps {
        let _ = writeln!(
            s,
            "{},{:.3},{:.3},{:.3},{:.8},{:.8},{:.3},{:.1},{},{},{},{},{},{:.3},{:.3},{:.3}",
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

/// A GPX 1.1 track of the estimates (time as seconds after the epoch of
/// the sequence start is not known, so points carry no `<time>`).
pub fn gpx(steps: &[StepRecord]) -> String {
    let mut s = String::from(
        "<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n<gpx version=\"1.1\" creator=\"rewag\" xmlns=\"http://www.topografix.com/GPX/1/1\">\n<trk><name>rewag estimate</name><trkseg>\n",
    );
    for r in steps {
        let _ = writeln!(
            s,
            "<trkpt lat=\"{:.8}\" lon=\"{:.8}\"></trkpt>",
            r.latlon.lat, r.latlon.lon
        );
    }
    s.push_str("</trkseg></trk>\n</gpx>\n");
    s
}

/// The paper's columns for a run with truth; `None` without truth.
pub fn summary(steps: &[StepRecord], tile_side: f64) -> Option<RunSummary> {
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
    RunSummary::from_steps(&metrics?, tile_side)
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
