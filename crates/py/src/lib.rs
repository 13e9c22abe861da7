//! rewag for Python (`import rewag`): the model, the tile database, the
//! localizer and the synthetic world, with numpy arrays in and out. A thin
//! layer: every class wraps the Rust type of the same name, and no Rust
//! crate's API changes for it.
//!
//! Errors become Python exceptions carrying the Rust message (`ValueError`
//! for input that cannot mean anything, `OSError` for files, `RuntimeError`
//! otherwise); a panic becomes pyo3's `PanicException`. Long work
//! (`Localizer.step`, `build_db`) releases the GIL.

use numpy::{
    PyArray1, PyArray2, PyArray3, PyArray4, PyArrayMethods, PyReadonlyArray1, PyUntypedArrayMethods,
};
use pyo3::exceptions::{PyOSError, PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::path::PathBuf;
use std::sync::Arc;

mod eval;
mod localizer;
mod world;

/// A model file: the pose-aware Siamese network with its stored σ.
#[pyclass(frozen, module = "rewag")]
pub struct Model {
    pub(crate) inner: Arc<rewag_net::Model>,
}

#[pymethods]
impl Model {
    /// Loads a model file (`models/synthetic-bins16-120m.safetensors`).
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        let inner = rewag_net::Model::load(&path, None, &burn::tensor::Device::flex())
            .map_err(|e| PyOSError::new_err(format!("loading {}: {e}", path.display())))?;
        if inner.config.fov_input {
            // As a canvas: its frames would need their FOV.
            return Err(PyOSError::new_err(format!(
                "{}'s ground head is told each view's FOV, which the Python bindings do not take yet",
                path.display()
            )));
        }
        if inner.config.ground_canvas_deg > 0.0 {
            // Its frames would need their FOV, which these calls do not take.
            return Err(PyOSError::new_err(format!(
                "{} lays views on a {}° ground canvas, which the Python bindings do not support yet",
                path.display(),
                inner.config.ground_canvas_deg
            )));
        }
        Ok(Self {
            inner: Arc::new(inner),
        })
    }

    /// The content hash a database records (hex).
    #[getter]
    fn hash(&self) -> String {
        self.inner.hash()
    }

    /// The ground view size the network takes, (height, width).
    #[getter]
    fn ground_size(&self) -> (usize, usize) {
        let [h, w] = self.inner.config.ground_size;
        (h, w)
    }

    /// The satellite tile size the network takes, (height, width): render
    /// tiles at this size to get a database's descriptors exactly.
    #[getter]
    fn tile_size(&self) -> (usize, usize) {
        let px = self.inner.config.tile_px() as usize;
        (px, px)
    }

    /// The side (metres) of the tiles the model's databases are made of,
    /// as recorded in its file (the paper's 60 m for a file without one):
    /// render tiles at this side to get its descriptors.
    #[getter]
    fn tile_side(&self) -> f64 {
        self.inner.tiling_or_paper().side
    }

    /// Metres between the centres of the model's database tiles (less than
    /// `tile_side` where they overlap).
    #[getter]
    fn tile_stride(&self) -> f64 {
        self.inner.tiling_or_paper().stride
    }

    /// How many turns of each tile the model describes (0: north-up tiles).
    /// With N > 0 a tile is described turned so that one of N evenly
    /// spaced headings (the first north) faces up (`City.render_tile`'s
    /// `up_deg`), and a pose is scored against the turn nearest its heading.
    #[getter]
    fn heading_bins(&self) -> usize {
        self.inner.config.heading_bins
    }

    /// The similarity σ stored in the model file (`rewag calibrate`), if any.
    #[getter]
    fn similarity_sigma(&self) -> Option<f64> {
        self.inner.similarity_sigma
    }

    /// The ground descriptor of one frame at the pose u = 0 (the frame
    /// part g0 of the affine head, `DESIGN.md` §3): float32, length D. An
    /// ensemble has none (ValueError): its score is its members' mean.
    fn ground_descriptor<'py>(
        &self,
        py: Python<'py>,
        image: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray1<f32>>> {
        let image = rgb_image(image)?;
        let m = &self.inner;
        if !m.ensemble.is_empty() {
            return Err(PyValueError::new_err(format!(
                "an ensemble of {} networks has no one ground descriptor: score with \
                 Model.similarity",
                m.member_count()
            )));
        }
        let g0 = py.detach(|| pose_basis(m, &image).g0);
        Ok(PyArray1::from_vec(py, g0))
    }

    /// Tile descriptors of satellite images (a list of (H, W, 3) uint8
    /// arrays, or one (N, H, W, 3) array), resized to the model's input:
    /// float32 (N, D), unit rows, what a database stores.
    fn tile_descriptors<'py>(
        &self,
        py: Python<'py>,
        images: &Bound<'py, PyAny>,
    ) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let tiles: Vec<image::RgbImage> = match images.cast::<PyArray4<u8>>() {
            Ok(stack) => {
                let view = stack.readonly();
                let a = view.as_array();
                (0..a.shape()[0])
                    .map(|i| rgb_from_view(a.index_axis(numpy::ndarray::Axis(0), i)))
                    .collect::<PyResult<_>>()?
            }
            Err(_) => images
                .try_iter()
                .map_err(|_| {
                    PyValueError::new_err(
                        "images must be a list of (height, width, 3) uint8 arrays or one \
                         (n, height, width, 3) uint8 array",
                    )
                })?
                .map(|i| rgb_image(&i?))
                .collect::<PyResult<_>>()?,
        };
        if tiles.is_empty() {
            return Err(PyValueError::new_err("images is empty"));
        }
        let m = &self.inner;
        let refs: Vec<&image::RgbImage> = tiles.iter().collect();
        let flat = py.detach(|| m.tile_descriptors(&refs));
        let dim = flat.len() / tiles.len();
        PyArray1::from_vec(py, flat)
            .reshape([tiles.len(), dim])
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// The cosine similarity of a frame, taken at `offset` (east, north:
    /// fractions of the tile side from its centre, each in -0.5…0.5) with
    /// the camera looking along `heading_deg`, and a tile descriptor (a row
    /// of `tile_descriptors` or `Database.descriptors`) — through the exact
    /// shortcut the filter scores particles with (`DESIGN.md` §3). For a
    /// model with heading bins the descriptor is of the tile's turn nearest
    /// the heading, and the pose is taken in that turn's axes. This is one
    /// turn's score: a model that blends turns (`turn_blend`) has the
    /// filter weigh it with the next turn's.
    fn similarity(
        &self,
        py: Python<'_>,
        image: &Bound<'_, PyAny>,
        tile_descriptor: PyReadonlyArray1<'_, f32>,
        offset: (f64, f64),
        heading_deg: f64,
    ) -> PyResult<f32> {
        let image = rgb_image(image)?;
        let s = tile_descriptor.as_slice()?.to_vec();
        let dim = self.inner.descriptor_len();
        if s.len() != dim {
            return Err(PyValueError::new_err(format!(
                "tile_descriptor must have the model's length {dim}, not {}",
                s.len()
            )));
        }
        let (dx, dy) = offset;
        if !((-0.5..=0.5).contains(&dx) && (-0.5..=0.5).contains(&dy) && heading_deg.is_finite()) {
            return Err(PyValueError::new_err(format!(
                "offset must lie in -0.5…0.5 (fractions of the tile side) and the heading be \
                 finite; got ({dx}, {dy}), {heading_deg}"
            )));
        }
        let m = &self.inner;
        Ok(py.detach(|| {
            let scorer = m.frame_scorer(&image, 90.0);
            // With heading bins: in the axes of the turn nearest the heading.
            let (_, u) = m.config.encode_pose(heading_deg.to_radians(), dx, dy);
            scorer.similarity(&scorer.tile(&s), u)
        }))
    }

    fn __repr__(&self) -> String {
        let [h, w] = self.inner.config.ground_size;
        let sigma = self
            .inner
            .similarity_sigma
            .map_or("None".to_string(), |s| s.to_string());
        format!(
            "Model(hash={:?}, ground_size=({h}, {w}), similarity_sigma={sigma})",
            &self.inner.hash()[..12],
        )
    }
}

/// One frame's backbone pass and the affine form g0 + G·u of its
/// descriptor (the FOV is unused: `Model.load` refuses models told it).
fn pose_basis(m: &rewag_net::Model, image: &image::RgbImage) -> rewag_net::shortcut::PoseBasis {
    m.pose_basis(&m.view_frame(image, 90.0))
}

/// A tile database built by `rewag build-db` or `rewag.build_db`.
#[pyclass(frozen, module = "rewag")]
pub struct Database {
    pub(crate) inner: Arc<rewag_db::Database>,
}

#[pymethods]
impl Database {
    /// Opens (memory-maps) a database file.
    #[staticmethod]
    fn open(path: PathBuf) -> PyResult<Self> {
        let inner = rewag_db::Database::open(&path)
            .map_err(|e| PyOSError::new_err(format!("opening {}: {e}", path.display())))?;
        Ok(Self {
            inner: Arc::new(inner),
        })
    }

    fn __len__(&self) -> usize {
        self.inner.len()
    }

    /// Descriptors per tile: the model's heading bins, 1 for a north-up model.
    #[getter]
    fn turns(&self) -> usize {
        self.inner.meta().turns
    }

    /// The side of each tile's image, metres (an offset's unit).
    #[getter]
    fn tile_side(&self) -> f64 {
        self.inner.grid().tile_side()
    }

    /// Metres between tile centres (the side, or less where tiles overlap).
    #[getter]
    fn tile_stride(&self) -> f64 {
        self.inner.grid().stride()
    }

    /// Every tile's descriptor, float32 (tiles × turns, D), in the grid's
    /// order (row by row from the north-west), each tile's turns together
    /// (row tile · turns + turn); a copy of the mapped file.
    #[getter]
    fn descriptors<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyArray2<f32>>> {
        let d = self.inner.descriptors();
        let n = self.inner.meta().rows();
        PyArray1::from_slice(py, d)
            .reshape([n, d.len() / n.max(1)])
            .map_err(|e| PyRuntimeError::new_err(e.to_string()))
    }

    /// The index of the tile containing (east, north), and the offset
    /// there as fractions of the tile side: `(index, (dx, dy))`, or None
    /// outside the grid.
    fn locate(&self, east: f64, north: f64) -> Option<(usize, (f64, f64))> {
        let grid = self.inner.grid();
        let l = grid.locate(rewag_geo::Enu::new(east, north))?;
        Some((grid.index(l.tile)?, (l.offset.dx, l.offset.dy)))
    }

    /// (lat, lon) of a point given in metres east and north of the origin.
    fn latlon(&self, east: f64, north: f64) -> (f64, f64) {
        let p = self
            .inner
            .grid()
            .frame()
            .to_latlon(rewag_geo::Enu::new(east, north));
        (p.lat, p.lon)
    }

    /// (east, north) metres from the origin of a WGS84 point.
    fn enu(&self, lat: f64, lon: f64) -> PyResult<(f64, f64)> {
        let p =
            rewag_geo::LatLon::new(lat, lon).map_err(|e| PyValueError::new_err(e.to_string()))?;
        let e = self.inner.grid().frame().to_enu(p);
        Ok((e.x, e.y))
    }

    /// The grid's (west, south, east, north) edges, metres from its origin.
    #[getter]
    fn bounds(&self) -> (f64, f64, f64, f64) {
        let (min, max) = self.inner.grid().bounds();
        (min.x, min.y, max.x, max.y)
    }

    /// The origin of the database's metres, (lat, lon).
    #[getter]
    fn origin(&self) -> (f64, f64) {
        let o = self.inner.grid().frame().origin();
        (o.lat, o.lon)
    }

    fn __repr__(&self) -> String {
        format!(
            "Database(tiles={}, tile_side={} m, source={:?})",
            self.inner.len(),
            self.inner.grid().tile_side(),
            self.inner.meta().source
        )
    }
}

/// An `(H, W, 3)` uint8 numpy array as an image, or a `ValueError` naming
/// the shape and type expected and those given.
pub(crate) fn rgb_image(image: &Bound<'_, PyAny>) -> PyResult<image::RgbImage> {
    let wrong = |got: String| {
        PyValueError::new_err(format!(
            "image must be a numpy uint8 array of shape (height, width, 3); got {got}"
        ))
    };
    let array = match image.cast::<PyArray3<u8>>() {
        Ok(a) => a,
        Err(_) => {
            let got = match image.cast::<numpy::PyUntypedArray>() {
                Ok(a) => format!("dtype {} and shape {:?}", a.dtype(), a.shape()),
                Err(_) => format!("a {}", image.get_type().name()?),
            };
            return Err(wrong(got));
        }
    };
    let view = array.readonly();
    rgb_from_view(view.as_array())
}

/// One (H, W, 3) array view as an image (any strides), or a `ValueError`.
fn rgb_from_view(a: numpy::ndarray::ArrayView3<'_, u8>) -> PyResult<image::RgbImage> {
    let shape = a.shape().to_vec();
    if shape[2] != 3 || shape[0] == 0 || shape[1] == 0 {
        return Err(PyValueError::new_err(format!(
            "image must be a numpy uint8 array of shape (height, width, 3); got shape {shape:?}"
        )));
    }
    let pixels: Vec<u8> = a.iter().copied().collect();
    image::RgbImage::from_raw(shape[1] as u32, shape[0] as u32, pixels)
        .ok_or_else(|| PyValueError::new_err(format!("image of shape {shape:?} is too large")))
}

/// An image as an `(H, W, 3)` uint8 numpy array.
pub(crate) fn to_numpy<'py>(
    py: Python<'py>,
    image: image::RgbImage,
) -> PyResult<Bound<'py, PyArray3<u8>>> {
    let (w, h) = image.dimensions();
    PyArray1::from_vec(py, image.into_raw())
        .reshape([h as usize, w as usize, 3])
        .map_err(|e| PyRuntimeError::new_err(e.to_string()))
}

#[pymodule]
fn _rewag(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Model>()?;
    m.add_class::<Database>()?;
    m.add_class::<localizer::Localizer>()?;
    m.add_class::<localizer::Estimate>()?;
    m.add_class::<world::City>()?;
    m.add_function(wrap_pyfunction!(world::build_db, m)?)?;
    m.add_function(wrap_pyfunction!(eval::run, m)?)?;
    Ok(())
}
