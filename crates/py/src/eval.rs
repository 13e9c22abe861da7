//! `rewag.eval.run`: the paper's experiments (`rewag_eval`), results as
//! dicts.

use crate::Model;
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use pyo3::types::PyDict;
use rewag_eval::{Event, Experiment, Models, Settings};
use rewag_filter::RunSummary;
use std::path::PathBuf;

fn summary<'py>(py: Python<'py>, s: &RunSummary) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("steps", s.steps)?;
    d.set_item("final_error", s.final_error)?;
    d.set_item("final_spread", s.final_spread)?;
    d.set_item("average_error", s.average_error)?;
    d.set_item("convergence_step", s.convergence_step)?;
    Ok(d)
}

/// Runs one of the paper's localization experiments (`"c1"`, `"c3"`,
/// `"boston"`, `"kitti"`, `"pose"`, `"resampling"`, `"fancy-pca"`) as
/// `rewag eval` does, databases built into (or reused from) `out`. Returns
/// one dict per arm: `name`, `sigma`, `mean` and `drives` (each with
/// `run`, `final_error`, `final_spread`, `average_error`,
/// `convergence_step` and `heading_error` in degrees or None).
/// `on_drive(arm, drive)` is called as each drive finishes; the GIL is
/// released in between.
#[pyfunction]
#[pyo3(signature = (experiment, model, runs=3, out=PathBuf::from("out/eval"), particles=None, similarity_sigma=None, no_compass=false, compass_sigma=None, nopose_model=None, heading_model=None, no_pca_model=None, on_drive=None))]
#[allow(clippy::too_many_arguments)]
pub fn run<'py>(
    py: Python<'py>,
    experiment: &str,
    model: &Model,
    runs: u64,
    out: PathBuf,
    particles: Option<usize>,
    similarity_sigma: Option<f64>,
    no_compass: bool,
    compass_sigma: Option<f64>,
    nopose_model: Option<PyRef<'py, Model>>,
    heading_model: Option<PyRef<'py, Model>>,
    no_pca_model: Option<PyRef<'py, Model>>,
    on_drive: Option<Py<PyAny>>,
) -> PyResult<Vec<Bound<'py, PyDict>>> {
    let experiment: Experiment = experiment.parse().map_err(PyValueError::new_err)?;
    if runs == 0 {
        return Err(PyValueError::new_err("runs must be at least 1"));
    }
    // By default as the CLI's: 60,000 for a heading-bins model without a
    // trusted compass, else 30,000.
    let compass = rewag_localize::Compass::of(no_compass, compass_sigma);
    let particles =
        particles.unwrap_or_else(|| compass.default_particles(model.inner.config.turns()));
    let settings = Settings {
        out,
        runs,
        particles,
        similarity_sigma,
        no_compass,
        compass_sigma,
        ..Settings::default()
    };
    settings
        .validate()
        .map_err(|e| PyValueError::new_err(format!("{e:#}")))?;
    let models = Models {
        main: &model.inner,
        nopose: nopose_model.as_ref().map(|m| &*m.inner),
        heading: heading_model.as_ref().map(|m| &*m.inner),
        no_pca: no_pca_model.as_ref().map(|m| &*m.inner),
    };
    let mut callback_error: Option<PyErr> = None;
    let results = py.detach(|| {
        let mut report = |e: Event<'_>| {
            if let (Event::Drive { arm, drive }, Some(f), None) = (e, &on_drive, &callback_error) {
                let called = Python::attach(|py| -> PyResult<()> {
                    let d = summary(py, &drive.summary)?;
                    d.set_item("run", drive.run)?;
                    d.set_item("heading_error", drive.heading_error)?;
                    f.call1(py, (arm, d))?;
                    Ok(())
                });
                if let Err(e) = called {
                    callback_error = Some(e);
                }
            }
        };
        settings.run(experiment, &models, &mut report)
    });
    if let Some(e) = callback_error {
        return Err(e);
    }
    let results = results.map_err(|e| PyRuntimeError::new_err(format!("{e:#}")))?;
    results
        .iter()
        .map(|a| {
            let d = PyDict::new(py);
            d.set_item("name", &a.name)?;
            d.set_item("sigma", a.sigma)?;
            d.set_item("mean", summary(py, &a.mean)?)?;
            let drives = a
                .drives
                .iter()
                .map(|r| {
                    let d = summary(py, &r.summary)?;
                    d.set_item("run", r.run)?;
                    d.set_item("heading_error", r.heading_error)?;
                    Ok(d)
                })
                .collect::<PyResult<Vec<_>>>()?;
            d.set_item("drives", drives)?;
            Ok(d)
        })
        .collect()
}
