//! `localize --rerun FILE.rrd` / `--rerun-connect [URL]`: every frame
//! logged to a Rerun recording (the optional `rerun` cargo feature), on
//! the timelines `frame` (index) and `time` (the frames' timestamps):
//!
//! - `camera`: the frame as the camera took it;
//! - `map/estimate`, `map/truth`: the current position as geo points, and
//!   `map/track/estimate`, `map/track/truth` the tracks so far as geo line
//!   strings (Rerun's map view);
//! - `particles`: the cloud in the database's metres (east right, north
//!   up), coloured from dark blue (light) to yellow (heavy) by weight;
//! - `metrics/{spread,ess,error,particle_rmse}` and
//!   `latency/{backbone,shortcut,filter}_ms` as time series.

#[cfg(not(feature = "rerun"))]
use {
    anyhow::Result,
    rewag_geo::LocalFrame,
    rewag_localize::{FrameInput, Localizer, StepRecord},
};

/// Where a run's recording goes, from the command line.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Sink {
    File(std::path::PathBuf),
    /// A running viewer's gRPC proxy URL.
    Viewer(String),
}

/// The viewer's default address (`rerun` listens there).
pub const DEFAULT_VIEWER: &str = "rerun+http://127.0.0.1:9876/proxy";

/// Refuses a recording this build cannot make, before any work starts.
pub fn check(sink: Option<&Sink>) -> anyhow::Result<()> {
    if sink.is_some() && !cfg!(feature = "rerun") {
        anyhow::bail!(
            "this rewag was built without Rerun logging: build it with \
             `cargo build --release --features rerun` (or `cargo install --path crates/cli \
             --features rerun`)"
        );
    }
    Ok(())
}

#[cfg(not(feature = "rerun"))]
pub struct Recording;

#[cfg(not(feature = "rerun"))]
impl Recording {
    pub fn open(sink: Option<&Sink>, _frame: LocalFrame) -> Result<Option<Self>> {
        check(sink).map(|()| None)
    }

    pub fn frame(&mut self, _: &Localizer, _: &FrameInput, _: &StepRecord) -> Result<()> {
        Ok(())
    }

    pub fn finish(self) -> Result<()> {
        Ok(())
    }
}

#[cfg(feature = "rerun")]
pub use with_rerun::Recording;

#[cfg(feature = "rerun")]
mod with_rerun {
    use super::Sink;
    use anyhow::{Context, Result};
    use rewag_geo::LocalFrame;
    use rewag_localize::{FrameInput, Localizer, StepRecord};

    /// The most particles drawn per frame (an even subsample of the cloud).
    const SHOWN: usize = 5_000;

    pub struct Recording {
        rec: rerun::RecordingStream,
        frame: LocalFrame,
        estimates: Vec<(f64, f64)>,
        truths: Vec<(f64, f64)>,
        weights: Vec<f64>,
    }

    impl Recording {
        pub fn open(sink: Option<&Sink>, frame: LocalFrame) -> Result<Option<Self>> {
            let Some(sink) = sink else { return Ok(None) };
            let builder = rerun::RecordingStreamBuilder::new("rewag");
            let rec = match sink {
                Sink::File(path) => builder
                    .save(path)
                    .with_context(|| format!("opening the Rerun recording {}", path.display()))?,
                Sink::Viewer(url) => builder
                    .connect_grpc_opts(url.clone())
                    .with_context(|| format!("connecting to the Rerun viewer at {url}"))?,
            };
            eprintln!("logging every frame to Rerun ({sink:?})");
            Ok(Some(Self {
                rec,
                frame,
                estimates: Vec::new(),
                truths: Vec::new(),
                weights: Vec::new(),
            }))
        }

        pub fn frame(&mut self, loc: &Localizer, f: &FrameInput, r: &StepRecord) -> Result<()> {
            let rec = &self.rec;
            rec.set_time_sequence("frame", r.index as i64);
            rec.set_duration_secs("time", r.time);
            let (w, h) = f.image.dimensions();
            rec.log(
                "camera",
                &rerun::Image::from_rgb24(f.image.as_raw().clone(), [w, h]),
            )?;

            self.estimates.push((r.latlon.lat, r.latlon.lon));
            rec.log(
                "map/estimate",
                &rerun::GeoPoints::from_lat_lon([(r.latlon.lat, r.latlon.lon)])
                    .with_colors([rerun::Color::from_rgb(220, 40, 40)])
                    .with_radii([rerun::Radius::new_ui_points(6.0)]),
            )?;
            rec.log(
                "map/track/estimate",
                &rerun::GeoLineStrings::from_lat_lon([self.estimates.clone()])
                    .with_colors([rerun::Color::from_rgb(220, 40, 40)]),
            )?;
            if let Some(t) = r.truth {
                let t = self.frame.to_latlon(t);
                self.truths.push((t.lat, t.lon));
                rec.log(
                    "map/truth",
                    &rerun::GeoPoints::from_lat_lon([(t.lat, t.lon)])
                        .with_colors([rerun::Color::from_rgb(40, 180, 60)])
                        .with_radii([rerun::Radius::new_ui_points(6.0)]),
                )?;
                rec.log(
                    "map/track/truth",
                    &rerun::GeoLineStrings::from_lat_lon([self.truths.clone()])
                        .with_colors([rerun::Color::from_rgb(40, 180, 60)]),
                )?;
            }

            let p = loc.particles();
            p.weights_into(&mut self.weights);
            let step = p.len().div_ceil(SHOWN).max(1);
            let max = self
                .weights
                .iter()
                .copied()
                .fold(0.0f64, f64::max)
                .max(1e-300);
            let (mut points, mut colors) = (Vec::new(), Vec::new());
            for i in (0..p.len()).step_by(step) {
                // Rerun's 2D view has y down: north up means y = -north.
                points.push((p.x[i] as f32, -p.y[i] as f32));
                let u = (self.weights[i] / max).sqrt();
                colors.push(rerun::Color::from_rgb(
                    (30.0 + 225.0 * u) as u8,
                    (30.0 + 200.0 * u) as u8,
                    (140.0 * (1.0 - u)) as u8,
                ));
            }
            rec.log(
                "particles",
                &rerun::Points2D::new(points)
                    .with_colors(colors)
                    .with_radii([rerun::Radius::new_ui_points(1.5)]),
            )?;

            let scalar = |path: &str, v: f64| rec.log(path, &rerun::Scalars::single(v));
            scalar("metrics/spread", r.estimate.spread)?;
            scalar("metrics/ess", r.estimate.ess)?;
            if let Some(e) = r.error {
                scalar("metrics/error", e)?;
            }
            if let Some(e) = r.particle_rmse {
                scalar("metrics/particle_rmse", e)?;
            }
            let ms = |d: std::time::Duration| d.as_secs_f64() * 1e3;
            scalar("latency/backbone_ms", ms(r.timing.backbone))?;
            scalar("latency/shortcut_ms", ms(r.timing.shortcut))?;
            scalar("latency/filter_ms", ms(r.timing.filter))?;
            Ok(())
        }

        /// Flushes the recording to its file or viewer.
        pub fn finish(self) -> Result<()> {
            self.rec
                .flush_blocking()
                .context("flushing the Rerun recording")?;
            Ok(())
        }
    }
}
