//! `rewag.Localizer`: `rewag_localize::Localizer` owning its model and
//! database (it borrows them in Rust; here both live as long as it does).

use crate::{rgb_image, Database, Model};
use numpy::PyArray1;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rewag_filter::{Initialization, SimilarityModel};
use rewag_geo::{Enu, LatLon, Odometry, VehicleMotion};
use rewag_localize::{Compass, FrameInput, LocalizerConfig, StepRecord};
use std::sync::Arc;

/// What the localizer borrows.
struct Owners {
    model: Arc<rewag_net::Model>,
    db: Arc<rewag_db::Database>,
}

type Running<'a> = rewag_localize::Localizer<'a>;

self_cell::self_cell!(
    struct Cell {
        owner: Owners,
        #[covariant]
        dependent: Running,
    }
);

/// A running localization: give it frames one at a time with `step`.
#[pyclass(module = "rewag")]
pub struct Localizer {
    cell: Cell,
}

#[pymethods]
impl Localizer {
    /// `prior`: `(lat, lon, sigma_m)` or `"uniform"` (the whole database).
    /// `compass`: `"trusted"` (the paper), `"none"`, or a noise in degrees
    /// (above 5° it is weighed as a likelihood, as `--compass-sigma`).
    /// `similarity_sigma`: by default the model's own, else 0.1.
    /// `particles`: by default 30,000, or 60,000 for a heading-bins model
    /// without a trusted compass (as the CLI's `--particles`).
    #[new]
    #[pyo3(signature = (model, db, prior, particles=None, seed=1, compass=None, mount_yaw_deg=0.0, similarity_sigma=None, heading_noise_deg=1.0))]
    #[allow(clippy::too_many_arguments)]
    fn new(
        model: &Model,
        db: &Database,
        prior: &Bound<'_, PyAny>,
        particles: Option<usize>,
        seed: u64,
        compass: Option<&Bound<'_, PyAny>>,
        mount_yaw_deg: f64,
        similarity_sigma: Option<f64>,
        heading_noise_deg: f64,
    ) -> PyResult<Self> {
        let grid = *db.inner.grid();
        let prior = match prior.extract::<String>() {
            Ok(s) if s == "uniform" => {
                let (min, max) = grid.bounds();
                Initialization::Uniform { min, max }
            }
            Ok(s) => {
                return Err(PyValueError::new_err(format!(
                    "prior must be (lat, lon, sigma_m) or \"uniform\", not {s:?}"
                )))
            }
            Err(_) => {
                let (lat, lon, sigma): (f64, f64, f64) = prior.extract().map_err(|_| {
                    PyValueError::new_err("prior must be (lat, lon, sigma_m) or \"uniform\"")
                })?;
                let centre =
                    LatLon::new(lat, lon).map_err(|e| PyValueError::new_err(e.to_string()))?;
                Initialization::Gaussian {
                    centre: grid.frame().to_enu(centre),
                    sigma,
                }
            }
        };
        let compass = match compass {
            None => Compass::Trusted,
            Some(c) => match c.extract::<String>() {
                Ok(s) if s == "trusted" => Compass::Trusted,
                Ok(s) if s == "none" => Compass::Absent,
                Ok(s) => {
                    return Err(PyValueError::new_err(format!(
                        "compass must be \"trusted\", \"none\" or a noise in degrees, not {s:?}"
                    )))
                }
                Err(_) => {
                    let deg: f64 = c.extract()?;
                    if !(deg.is_finite() && deg >= 0.0) {
                        return Err(PyValueError::new_err(format!(
                            "compass noise must be a finite number of degrees ≥ 0, not {deg}"
                        )));
                    }
                    Compass::of_noise(deg)
                }
            },
        };
        let sigma = similarity_sigma
            .or(model.inner.similarity_sigma)
            .unwrap_or(SimilarityModel::PAPER_SIGMA);
        if !(mount_yaw_deg.is_finite() && heading_noise_deg.is_finite() && heading_noise_deg >= 0.0)
        {
            return Err(PyValueError::new_err(format!(
                "mount_yaw_deg must be finite and heading_noise_deg finite and ≥ 0 \
                 (got {mount_yaw_deg}, {heading_noise_deg})"
            )));
        }
        // As the CLI's: without a trusted compass the particles carry their
        // own headings, drawn uniformly.
        let particles =
            particles.unwrap_or_else(|| compass.default_particles(db.inner.meta().turns));
        let config = LocalizerConfig::new(
            particles,
            seed,
            sigma,
            compass,
            heading_noise_deg.to_radians(),
            mount_yaw_deg.to_radians(),
        );
        config
            .validate()
            .map_err(|e| PyValueError::new_err(e.to_string()))?;
        let owners = Owners {
            model: Arc::clone(&model.inner),
            db: Arc::clone(&db.inner),
        };
        let cell = Cell::try_new(owners, |o| {
            rewag_localize::Localizer::new(&o.model, &o.db, &config, prior)
        })
        .map_err(|e| PyValueError::new_err(e.to_string()))?;
        Ok(Self { cell })
    }

    /// One frame: `image` an (H, W, 3) uint8 array; `odometry` the motion
    /// since the previous frame, `(east, north)` metres or
    /// `{"forward": m, "left": m, "yaw_deg": deg}` (left turn positive),
    /// ignored on the first frame; `heading` the compass camera heading in
    /// degrees. The GIL is released while the frame is processed.
    #[pyo3(signature = (image, odometry=None, heading=None, t=None))]
    fn step(
        &mut self,
        py: Python<'_>,
        image: &Bound<'_, PyAny>,
        odometry: Option<&Bound<'_, PyAny>>,
        heading: Option<f64>,
        t: Option<f64>,
    ) -> PyResult<Estimate> {
        let frame = FrameInput {
            image: rgb_image(image)?,
            time: t.unwrap_or(0.0),
            odometry: odometry
                .map(parse_odometry)
                .transpose()?
                .unwrap_or_default(),
            heading: heading.map(f64::to_radians),
            truth: None,
        };
        let cell = &mut self.cell;
        let record = py
            .detach(|| cell.with_dependent_mut(|_, loc| loc.step(&frame)))
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))?;
        Ok(Estimate::new(&record))
    }

    /// The particle cloud: `{"east", "north", "weight"}` and `"heading"`
    /// (degrees) when the particles carry their own, as float64 arrays
    /// (copies: the cloud changes with every step).
    fn particles<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let p = self.cell.borrow_dependent().particles();
        let d = PyDict::new(py);
        d.set_item("east", PyArray1::from_slice(py, &p.x))?;
        d.set_item("north", PyArray1::from_slice(py, &p.y))?;
        let mut w = Vec::new();
        p.weights_into(&mut w);
        d.set_item("weight", PyArray1::from_vec(py, w))?;
        if let Some(h) = &p.heading {
            let deg: Vec<f64> = h.iter().map(|v| v.to_degrees()).collect();
            d.set_item("heading", PyArray1::from_vec(py, deg))?;
        }
        Ok(d)
    }
}

fn parse_odometry(o: &Bound<'_, PyAny>) -> PyResult<Odometry> {
    if let Ok((east, north)) = o.extract::<(f64, f64)>() {
        return Ok(Odometry::Enu(Enu::new(east, north)));
    }
    let d = o.cast::<PyDict>().map_err(|_| {
        PyValueError::new_err(
            "odometry must be (east, north) or {\"forward\": m, \"left\": m, \"yaw_deg\": deg}",
        )
    })?;
    let get = |k: &str| -> PyResult<f64> {
        d.get_item(k)?
            .ok_or_else(|| PyValueError::new_err(format!("odometry has no {k:?}")))?
            .extract()
    };
    Ok(Odometry::Vehicle(VehicleMotion {
        forward: get("forward")?,
        left: get("left")?,
        yaw: get("yaw_deg")?.to_radians(),
    }))
}

/// The filter's belief after a frame.
#[pyclass(frozen, get_all, module = "rewag")]
pub struct Estimate {
    pub frame: usize,
    pub t: f64,
    pub lat: f64,
    pub lon: f64,
    /// Metres east and north of the database's origin.
    pub east: f64,
    pub north: f64,
    /// Weighted RMS distance of the particles from the estimate, metres.
    pub spread: f64,
    pub ess: f64,
    /// The particles' mean heading and circular spread, degrees, when they
    /// carry their own.
    pub heading: Option<f64>,
    pub heading_spread: Option<f64>,
    /// The spread is below the tile side.
    pub converged: bool,
}

impl Estimate {
    fn new(r: &StepRecord) -> Self {
        Self {
            frame: r.index,
            t: r.time,
            lat: r.latlon.lat,
            lon: r.latlon.lon,
            east: r.estimate.mean.x,
            north: r.estimate.mean.y,
            spread: r.estimate.spread,
            ess: r.estimate.ess,
            heading: r.estimate.heading.map(f64::to_degrees),
            heading_spread: r.estimate.heading_spread.map(f64::to_degrees),
            converged: r.estimate.spread < rewag_filter::CONVERGED_WITHIN,
        }
    }
}

#[pymethods]
impl Estimate {
    fn __repr__(&self) -> String {
        format!(
            "Estimate(frame={}, lat={:.7}, lon={:.7}, spread={:.1} m, ess={:.0}, converged={})",
            self.frame,
            self.lat,
            self.lon,
            self.spread,
            self.ess,
            if self.converged { "True" } else { "False" }
        )
    }
}
