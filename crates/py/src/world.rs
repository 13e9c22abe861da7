//! `rewag.City` and `rewag.build_db`: the synthetic world as numpy data,
//! and a database of a city's tiles.

use crate::{to_numpy, Database, Model};
use numpy::PyArray3;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rewag_geo::{Enu, TileGrid};
use rewag_world::{Camera, CityConfig, Condition, DriveConfig, Style};
use std::path::PathBuf;
use std::sync::Arc;

/// A synthetic city (`DESIGN.md` §6): the same seed, style and size give
/// the same city as `rewag world` and the CLI's `--city` flags.
#[pyclass(frozen, module = "rewag")]
pub struct City {
    inner: Arc<rewag_world::City>,
    seed: u64,
}

fn condition(name: &str) -> PyResult<Condition> {
    name.parse()
        .map_err(|e: String| PyValueError::new_err(format!("condition: {e}")))
}

#[pymethods]
impl City {
    #[new]
    #[pyo3(signature = (seed, style="grid", size_km=3.0))]
    fn new(seed: u64, style: &str, size_km: f64) -> PyResult<Self> {
        let style: Style = style
            .parse()
            .map_err(|e: String| PyValueError::new_err(format!("style: {e}")))?;
        let inner = rewag_world::City::new(CityConfig {
            seed,
            style,
            size: size_km * 1000.0,
            origin: None,
        })
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(Self {
            inner: Arc::new(inner),
            seed,
        })
    }

    /// A street-level camera frame at (east, north) metres, looking along
    /// `heading_deg` (clockwise from north): (height, width, 3) uint8.
    #[pyo3(signature = (east, north, heading_deg, fov_deg=90.0, width=64, height=32, condition="sunny"))]
    #[allow(clippy::too_many_arguments)]
    fn render_view<'py>(
        &self,
        py: Python<'py>,
        east: f64,
        north: f64,
        heading_deg: f64,
        fov_deg: f64,
        width: u32,
        height: u32,
        condition: &str,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        if !(1.0..=180.0).contains(&fov_deg)
            || width == 0
            || height == 0
            || !(east.is_finite() && north.is_finite() && heading_deg.is_finite())
        {
            return Err(PyValueError::new_err(format!(
                "fov_deg must be in 1…180, the size positive and the pose finite \
                 (got {fov_deg}°, {width}×{height}, ({east}, {north}), {heading_deg}°)"
            )));
        }
        let c = self::condition(condition)?;
        let cam = Camera::street(
            Enu::new(east, north),
            heading_deg.to_radians(),
            fov_deg,
            width,
            height,
        );
        let city = &self.inner;
        let img = py.detach(|| city.view(&cam, c));
        to_numpy(py, img)
    }

    /// The overhead (satellite) image of the square of `side_m` metres
    /// centred at (east, north), `px` pixels square: a database tile when
    /// the centre is a grid tile's. With `up_deg` the square is turned so
    /// that that heading faces its top (a turn of a model with heading
    /// bins: `Model.heading_bins`); north-up without.
    #[pyo3(signature = (east, north, side_m=60.0, px=64, condition="sunny", up_deg=None))]
    #[allow(clippy::too_many_arguments)]
    fn render_tile<'py>(
        &self,
        py: Python<'py>,
        east: f64,
        north: f64,
        side_m: f64,
        px: u32,
        condition: &str,
        up_deg: Option<f64>,
    ) -> PyResult<Bound<'py, PyArray3<u8>>> {
        if !(side_m.is_finite() && side_m > 0.0)
            || px == 0
            || !(east.is_finite() && north.is_finite())
        {
            return Err(PyValueError::new_err(format!(
                "side_m and px must be positive and the centre finite (got {side_m} m, {px} px, ({east}, {north}))"
            )));
        }
        let c = self::condition(condition)?;
        let city = &self.inner;
        if up_deg.is_some_and(|u| !u.is_finite()) {
            return Err(PyValueError::new_err("up_deg must be finite"));
        }
        let centre = Enu::new(east, north);
        let img = py.detach(|| match up_deg {
            None => city.square(centre, side_m, px, c),
            Some(up) => city
                .squares_turned(centre, side_m, px, &[up.to_radians()], c)
                .pop()
                .expect("one turn"),
        });
        to_numpy(py, img)
    }

    /// A drive along the streets, 30 m between frames by default, with the
    /// paper's noise: one dict per frame (`t`, `east`, `north`, `heading`
    /// and `camera_heading` in degrees, noisy `compass` in degrees,
    /// `odometry` (east, north) and `vehicle_odometry` {forward, left,
    /// yaw_deg}) — the frames the CLI's `--drive-seed` drives.
    #[pyo3(signature = (seed, frames, spacing=30.0, mount_yaw_deg=0.0))]
    fn drive<'py>(
        &self,
        py: Python<'py>,
        seed: u64,
        frames: usize,
        spacing: f64,
        mount_yaw_deg: f64,
    ) -> PyResult<Vec<Bound<'py, PyDict>>> {
        let drive = self
            .inner
            .drive(DriveConfig {
                seed,
                frames,
                spacing,
                mount_yaw_deg,
                ..DriveConfig::default()
            })
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        drive
            .frames
            .iter()
            .map(|f| {
                let d = PyDict::new(py);
                d.set_item("t", f.time)?;
                d.set_item("east", f.truth.position.x)?;
                d.set_item("north", f.truth.position.y)?;
                d.set_item("heading", f.truth.heading.to_degrees())?;
                d.set_item("camera_heading", f.camera_heading.to_degrees())?;
                d.set_item("compass", f.compass.to_degrees())?;
                d.set_item("odometry", (f.odometry.x, f.odometry.y))?;
                let v = PyDict::new(py);
                v.set_item("forward", f.vehicle_odometry.forward)?;
                v.set_item("left", f.vehicle_odometry.left)?;
                v.set_item("yaw_deg", f.vehicle_odometry.yaw.to_degrees())?;
                d.set_item("vehicle_odometry", v)?;
                Ok(d)
            })
            .collect()
    }

    fn __repr__(&self) -> String {
        let c = self.inner.config();
        format!(
            "City(seed={}, style={:?}, size_km={})",
            self.seed,
            c.style,
            c.size / 1000.0
        )
    }
}

/// Builds the database of every tile of `city` with `model` into `out`
/// (resuming an interrupted build), calling `progress(done, total)` after
/// each batch; the GIL is released while tiles are computed. The tiles are
/// the side the model was trained on (120 m for the shipped one);
/// `tile_stride` (metres, default as the model was trained: 60 for the
/// shipped one) as `build-db --tile-stride`: 30 centres them closer, which
/// localization without a compass converges sooner on.
#[pyfunction]
#[pyo3(signature = (model, city, out, progress=None, batch=64, tile_stride=None))]
pub fn build_db(
    py: Python<'_>,
    model: &Model,
    city: &City,
    out: PathBuf,
    progress: Option<Py<PyAny>>,
    batch: usize,
    tile_stride: Option<f64>,
) -> PyResult<Database> {
    if batch == 0 {
        return Err(PyValueError::new_err("batch must be at least 1"));
    }
    let tiling = rewag_eval::tiling_for(&model.inner, None, tile_stride)
        .map_err(|e| PyValueError::new_err(format!("tile_stride: {e:#}")))?;
    let grid = TileGrid::with_tiling(*city.inner.area(), tiling)
        .map_err(|e| PyValueError::new_err(format!("tile_stride: {e}")))?;
    let (m, c) = (&model.inner, &city.inner);
    let options = rewag_db::BuildOptions {
        tile_px: m.config.tile_px(),
        batch,
    };
    let mut callback_error: Option<PyErr> = None;
    let built = py.detach(|| {
        let mut source = rewag_data::sources::CitySource { city: c };
        rewag_db::build(&out, m, &mut source, grid, options, |p| {
            if let (Some(f), None) = (&progress, &callback_error) {
                // Back under the GIL for the callback only.
                if let Err(e) = Python::attach(|py| f.call1(py, (p.done, p.total))) {
                    callback_error = Some(e);
                }
            }
        })
    });
    if let Some(e) = callback_error {
        return Err(e);
    }
    let db = built.map_err(|e| PyRuntimeError::new_err(format!("{}: {e}", out.display())))?;
    Ok(Database {
        inner: Arc::new(db),
    })
}
