//! The satellite database (`DESIGN.md` §4): one unit descriptor per tile of
//! a search area's tile grid, computed once per (area, model) and read by
//! the localizer for every particle of every frame.
//!
//! On disk it is a safetensors file holding one F32 tensor `descriptors`
//! [tiles × D] (row-major, tile index order of the grid) and, in the
//! metadata key `rewag.db`, the grid, the tile resolution, the model's
//! content hash and a description of the imagery. [`Database::open`]
//! memory-maps it: opening a city-sized database costs no copy.
//!
//! [`build`] writes descriptors batch by batch into `<file>.partial/`, one
//! file per batch, so memory stays bounded and a killed build resumes at
//! the first missing batch; the finished file is assembled and renamed
//! into place, and is byte-identical to an uninterrupted build's.

use image::RgbImage;
use memmap2::Mmap;
use rewag_data::sources::SatelliteSource;
use rewag_data::DataError;
use rewag_geo::TileGrid;
use rewag_net::Model;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};

/// The safetensors tensor name of the descriptors.
pub const DESCRIPTORS: &str = "descriptors";
const META_KEY: &str = "rewag.db";
const VERSION: u32 = 1;

#[derive(Debug, thiserror::Error)]
pub enum DbError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: not a rewag database: {why}")]
    Format { path: String, why: String },
    #[error(
        "{path}: the database was built by model {built_by}, not by this model ({model}); \
         rebuild it with `rewag build-db`"
    )]
    OtherModel {
        path: String,
        built_by: String,
        model: String,
    },
    #[error(
        "{path}: tiles of {tile_side} m, but the model was trained on tiles of {trained} m: \
         its scores of them mean nothing; build the database on the model's side"
    )]
    OtherTileSide {
        path: String,
        tile_side: f64,
        trained: f64,
    },
    #[error(
        "{path}: an interrupted build of another database is here \
         (it was for {found}); remove the folder or build that database"
    )]
    OtherPartial { path: String, found: String },
    #[error(
        "{path}: another `build-db` is writing this database now (it holds {lock}); \
         wait for it, or stop it first"
    )]
    Busy { path: String, lock: String },
    #[error("tile {index} (col {col}, row {row}): {source}")]
    Source {
        index: usize,
        col: u32,
        row: u32,
        source: DataError,
    },
}

/// Why descriptors cannot be a model's: the first tile (grid index, and its
/// turn when a tile has several) whose descriptor has a non-finite value or
/// is neither of unit length nor zero (the network writes unit vectors, or
/// zero where its features vanish; random bytes, a truncated write or a
/// NaN-producing input are caught here), or `None` when all are sound.
/// `first_row` is the descriptor row (`tile · turns + turn`) of `values`'
/// first descriptor.
pub fn unsound_descriptor(
    values: &[f32],
    dim: usize,
    turns: usize,
    first_row: usize,
) -> Option<String> {
    let turns = turns.max(1);
    let which = |row: usize| match turns {
        1 => format!("tile {row}"),
        _ => format!("tile {}, turn {}", row / turns, row % turns),
    };
    for (k, d) in values.chunks(dim.max(1)).enumerate() {
        let row = first_row + k;
        if let Some(v) = d.iter().find(|v| !v.is_finite()) {
            return Some(format!("{}: descriptor holds {v}", which(row)));
        }
        let norm = d.iter().map(|v| f64::from(*v).powi(2)).sum::<f64>().sqrt();
        if (norm - 1.0).abs() > 1e-3 && norm > 1e-6 {
            return Some(format!(
                "{}: descriptor of length {norm:.4}, not a unit vector",
                which(row)
            ));
        }
    }
    None
}

/// What a database is: everything but the descriptors themselves.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct DbMeta {
    pub version: u32,
    pub grid: TileGrid,
    /// Resolution the tiles were rendered at before the network's resize.
    pub tile_px: u32,
    /// Descriptor length D.
    pub dim: usize,
    /// Content hash of the model that made the descriptors.
    pub model_hash: String,
    /// The satellite source's own description.
    pub source: String,
    /// Grid indices (ascending) of the tiles the imagery covers less than
    /// half of (`SatelliteSource::coverage`): their descriptors describe
    /// blank pixels, so a match there means nothing, and `localize` gives a
    /// particle in one the likelihood of no information. Absent when every
    /// tile has imagery (files of fully covered areas are unchanged).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub blank: Vec<u32>,
    /// Descriptors per tile: the model's heading bins (each tile turned so
    /// that one of them faces up, `NetConfig::heading_bins`), 1 for a
    /// north-up model (left out of the file then, so its bytes are as
    /// before). Row `tile · turns + bin`.
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub turns: usize,
}

fn one() -> usize {
    1
}

fn is_one(n: &usize) -> bool {
    *n == 1
}

impl DbMeta {
    /// Descriptor rows: tiles × turns.
    pub fn rows(&self) -> usize {
        self.grid.len() * self.turns
    }
}

/// The share of a tile below which it counts as having no imagery.
pub const BLANK_BELOW: f64 = 0.5;

/// An open, memory-mapped database.
pub struct Database {
    path: PathBuf,
    meta: DbMeta,
    map: Mmap,
    start: usize,
    /// Per tile, whether it is blank (empty when none is).
    blank: Vec<bool>,
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> DbError + '_ {
    move |source| DbError::Io {
        path: path.display().to_string(),
        source,
    }
}

impl Database {
    pub fn open(path: &Path) -> Result<Self, DbError> {
        let p = path.display().to_string();
        let bad = |why: String| DbError::Format {
            path: p.clone(),
            why,
        };
        let file = std::fs::File::open(path).map_err(io(path))?;
        // SAFETY: the file is opened read-only and only read through the
        // map; a database is replaced by rename, never rewritten in place.
        let map = unsafe { Mmap::map(&file) }.map_err(io(path))?;
        if map.len() < 8 {
            return Err(bad("shorter than a safetensors header".into()));
        }
        let n = u64::from_le_bytes(map[..8].try_into().expect("8 bytes")) as usize;
        let header = map
            .get(8..8usize.saturating_add(n))
            .ok_or_else(|| bad(format!("header of {n} bytes runs past the end")))?;
        let header: serde_json::Value =
            serde_json::from_slice(header).map_err(|e| bad(format!("header: {e}")))?;
        let meta_text = header
            .get("__metadata__")
            .and_then(|m| m.get(META_KEY))
            .and_then(|v| v.as_str())
            .ok_or_else(|| bad(format!("no `{META_KEY}` metadata")))?;
        let meta: DbMeta =
            serde_json::from_str(meta_text).map_err(|e| bad(format!("`{META_KEY}`: {e}")))?;
        if meta.version != VERSION {
            return Err(bad(format!(
                "format version {} (this build reads {VERSION})",
                meta.version
            )));
        }
        let t = header
            .get(DESCRIPTORS)
            .ok_or_else(|| bad(format!("no `{DESCRIPTORS}` tensor")))?;
        if meta.turns == 0 || meta.turns > 360 {
            return Err(bad(format!("{} turns per tile: 1 to 360", meta.turns)));
        }
        let want_shape = serde_json::json!([meta.rows(), meta.dim]);
        if t.get("dtype") != Some(&serde_json::json!("F32")) || t.get("shape") != Some(&want_shape)
        {
            return Err(bad(format!(
                "`{DESCRIPTORS}` is {t}, expected F32 of shape {want_shape}"
            )));
        }
        let offsets = t
            .get("data_offsets")
            .and_then(|o| o.as_array())
            .and_then(|o| Some((o.first()?.as_u64()?, o.get(1)?.as_u64()?)))
            .ok_or_else(|| bad("`data_offsets` missing".into()))?;
        let start = 8 + n + offsets.0 as usize;
        let len = 4 * meta.rows() * meta.dim;
        if offsets.1 - offsets.0 != len as u64 || start + len > map.len() {
            return Err(bad(format!(
                "descriptor data ({} bytes at {start}) do not fit the file ({} bytes)",
                len,
                map.len()
            )));
        }
        if !start.is_multiple_of(4) {
            return Err(bad("descriptor data are not 4-byte aligned".into()));
        }
        let mut blank = Vec::new();
        if !meta.blank.is_empty() {
            blank = vec![false; meta.grid.len()];
            for &i in &meta.blank {
                *blank
                    .get_mut(i as usize)
                    .ok_or_else(|| bad(format!("blank tile {i} is outside the grid")))? = true;
            }
        }
        let db = Self {
            path: path.to_path_buf(),
            meta,
            map,
            start,
            blank,
        };
        // A few milliseconds per thousand tiles: damage is found here, not
        // as a silently wrong likelihood.
        if let Some(why) = unsound_descriptor(db.descriptors(), db.meta.dim, db.meta.turns, 0) {
            return Err(bad(why));
        }
        Ok(db)
    }

    pub fn meta(&self) -> &DbMeta {
        &self.meta
    }

    pub fn grid(&self) -> &TileGrid {
        &self.meta.grid
    }

    pub fn len(&self) -> usize {
        self.meta.grid.len()
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// All descriptors, row-major [tiles × turns × D].
    pub fn descriptors(&self) -> &[f32] {
        let bytes = &self.map[self.start..self.start + 4 * self.meta.rows() * self.meta.dim];
        // SAFETY: f32 has no invalid bit patterns; `open` checked the
        // range. `align_to` hands back only the aligned middle.
        let (pre, floats, post) = unsafe { bytes.align_to::<f32>() };
        assert!(pre.is_empty() && post.is_empty(), "mmap is page-aligned");
        floats
    }

    /// The descriptor of tile `index` (grid index order), north-up or in
    /// its first turn.
    pub fn descriptor(&self, index: usize) -> Option<&[f32]> {
        self.row(index * self.meta.turns)
    }

    /// Descriptor row `row`: tile `row / turns` in turn `row % turns`.
    pub fn row(&self, row: usize) -> Option<&[f32]> {
        let d = self.meta.dim;
        self.descriptors().get(row * d..(row + 1) * d)
    }

    /// Whether tile `index` had imagery when the database was built (see
    /// [`DbMeta::blank`]).
    pub fn has_imagery(&self, index: usize) -> bool {
        !self.blank.get(index).copied().unwrap_or(false)
    }

    /// Refuses a model other than the one the database was built with.
    pub fn check_model(&self, model: &Model) -> Result<(), DbError> {
        let hash = model.hash();
        if hash != self.meta.model_hash {
            return Err(DbError::OtherModel {
                path: self.path.display().to_string(),
                built_by: self.meta.model_hash.clone(),
                model: hash,
            });
        }
        check_tile_side(&self.path, self.grid(), model)
    }
}

/// Refuses tiles of a side other than the one `model` was trained on (a
/// model file that records none was trained on 60 m tiles, but says
/// nothing, so any side passes).
fn check_tile_side(path: &Path, grid: &TileGrid, model: &Model) -> Result<(), DbError> {
    match model.tiling {
        Some(t) if t.side != grid.tile_side() => Err(DbError::OtherTileSide {
            path: path.display().to_string(),
            tile_side: grid.tile_side(),
            trained: t.side,
        }),
        _ => Ok(()),
    }
}

/// How a build batches its work.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BuildOptions {
    /// Tile images are rendered at `tile_px × tile_px`.
    pub tile_px: u32,
    /// Tiles per network batch, and per resumable piece.
    pub batch: usize,
}

/// Progress of a build: tiles done (including resumed ones) of the total.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Progress {
    pub done: usize,
    pub total: usize,
    /// Tiles found done from an interrupted build.
    pub resumed: usize,
}

#[derive(Debug, Serialize, Deserialize, PartialEq)]
struct PartialMeta {
    meta: DbMeta,
    batch: usize,
}

fn partial_dir(path: &Path) -> PathBuf {
    let mut name = path.file_name().unwrap_or_default().to_os_string();
    name.push(".partial");
    path.with_file_name(name)
}

/// Builds (or finishes building) the database of `grid` at `path`.
/// The database at `path` if it opens and is what [`build`] would write
/// there from these arguments (same model, grid, tile size and source):
/// what a repeated run reuses instead of building again. `None` otherwise.
pub fn built(
    path: &Path,
    model: &Model,
    source: &dyn SatelliteSource,
    grid: &TileGrid,
    tile_px: u32,
) -> Option<Database> {
    let db = Database::open(path).ok()?;
    let meta = db.meta();
    let same = db.check_model(model).is_ok()
        && meta.grid == *grid
        && meta.tile_px == tile_px
        && meta.source == source.describe();
    same.then_some(db)
}

pub fn build(
    path: &Path,
    model: &Model,
    source: &mut dyn SatelliteSource,
    grid: TileGrid,
    options: BuildOptions,
    mut progress: impl FnMut(Progress),
) -> Result<Database, DbError> {
    check_tile_side(path, &grid, model)?;
    let c = &model.config;
    let meta = DbMeta {
        version: VERSION,
        grid,
        tile_px: options.tile_px,
        dim: model.descriptor_len(),
        model_hash: model.hash(),
        source: source.describe(),
        turns: c.turns(),
        blank: grid
            .tiles()
            .enumerate()
            .filter(|(_, t)| source.coverage(&grid, *t).is_some_and(|c| c < BLANK_BELOW))
            .map(|(i, _)| i as u32)
            .collect(),
    };
    let batch = options.batch.max(1);
    let partial = partial_dir(path);
    let pm = PartialMeta {
        meta: meta.clone(),
        batch,
    };
    let meta_path = partial.join("meta.json");
    if meta_path.exists() {
        let text = std::fs::read(&meta_path).map_err(io(&meta_path))?;
        let found: Result<PartialMeta, _> = serde_json::from_slice(&text);
        if found.as_ref().ok() != Some(&pm) {
            return Err(DbError::OtherPartial {
                path: partial.display().to_string(),
                found: match found {
                    Ok(f) => format!(
                        "model {} over {} tiles from {}",
                        f.meta.model_hash,
                        f.meta.grid.len(),
                        f.meta.source
                    ),
                    Err(e) => format!("an unreadable meta.json: {e}"),
                },
            });
        }
    } else {
        std::fs::create_dir_all(&partial).map_err(io(&partial))?;
        write_atomic(
            &meta_path,
            &serde_json::to_vec_pretty(&pm).expect("meta serializes"),
        )?;
    }
    // One build at a time per output: a second one would race this one's
    // batches and its final rename. The lock goes with the process.
    let lock_path = partial.join("lock");
    let lock = std::fs::File::create(&lock_path).map_err(io(&lock_path))?;
    match lock.try_lock() {
        Ok(()) => {}
        Err(std::fs::TryLockError::WouldBlock) => {
            return Err(DbError::Busy {
                path: path.display().to_string(),
                lock: lock_path.display().to_string(),
            })
        }
        Err(std::fs::TryLockError::Error(e)) => return Err(io(&lock_path)(e)),
    }
    let ups = c.turn_ups();
    let total = grid.len();
    let chunks = total.div_ceil(batch);
    let chunk_path = |k: usize| partial.join(format!("batch-{k:07}.f32"));
    let sum_path = |k: usize| partial.join(format!("batch-{k:07}.fnv"));
    let rows_of = |k: usize| batch.min(total - k * batch);
    // A finished batch is trusted only if it is whole, matches the checksum
    // written beside it (which also names its place: a batch moved to
    // another's name fails) and is sound; anything else is computed again.
    let sound = |k: usize| -> Result<bool, DbError> {
        let (file, sum) = (chunk_path(k), sum_path(k));
        if !file.exists() || !sum.exists() {
            return Ok(false);
        }
        let bytes = std::fs::read(&file).map_err(io(&file))?;
        if bytes.len() != 4 * rows_of(k) * meta.turns * meta.dim {
            return Ok(false);
        }
        let recorded = std::fs::read_to_string(&sum).map_err(io(&sum))?;
        if recorded.trim() != batch_checksum(k, &bytes) {
            return Ok(false);
        }
        let values: Vec<f32> = bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes(b.try_into().expect("4 bytes")))
            .collect();
        Ok(unsound_descriptor(&values, meta.dim, meta.turns, k * batch * meta.turns).is_none())
    };
    let mut finished = vec![false; chunks];
    for (k, f) in finished.iter_mut().enumerate() {
        *f = sound(k)?;
    }
    let resumed = (0..chunks)
        .filter(|&k| finished[k])
        .map(rows_of)
        .sum::<usize>();
    let mut done = resumed;
    progress(Progress {
        done,
        total,
        resumed,
    });
    for k in (0..chunks).filter(|&k| !finished[k]) {
        let file = chunk_path(k);
        let range = k * batch..((k + 1) * batch).min(total);
        let mut images: Vec<RgbImage> = Vec::with_capacity(range.len() * meta.turns);
        for i in range.clone() {
            let tile = grid.tile(i).expect("index inside the grid");
            let turned = if ups.is_empty() {
                source.tile(&grid, tile, options.tile_px).map(|t| vec![t])
            } else {
                source.turned_tiles(&grid, tile, options.tile_px, &ups)
            };
            images.extend(turned.map_err(|e| DbError::Source {
                index: i,
                col: tile.col,
                row: tile.row,
                source: e,
            })?);
        }
        let refs: Vec<&RgbImage> = images.iter().collect();
        let values = model.tile_descriptors(&refs);
        if let Some(why) =
            unsound_descriptor(&values, meta.dim, meta.turns, range.start * meta.turns)
        {
            return Err(DbError::Format {
                path: path.display().to_string(),
                why: format!("the model gave an unusable descriptor, not written: {why}"),
            });
        }
        let bytes: Vec<u8> = values.iter().flat_map(|v| v.to_le_bytes()).collect();
        write_atomic(&file, &bytes)?;
        write_atomic(&sum_path(k), batch_checksum(k, &bytes).as_bytes())?;
        done += range.len();
        progress(Progress {
            done,
            total,
            resumed,
        });
    }
    let db = assemble(path, &meta, &partial, chunks, chunk_path)?;
    std::fs::remove_dir_all(&partial).map_err(io(&partial))?;
    drop(lock);
    Ok(db)
}

/// FNV-1a (64 bits, as 16 hex digits) over a batch's index and bytes.
fn batch_checksum(k: usize, bytes: &[u8]) -> String {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in (k as u64).to_le_bytes().iter().chain(bytes) {
        h ^= u64::from(*b);
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

/// Writes the database from its batches, opens (and so checks) it, and only
/// then moves it to `path`.
fn assemble(
    path: &Path,
    meta: &DbMeta,
    partial: &Path,
    chunks: usize,
    chunk_path: impl Fn(usize) -> PathBuf,
) -> Result<Database, DbError> {
    let mut metadata = BTreeMap::new();
    metadata.insert(
        META_KEY.to_string(),
        serde_json::to_string(meta).expect("meta serializes"),
    );
    let shape = [meta.rows(), meta.dim];
    let header = rewag_net::weights::safetensors_header(&[(DESCRIPTORS, &shape)], &metadata);
    let tmp = partial.join("assembled.safetensors");
    let mut out = std::io::BufWriter::new(std::fs::File::create(&tmp).map_err(io(&tmp))?);
    out.write_all(&header).map_err(io(&tmp))?;
    for k in 0..chunks {
        let file = chunk_path(k);
        let mut f = std::fs::File::open(&file).map_err(io(&file))?;
        std::io::copy(&mut f, &mut out).map_err(io(&file))?;
    }
    let f = out.into_inner().map_err(|e| DbError::Io {
        path: tmp.display().to_string(),
        source: e.into_error(),
    })?;
    f.sync_all().map_err(io(&tmp))?;
    // Whole and sound before it replaces anything. The map stays valid
    // across the rename (the same file under another name).
    let mut db = Database::open(&tmp)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(io(dir))?;
    }
    std::fs::rename(&tmp, path).map_err(io(path))?;
    db.path = path.to_path_buf();
    Ok(db)
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), DbError> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}
