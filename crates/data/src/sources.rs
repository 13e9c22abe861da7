//! Satellite sources behind one interface: a north-up image of any tile of
//! a tile grid at a requested size (`DESIGN.md` §7).
//!
//! Every source maps each output pixel centre (ENU → WGS84) into its own
//! imagery and samples it bilinearly, so tiles are mosaicked across the
//! source's own tile or image borders. Latitude/longitude are computed
//! exactly at the tile's corners and interpolated inside it (under a
//! millimetre of error over a 60 m tile).

use crate::crop::{bilinear, bilinear_with};
use crate::error::DataError;
use crate::geotiff::GeoTiff;
use crate::vigor::{metres_per_pixel, parse_satellite_name};
use image::RgbImage;
use rewag_geo::mercator::{to_world_pixel, WorldPixel, TILE_SIZE};
use rewag_geo::{Enu, LatLon, TileGrid, TileId};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

pub trait SatelliteSource {
    /// What and where the imagery is, for database metadata.
    fn describe(&self) -> String;
    /// The tile as a `px × px` north-up image.
    fn tile(&mut self, grid: &TileGrid, tile: TileId, px: u32) -> Result<RgbImage, DataError>;
    /// The share (0…1) of the tile the imagery covers, measured on a 5 × 5
    /// grid of points; `None` where the source cannot tell (it then serves
    /// every tile or fails on it).
    fn coverage(&self, _grid: &TileGrid, _tile: TileId) -> Option<f64> {
        None
    }
    /// The tile once per heading of `ups` (radians clockwise from north),
    /// each turned so that its heading faces the top: for models with
    /// heading bins (`NetConfig::heading_bins`). A source that cannot
    /// turn its imagery says so.
    fn turned_tiles(
        &mut self,
        _grid: &TileGrid,
        _tile: TileId,
        _px: u32,
        _ups: &[f64],
    ) -> Result<Vec<RgbImage>, DataError> {
        Err(DataError::file(
            Path::new(&self.describe()),
            "this imagery cannot be turned for a model with heading bins; use a GeoTIFF, XYZ tiles or a north-up model".to_string(),
        ))
    }
}

/// How much of a grid a source covers, tile by tile.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Coverage {
    pub full: usize,
    pub partial: usize,
    pub none: usize,
    /// Tiles the source cannot tell about.
    pub unknown: usize,
}

/// Counts the tiles of `grid` that `source` covers fully, partly or not
/// at all: a raster that misses the area gives blank tiles, and blank
/// tiles give identical descriptors that match nothing.
pub fn coverage(source: &dyn SatelliteSource, grid: &TileGrid) -> Coverage {
    let mut c = Coverage::default();
    for t in grid.tiles() {
        match source.coverage(grid, t) {
            None => c.unknown += 1,
            Some(f) if f >= 1.0 => c.full += 1,
            Some(f) if f > 0.0 => c.partial += 1,
            Some(_) => c.none += 1,
        }
    }
    c
}

/// The share of `n × n` points over the tile (cell centres) for which
/// `inside` holds.
fn share_inside(grid: &TileGrid, tile: TileId, n: usize, inside: impl Fn(LatLon) -> bool) -> f64 {
    let c = grid.centre(tile);
    let side = grid.tile_side();
    let mut hits = 0;
    for i in 0..n {
        for j in 0..n {
            let dx = ((i as f64 + 0.5) / n as f64 - 0.5) * side;
            let dy = ((j as f64 + 0.5) / n as f64 - 0.5) * side;
            hits += usize::from(inside(grid.frame().to_latlon(Enu::new(c.x + dx, c.y + dy))));
        }
    }
    hits as f64 / (n * n) as f64
}

/// Fills a tile image by sampling a function of latitude/longitude; `None`
/// leaves a pixel black.
pub fn render(
    grid: &TileGrid,
    tile: TileId,
    px: u32,
    mut sample: impl FnMut(LatLon) -> Result<Option<[u8; 3]>, DataError>,
) -> Result<RgbImage, DataError> {
    let c = grid.centre(tile);
    let h = grid.tile_side() / 2.0;
    let f = grid.frame();
    let corner = |dx: f64, dy: f64| f.to_latlon(Enu::new(c.x + dx, c.y + dy));
    let (nw, ne, sw, se) = (corner(-h, h), corner(h, h), corner(-h, -h), corner(h, -h));
    let mut img = RgbImage::new(px, px);
    for r in 0..px {
        let v = (f64::from(r) + 0.5) / f64::from(px);
        for col in 0..px {
            let u = (f64::from(col) + 0.5) / f64::from(px);
            let lerp = |a: f64, b: f64, c: f64, d: f64| {
                (a * (1.0 - u) + b * u) * (1.0 - v) + (c * (1.0 - u) + d * u) * v
            };
            let p = LatLon {
                lat: lerp(nw.lat, ne.lat, sw.lat, se.lat),
                lon: lerp(nw.lon, ne.lon, sw.lon, se.lon),
            };
            if let Some(rgb) = sample(p)? {
                img.put_pixel(col, r, image::Rgb(rgb));
            }
        }
    }
    Ok(img)
}

/// [`render`] for each heading of `ups`: the tile turned so that the
/// heading faces its top, each pixel sampled where it falls on the ground.
pub fn render_turned(
    grid: &TileGrid,
    tile: TileId,
    px: u32,
    ups: &[f64],
    mut sample: impl FnMut(LatLon) -> Result<Option<[u8; 3]>, DataError>,
) -> Result<Vec<RgbImage>, DataError> {
    let c = grid.centre(tile);
    let mpp = grid.tile_side() / f64::from(px);
    let half = f64::from(px) / 2.0;
    let f = grid.frame();
    ups.iter()
        .map(|&up| {
            let mut img = RgbImage::new(px, px);
            for r in 0..px {
                for col in 0..px {
                    let (e, n) = rewag_geo::heading::from_turned(
                        up,
                        (f64::from(col) + 0.5 - half) * mpp,
                        (half - f64::from(r) - 0.5) * mpp,
                    );
                    let p = Enu::new(c.x + e, c.y + n);
                    if let Some(rgb) = sample(f.to_latlon(p))? {
                        img.put_pixel(col, r, image::Rgb(rgb));
                    }
                }
            }
            Ok(img)
        })
        .collect()
}

fn load_png(path: &Path) -> Result<RgbImage, DataError> {
    Ok(image::open(path)
        .map_err(|source| DataError::Image {
            path: path.to_path_buf(),
            source,
        })?
        .to_rgb8())
}

/// A folder of VIGOR satellite images (`satellite_<lat>_<lon>.png`, 640 px
/// at zoom 20, named by centre).
pub struct VigorTiles {
    dir: PathBuf,
    zoom: u32,
    images: Vec<(PathBuf, LatLon, WorldPixel)>,
    cache: HashMap<usize, RgbImage>,
}

impl VigorTiles {
    pub fn open(dir: &Path) -> Result<Self, DataError> {
        let mut images = Vec::new();
        for e in std::fs::read_dir(dir).map_err(DataError::io(dir))? {
            let e = e.map_err(DataError::io(dir))?;
            let name = e.file_name().to_string_lossy().into_owned();
            if name.starts_with("satellite_") && name.ends_with(".png") {
                let c =
                    parse_satellite_name(&name).map_err(|why| DataError::file(&e.path(), why))?;
                let w =
                    to_world_pixel(c, 20).map_err(|g| DataError::file(&e.path(), g.to_string()))?;
                images.push((e.path(), c, w));
            }
        }
        images.sort_by(|a, b| a.0.cmp(&b.0));
        if images.is_empty() {
            return Err(DataError::file(dir, "no satellite_<lat>_<lon>.png images"));
        }
        Ok(Self {
            dir: dir.to_path_buf(),
            zoom: 20,
            images,
            cache: HashMap::new(),
        })
    }

    /// Metres per pixel of these images at their latitude.
    pub fn metres_per_pixel(&self, city: &str) -> f64 {
        metres_per_pixel(city, self.images[0].1.lat)
    }
}

impl SatelliteSource for VigorTiles {
    fn describe(&self) -> String {
        format!(
            "vigor:{} ({} images, zoom {})",
            self.dir.display(),
            self.images.len(),
            self.zoom
        )
    }

    fn tile(&mut self, grid: &TileGrid, tile: TileId, px: u32) -> Result<RgbImage, DataError> {
        // Candidates: images whose centre is within a tile side + 640 px of the tile.
        let centre = to_world_pixel(grid.centre_latlon(tile), self.zoom)
            .map_err(|g| DataError::file(&self.dir, g.to_string()))?;
        let reach = 640.0 + grid.tile_side() / 0.05;
        let near: Vec<usize> = (0..self.images.len())
            .filter(|&i| {
                (self.images[i].2.x - centre.x).abs() < reach
                    && (self.images[i].2.y - centre.y).abs() < reach
            })
            .collect();
        let (images, cache, zoom) = (&self.images, &mut self.cache, self.zoom);
        render(grid, tile, px, |p| {
            let w = to_world_pixel(p, zoom)
                .map_err(|g| DataError::file(Path::new("."), g.to_string()))?;
            // The image whose centre is nearest (in pixels) and that contains p.
            let best = near
                .iter()
                .copied()
                .filter(|&i| {
                    (w.x - images[i].2.x).abs() < 320.0 && (w.y - images[i].2.y).abs() < 320.0
                })
                .min_by(|&a, &b| {
                    let d = |i: usize| (w.x - images[i].2.x).abs().max((w.y - images[i].2.y).abs());
                    d(a).total_cmp(&d(b))
                });
            let Some(i) = best else { return Ok(None) };
            if !cache.contains_key(&i) {
                if cache.len() > 64 {
                    cache.clear();
                }
                cache.insert(i, load_png(&images[i].0)?);
            }
            let img = &cache[&i];
            let (sx, sy) = (
                f64::from(img.width()) / 640.0,
                f64::from(img.height()) / 640.0,
            );
            let (x, y) = (
                (w.x - images[i].2.x + 320.0) * sx - 0.5,
                (w.y - images[i].2.y + 320.0) * sy - 0.5,
            );
            Ok(Some(bilinear(img, x, y, false)))
        })
    }
}

/// A slippy-map folder `z/x/y.png` at one zoom.
pub struct XyzTiles {
    root: PathBuf,
    zoom: u32,
    cache: HashMap<(u32, u32), RgbImage>,
}

impl XyzTiles {
    pub fn open(root: &Path, zoom: u32) -> Result<Self, DataError> {
        let z = root.join(zoom.to_string());
        if !z.is_dir() {
            return Err(DataError::file(
                &z,
                format!("no zoom-{zoom} folder in the XYZ tree"),
            ));
        }
        Ok(Self {
            root: root.to_path_buf(),
            zoom,
            cache: HashMap::new(),
        })
    }

    fn world_pixel(&mut self, x: i64, y: i64) -> Result<[u8; 3], DataError> {
        let n = i64::from(TILE_SIZE);
        let count = 1i64 << self.zoom;
        let (tx, ty) = (
            x.div_euclid(n).rem_euclid(count) as u32,
            y.div_euclid(n).clamp(0, count - 1) as u32,
        );
        if !self.cache.contains_key(&(tx, ty)) {
            if self.cache.len() > 256 {
                self.cache.clear();
            }
            let path = self.root.join(format!("{}/{tx}/{ty}.png", self.zoom));
            if !path.exists() {
                return Err(DataError::file(
                    &path,
                    "missing XYZ tile (the search area reaches beyond the tiles on disk)",
                ));
            }
            let img = load_png(&path)?;
            if (img.width(), img.height()) != (TILE_SIZE, TILE_SIZE) {
                return Err(DataError::file(
                    &path,
                    format!(
                        "XYZ tiles are {TILE_SIZE}×{TILE_SIZE}, this is {}×{}",
                        img.width(),
                        img.height()
                    ),
                ));
            }
            self.cache.insert((tx, ty), img);
        }
        let img = &self.cache[&(tx, ty)];
        Ok(img
            .get_pixel(
                x.rem_euclid(n) as u32,
                y.clamp(0, count * n - 1).rem_euclid(n) as u32,
            )
            .0)
    }
}

impl SatelliteSource for XyzTiles {
    fn describe(&self) -> String {
        format!("xyz:{} (zoom {})", self.root.display(), self.zoom)
    }

    fn tile(&mut self, grid: &TileGrid, tile: TileId, px: u32) -> Result<RgbImage, DataError> {
        render(grid, tile, px, |p| self.sample(p))
    }

    fn turned_tiles(
        &mut self,
        grid: &TileGrid,
        tile: TileId,
        px: u32,
        ups: &[f64],
    ) -> Result<Vec<RgbImage>, DataError> {
        render_turned(grid, tile, px, ups, |p| self.sample(p))
    }
}

impl XyzTiles {
    /// The imagery at a point: bilinear across tile borders, pixel centres
    /// at +0.5.
    fn sample(&mut self, p: LatLon) -> Result<Option<[u8; 3]>, DataError> {
        let w = to_world_pixel(p, self.zoom)
            .map_err(|g| DataError::file(Path::new("xyz"), g.to_string()))?;
        bilinear_with(w.x - 0.5, w.y - 0.5, |x, y| self.world_pixel(x, y)).map(Some)
    }
}

/// A GeoTIFF orthophoto.
pub struct GeoTiffSource {
    pub tiff: GeoTiff,
}

impl SatelliteSource for GeoTiffSource {
    fn describe(&self) -> String {
        format!(
            "geotiff:{} (EPSG:{}, {}×{} px)",
            self.tiff.path.display(),
            self.tiff.crs.epsg(),
            self.tiff.width,
            self.tiff.height
        )
    }

    fn tile(&mut self, grid: &TileGrid, tile: TileId, px: u32) -> Result<RgbImage, DataError> {
        render(grid, tile, px, |p| Ok(self.sample(p)))
    }

    fn turned_tiles(
        &mut self,
        grid: &TileGrid,
        tile: TileId,
        px: u32,
        ups: &[f64],
    ) -> Result<Vec<RgbImage>, DataError> {
        render_turned(grid, tile, px, ups, |p| Ok(self.sample(p)))
    }

    fn coverage(&self, grid: &TileGrid, tile: TileId) -> Option<f64> {
        Some(share_inside(grid, tile, 5, |p| {
            let (col, row) = self.pixel(p);
            self.inside(col, row)
        }))
    }
}

impl GeoTiffSource {
    /// The raster's fractional pixel at a point.
    fn pixel(&self, p: LatLon) -> (f64, f64) {
        let (x, y) = self.tiff.crs.forward(p);
        self.tiff.pixel_of(x, y)
    }

    /// The raster at a point; None outside it.
    fn sample(&self, p: LatLon) -> Option<[u8; 3]> {
        let (col, row) = self.pixel(p);
        self.inside(col, row).then(|| self.tiff.sample(col, row))
    }

    fn inside(&self, col: f64, row: f64) -> bool {
        let t = &self.tiff;
        col >= -0.5 && row >= -0.5 && col < t.width as f64 - 0.5 && row < t.height as f64 - 0.5
    }
}

/// The synthetic city as a satellite source: its sunny overhead render
/// (the condition tiles are trained on). Its grids must be in the city's
/// own frame (`City::area`, `City::frame`).
#[cfg(feature = "synthetic")]
pub struct CitySource<'a> {
    pub city: &'a rewag_world::City,
}

#[cfg(feature = "synthetic")]
impl SatelliteSource for CitySource<'_> {
    fn describe(&self) -> String {
        let c = self.city.config();
        format!(
            "synthetic city: seed {}, {:?}, {} m square",
            c.seed, c.style, c.size
        )
    }

    fn tile(&mut self, grid: &TileGrid, tile: TileId, px: u32) -> Result<RgbImage, DataError> {
        Ok(self
            .city
            .tile(grid, tile, px, rewag_world::Condition::Sunny))
    }

    fn turned_tiles(
        &mut self,
        grid: &TileGrid,
        tile: TileId,
        px: u32,
        ups: &[f64],
    ) -> Result<Vec<RgbImage>, DataError> {
        let (centre, side) = (grid.centre(tile), grid.tile_side());
        Ok(self
            .city
            .squares_turned(centre, side, px, ups, rewag_world::Condition::Sunny))
    }
}
