//! `rewag localize --stream`: frames one JSON object per line on stdin,
//! one estimate per line on stdout as soon as the frame is processed — a
//! thin loop over [`Localizer`] (README, "Streaming").
//!
//! Nothing in the input ends the stream but its end: a line that cannot be
//! used gets an error object on stdout and the next line is read.

use anyhow::{Context, Result};
use clap::ValueEnum;
use rewag_filter::CONVERGED_WITHIN;
use rewag_geo::{Enu, Odometry, VehicleMotion};
use rewag_localize::{FrameInput, Localizer, StepRecord};
use serde::{Deserialize, Serialize};
use serde_json::json;
use std::io::{BufRead, Write};
use std::path::PathBuf;
use std::sync::mpsc;

/// What to do when frames arrive faster than they are processed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Queue {
    /// Process every frame in order (a recorded drive; deterministic).
    All,
    /// Process only the newest waiting frame; the older ones are predicted
    /// through with their odometry, and counted in the estimate's
    /// `skipped` (a live camera faster than the localizer).
    Newest,
}

/// One input line.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct StreamFrame {
    /// Seconds; strictly increasing.
    t: f64,
    /// Image file, relative to the working folder.
    image: PathBuf,
    /// Motion since the previous frame; may be left out on the first.
    #[serde(default)]
    odom: Option<StreamOdometry>,
    /// Camera heading from the compass, degrees clockwise from north.
    #[serde(default)]
    heading: Option<f64>,
}

#[derive(Debug, Deserialize)]
#[serde(untagged, deny_unknown_fields)]
enum StreamOdometry {
    Enu {
        east: f64,
        north: f64,
    },
    Vehicle {
        forward: f64,
        left: f64,
        yaw_deg: f64,
    },
}

impl StreamOdometry {
    fn odometry(&self) -> Odometry {
        match *self {
            Self::Enu { east, north } => Odometry::Enu(Enu::new(east, north)),
            Self::Vehicle {
                forward,
                left,
                yaw_deg,
            } => Odometry::Vehicle(VehicleMotion {
                forward,
                left,
                yaw: yaw_deg.to_radians(),
            }),
        }
    }
}

/// One output estimate.
#[derive(Debug, Serialize)]
struct StreamEstimate {
    frame: usize,
    t: f64,
    lat: f64,
    lon: f64,
    /// Metres east and north of the database's origin.
    east: f64,
    north: f64,
    spread_m: f64,
    ess: f64,
    /// The particles' camera heading and its circular spread, when they
    /// carry their own (no compass, or a poor one).
    heading_deg: Option<f64>,
    heading_spread_deg: Option<f64>,
    /// The spread is below [`CONVERGED_WITHIN`] (60 m).
    converged: bool,
    /// Frames predicted through without their image since the last
    /// estimate (`--queue newest`).
    skipped: usize,
    latency_ms: Latency,
}

#[derive(Debug, Serialize)]
struct Latency {
    backbone: f64,
    shortcut: f64,
    filter: f64,
    total: f64,
}

impl StreamEstimate {
    /// Rounded to what the numbers mean: 1e-8° (≈ 1 mm), millimetres,
    /// hundredths of a degree and microseconds.
    fn new(r: &StepRecord, skipped: usize) -> Self {
        let round = |v: f64, digits: i32| {
            let k = 10f64.powi(digits);
            (v * k).round() / k
        };
        let ms = |d: std::time::Duration| round(d.as_secs_f64() * 1e3, 3);
        let deg = |v: Option<f64>| v.map(|v| round(v.to_degrees(), 2));
        let t = &r.timing;
        Self {
            frame: r.index,
            t: r.time,
            lat: round(r.latlon.lat, 8),
            lon: round(r.latlon.lon, 8),
            east: round(r.estimate.mean.x, 3),
            north: round(r.estimate.mean.y, 3),
            spread_m: round(r.estimate.spread, 3),
            ess: round(r.estimate.ess, 1),
            heading_deg: deg(r.estimate.heading),
            heading_spread_deg: deg(r.estimate.heading_spread),
            converged: r.estimate.spread < CONVERGED_WITHIN,
            skipped,
            latency_ms: Latency {
                backbone: ms(t.backbone),
                shortcut: ms(t.shortcut),
                filter: ms(t.filter),
                total: ms(t.backbone + t.shortcut + t.filter),
            },
        }
    }
}

/// What the stream did, for the closing line on stderr.
#[derive(Debug, Default, PartialEq)]
pub struct StreamReport {
    pub estimates: usize,
    pub errors: usize,
    pub skipped: usize,
}

/// Runs the stream from `input` to `output` until the input ends.
pub fn run(
    loc: &mut Localizer,
    input: impl BufRead + Send + 'static,
    output: &mut impl Write,
    queue: Queue,
) -> Result<StreamReport> {
    // A reader thread, so that lines arriving while a frame is processed
    // wait in the channel, where `Queue::Newest` can see them.
    let (tx, rx) = mpsc::channel::<(usize, std::io::Result<String>)>();
    std::thread::spawn(move || {
        for (k, line) in input.lines().enumerate() {
            let failed = line.is_err();
            if tx.send((k + 1, line)).is_err() || failed {
                break;
            }
        }
    });
    let mut stream = Stream {
        loc,
        last_t: None,
        skipped: 0,
        report: StreamReport::default(),
    };
    while let Ok(first) = rx.recv() {
        // Under `Newest`, everything already waiting is read now; every
        // frame but the last that parses is only predicted through.
        let mut batch = vec![first];
        if queue == Queue::Newest {
            batch.extend(rx.try_iter());
        }
        let parsed: Vec<(usize, Result<Option<StreamFrame>, String>)> = batch
            .into_iter()
            .map(|(line_no, line)| (line_no, parse(line)))
            .collect();
        let newest = parsed
            .iter()
            .rposition(|(_, f)| matches!(f, Ok(Some(_))))
            .unwrap_or(0);
        for (k, (line_no, frame)) in parsed.into_iter().enumerate() {
            let (reply, end) = match frame {
                Ok(None) => continue, // an empty line
                Ok(Some(f)) => (stream.frame(line_no, &f, k < newest), false),
                Err(why) => {
                    stream.report.errors += 1;
                    let end = why.starts_with("reading stdin");
                    (Some(error_object(line_no, why, None, false)), end)
                }
            };
            if let Some(line) = reply {
                writeln!(output, "{line}").context("writing to stdout")?;
                output.flush().context("flushing stdout")?;
            }
            if end {
                return Ok(stream.report);
            }
        }
    }
    Ok(stream.report)
}

/// `{"error", "line", "t", "predicted"}`: what went wrong with a line, and
/// whether the filter still moved by its odometry.
fn error_object(line: usize, why: String, t: Option<f64>, predicted: bool) -> String {
    json!({"error": why, "line": line, "t": t, "predicted": predicted}).to_string()
}

/// The loop's state between frames.
struct Stream<'l, 'a> {
    loc: &'l mut Localizer<'a>,
    last_t: Option<f64>,
    /// Frames predicted through since the last estimate.
    skipped: usize,
    report: StreamReport,
}

impl Stream<'_, '_> {
    /// One parsed frame: its estimate or error object, or nothing when it
    /// is `skip`ped (a newer frame waits) and only predicted through.
    fn frame(&mut self, line: usize, frame: &StreamFrame, skip: bool) -> Option<String> {
        let (t, seen) = (frame.t, self.loc.frames());
        let mut fail = |why: String, predicted: bool| {
            self.report.errors += 1;
            Some(error_object(line, why, Some(t), predicted))
        };
        if let Some(why) = refuse(frame, self.last_t, seen) {
            return fail(why, false);
        }
        self.last_t = Some(t);
        let odometry = frame
            .odom
            .as_ref()
            .map_or(Odometry::default(), StreamOdometry::odometry);
        let heading = frame.heading.map(f64::to_radians);
        if skip {
            return match self.loc.predict(odometry, heading) {
                Ok(()) => {
                    self.skipped += 1;
                    self.report.skipped += 1;
                    None
                }
                Err(e) => fail(e.to_string(), false),
            };
        }
        let image = match image::open(&frame.image) {
            Ok(i) => i.to_rgb8(),
            Err(e) => {
                let why = format!("{}: {e}", frame.image.display());
                return match self.loc.predict(odometry, heading) {
                    Ok(()) => fail(format!("{why}; the filter only predicted"), true),
                    Err(p) => fail(format!("{why}; and {p}"), false),
                };
            }
        };
        let input = FrameInput {
            image,
            time: t,
            odometry,
            heading,
            truth: None,
        };
        match self.loc.step(&input) {
            Ok(r) => {
                self.report.estimates += 1;
                let estimate = StreamEstimate::new(&r, self.skipped);
                self.skipped = 0;
                Some(serde_json::to_string(&estimate).expect("an estimate serializes"))
            }
            Err(e) => {
                // Refused before its motion was applied (no heading for a
                // trusted compass): the motion is kept.
                let predicted =
                    self.loc.frames() == seen && self.loc.predict(odometry, heading).is_ok();
                fail(e.to_string(), predicted)
            }
        }
    }
}

/// A line as a frame: `None` for an empty line, the reason for one that
/// cannot be read or is no frame.
fn parse(line: std::io::Result<String>) -> Result<Option<StreamFrame>, String> {
    let line = line.map_err(|e| format!("reading stdin: {e}"))?;
    if line.trim().is_empty() {
        return Ok(None);
    }
    serde_json::from_str(&line)
        .map(Some)
        .map_err(|e| format!("not a frame: {e}"))
}

/// Why a parsed frame is refused before it touches the filter, if it is.
fn refuse(frame: &StreamFrame, last_t: Option<f64>, seen: usize) -> Option<String> {
    if !frame.t.is_finite() {
        return Some(format!("t {} is not a finite number", frame.t));
    }
    if let Some(last) = last_t {
        if frame.t <= last {
            return Some(format!(
                "out of time order: t {} is not after the previous frame's {last}; frame refused",
                frame.t
            ));
        }
    }
    if frame.odom.is_none() && seen > 0 {
        return Some("no `odom`: only the first frame may leave out its motion".into());
    }
    if let Some(h) = frame.heading.filter(|h| !h.is_finite()) {
        return Some(format!("heading {h} is not a finite number"));
    }
    None
}
