//! The synthetic city: rewag's embedded stand-in for real cross-view data
//! (`DESIGN.md` §6).
//!
//! A [`City`] is deterministic from its seed and generated lazily: only its
//! street lines live in memory, and the buildings and trees of any block are
//! regenerated on demand, so a 15 km city costs a few kilobytes until
//! something is rendered. It renders north-up overhead imagery (satellite
//! tiles) with shadows, street-level pinhole views and equirectangular
//! panoramas in three lighting conditions, drives along its roads with
//! noisy odometry and compass, and exports itself in the real datasets'
//! formats so that the real loaders run on it.
//!
//! ```
//! use rewag_world::{City, CityConfig, Condition, Style, DriveConfig};
//! use rewag_geo::TileGrid;
//!
//! let city = City::new(CityConfig { seed: 7, style: Style::Grid, size: 1000.0, origin: None }).unwrap();
//! let grid = TileGrid::new(*city.area(), 60.0).unwrap();
//! let drive = city.drive(DriveConfig { frames: 3, ..DriveConfig::default() }).unwrap();
//! let pose = drive.frames[1].truth;
//! let tile = grid.locate(pose.position).unwrap().tile;
//! let sat = city.tile(&grid, tile, 64, Condition::Sunny);
//! let view = city.view(&rewag_world::Camera::street(pose.position, pose.heading, 90.0, 64, 32), Condition::Overcast);
//! assert_eq!((sat.width(), view.width(), view.height()), (64, 64, 32));
//! ```

mod blocks;
pub mod condition;
pub mod drive;
pub mod export;
pub mod ground;
pub mod hash;
pub mod layout;
pub mod orthophoto;
pub mod overhead;
mod palette;
mod raster;
pub mod surface;

pub use condition::{Condition, Lighting};
pub use drive::{Drive, DriveConfig, Frame, Pose};
pub use ground::{Camera, GroundRenderer};
pub use layout::{Plan, Style};
pub use orthophoto::Orthophoto;
pub use overhead::{OverheadRenderer, OverheadView};

use image::RgbImage;
use rewag_geo::{Enu, LatLon, LocalFrame, SearchArea, TileGrid, TileId};
use serde::{Deserialize, Serialize};

/// What city to build.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CityConfig {
    pub seed: u64,
    pub style: Style,
    /// Side of the square city, metres (200 m … 20 km).
    pub size: f64,
    /// Geodetic position of the city centre; Chicago's Loop for grid
    /// cities, Boston for organic ones when `None`.
    pub origin: Option<LatLon>,
}

impl Default for CityConfig {
    fn default() -> Self {
        Self {
            seed: 7,
            style: Style::Grid,
            size: 4000.0,
            origin: None,
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum WorldError {
    #[error("city size {0} m is outside 200 m … 20 km")]
    Size(f64),
    #[error(transparent)]
    Drive(#[from] drive::DriveError),
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {source}")]
    Image {
        path: String,
        source: image::ImageError,
    },
    #[error(transparent)]
    Geo(#[from] rewag_geo::GeoError),
}

/// A procedural city placed on the Earth.
#[derive(Debug, Clone)]
pub struct City {
    config: CityConfig,
    plan: Plan,
    area: SearchArea,
    /// The overhead image kept by [`City::keep_orthophoto`], shared by the
    /// city's clones.
    orthophoto: Option<std::sync::Arc<Orthophoto>>,
}

impl Camera {
    /// A level street camera 2 m above the road; heading and FOV in
    /// radians and degrees as named.
    pub fn street(position: Enu, heading: f64, hfov_deg: f64, width: u32, height: u32) -> Self {
        Self {
            position,
            height: 2.0,
            heading,
            pitch: 0.0,
            hfov: hfov_deg
                .clamp(30.0, 180.0)
                .to_radians()
                .min(std::f64::consts::PI - 1e-3),
            width,
            height_px: height,
        }
    }
}

impl City {
    pub fn new(config: CityConfig) -> Result<Self, WorldError> {
        if !(200.0..=20_000.0).contains(&config.size) {
            return Err(WorldError::Size(config.size));
        }
        let origin = match (config.origin, config.style) {
            (Some(o), _) => o,
            (None, Style::Grid) => LatLon::new(41.8781, -87.6298)?,
            (None, Style::Organic) => LatLon::new(42.3601, -71.0589)?,
        };
        let area = SearchArea::around(origin, config.size, config.size)?;
        Ok(Self {
            config,
            plan: Plan::new(config.seed, config.style, config.size),
            area,
            orthophoto: None,
        })
    }

    /// Renders the whole city (and `side` metres around it) once at the
    /// resolution of `px`-pixel squares of `side` metres in `condition`
    /// and keeps it: [`Self::square`] and [`Self::square_for_turns`] then
    /// cut squares centred on its pixel grid ([`Self::snap_tile_centre`])
    /// instead of rendering them. For training, which draws a tile per
    /// example: at 120 m / 64 px, under half a second of one core and
    /// 9 MB (3 bytes a pixel) for a 3 km city.
    pub fn keep_orthophoto(&mut self, side: f64, px: u32, condition: Condition) {
        let mpp = side / f64::from(px);
        let half = self.config.size / 2.0 + side;
        let side_px = (2.0 * half / mpp).ceil() as u32;
        self.orthophoto = Some(std::sync::Arc::new(Orthophoto::render(
            &self.plan, -half, half, mpp, side_px, condition,
        )));
    }

    /// The kept orthophoto at the resolution of `px`-pixel squares of
    /// `side` metres, if there is one.
    fn orthophoto_at(&self, side: f64, px: u32) -> Option<&Orthophoto> {
        self.orthophoto
            .as_deref()
            .filter(|o| (o.metres_per_pixel() - side / f64::from(px)).abs() < 1e-12)
    }

    /// [`Self::orthophoto_at`], kept in `condition`.
    fn orthophoto_for(&self, side: f64, px: u32, condition: Condition) -> Option<&Orthophoto> {
        self.orthophoto_at(side, px)
            .filter(|o| o.condition() == condition)
    }

    /// The point nearest `centre` where a `px`-pixel square of `side`
    /// metres is cut from the kept orthophoto rather than rendered (within
    /// half a pixel each axis); `centre` itself without a matching one.
    pub fn snap_tile_centre(&self, centre: Enu, side: f64, px: u32) -> Enu {
        self.orthophoto_at(side, px)
            .map_or(centre, |o| o.snap(centre, px))
    }

    pub fn config(&self) -> &CityConfig {
        &self.config
    }
    pub fn plan(&self) -> &Plan {
        &self.plan
    }
    /// The city's square, centred on its origin.
    pub fn area(&self) -> &SearchArea {
        &self.area
    }
    pub fn frame(&self) -> &LocalFrame {
        self.area.frame()
    }

    /// An overhead (satellite) image of any window.
    pub fn overhead(&self, view: &OverheadView, condition: Condition) -> RgbImage {
        overhead::render(&self.plan, view, &condition.lighting())
    }

    /// The overhead image of one tile of a grid, `px` pixels square.
    pub fn tile(&self, grid: &TileGrid, tile: TileId, px: u32, condition: Condition) -> RgbImage {
        self.square(grid.centre(tile), grid.tile_side(), px, condition)
    }

    /// The overhead image of the square of `side` metres centred at
    /// `centre`, `px` pixels square: a tile anywhere, on a grid or not.
    pub fn square(&self, centre: Enu, side: f64, px: u32, condition: Condition) -> RgbImage {
        if let Some(cut) = self
            .orthophoto_for(side, px, condition)
            .and_then(|o| o.cut(centre, px))
        {
            return cut;
        }
        let view = OverheadView {
            centre,
            metres_per_pixel: side / f64::from(px),
            width: px,
            height: px,
        };
        self.overhead(&view, condition)
    }

    /// The square of [`Self::square`] once per heading of `ups` (radians
    /// clockwise from north), each turned so that its heading faces the top
    /// (`DESIGN.md` §3, heading bins): one render of a square wide enough
    /// for every turn's corners, resampled per turn.
    pub fn squares_turned(
        &self,
        centre: Enu,
        side: f64,
        px: u32,
        ups: &[f64],
        condition: Condition,
    ) -> Vec<RgbImage> {
        let wide = self.square_for_turns(centre, side, px, condition);
        ups.iter().map(|&up| turn_square(&wide, px, up)).collect()
    }

    /// The one render [`Self::squares_turned`] resamples: the square of
    /// [`Self::square`] with a margin wide enough for every turn's corners.
    /// Keep it to turn the same square again later ([`turn_square`])
    /// without rendering it again.
    pub fn square_for_turns(
        &self,
        centre: Enu,
        side: f64,
        px: u32,
        condition: Condition,
    ) -> RgbImage {
        // Whole pixels of margin keep the grid of turn 0 on the render's.
        let margin = (f64::from(px) * (std::f64::consts::SQRT_2 - 1.0) / 2.0).ceil() as u32 + 1;
        let wide = px + 2 * margin;
        if let Some(cut) = self
            .orthophoto_for(side, px, condition)
            .and_then(|o| o.cut(centre, wide))
        {
            return cut;
        }
        let view = OverheadView {
            centre,
            metres_per_pixel: side / f64::from(px),
            width: wide,
            height: wide,
        };
        self.overhead(&view, condition)
    }

    /// A pinhole street view.
    pub fn view(&self, camera: &Camera, condition: Condition) -> RgbImage {
        self.view_lit(camera, &condition.lighting())
    }

    /// A pinhole street view under any light (e.g. a condition's with the
    /// sun moved: [`Lighting::with_sun`]).
    pub fn view_lit(&self, camera: &Camera, light: &Lighting) -> RgbImage {
        GroundRenderer::default().view(&self.plan, camera, light)
    }

    /// An equirectangular panorama 2 m above `position`.
    pub fn panorama(
        &self,
        position: Enu,
        width: u32,
        height: u32,
        condition: Condition,
    ) -> RgbImage {
        GroundRenderer::default().panorama(
            &self.plan,
            position,
            2.0,
            width,
            height,
            &condition.lighting(),
        )
    }

    /// A drive along the city's roads.
    pub fn drive(&self, config: DriveConfig) -> Result<Drive, WorldError> {
        Ok(drive::drive(&self.plan, config)?)
    }

    /// The whole city (or a window of it) at a coarse resolution, rendered in
    /// pieces so that memory stays bounded for any city size.
    pub fn overview(&self, px: u32, condition: Condition) -> RgbImage {
        let half = self.config.size / 2.0;
        let mpp = self.config.size / f64::from(px);
        Orthophoto::render(&self.plan, -half, half, mpp, px, condition).into_image()
    }
}

/// A square of [`City::square_for_turns`] (made for `px` pixels) turned so
/// that the heading `up` (radians clockwise from north) faces its top:
/// exactly the image [`City::squares_turned`] gives for that heading.
pub fn turn_square(wide: &RgbImage, px: u32, up: f64) -> RgbImage {
    raster::turned(wide, px, up)
}
