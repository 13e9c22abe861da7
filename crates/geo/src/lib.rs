//! Geometry for rewag: where things are, in every frame the pipeline uses.
//!
//! The conventions are those of `DESIGN.md` §2, kept in one place:
//!
//! * geodetic input and output is WGS84 latitude/longitude in degrees ([`LatLon`]);
//! * inside the system everything is metres in a local ENU tangent plane
//!   ([`LocalFrame`], [`Enu`]: x = east, y = north);
//! * satellite imagery is north-up Web Mercator ([`mercator`]);
//! * a heading is an azimuth clockwise from north ([`heading`]);
//! * the search area ([`SearchArea`]) is cut into square tiles ([`TileGrid`]),
//!   on a stride that defaults to their side (no overlap, as in the paper),
//!   and a position is a tile plus a normalized offset δ ∈ [−½, ½]².
//!
//! ```
//! use rewag_geo::{LatLon, SearchArea, TileGrid};
//!
//! // A 1.2 km × 0.6 km area around a point in Chicago, cut into 60 m tiles.
//! let origin = LatLon::new(41.8781, -87.6298).unwrap();
//! let area = SearchArea::around(origin, 1200.0, 600.0).unwrap();
//! let grid = TileGrid::new(area, 60.0).unwrap();
//! assert_eq!((grid.cols(), grid.rows()), (20, 10));
//!
//! // A place 100 m east and 40 m north of the origin …
//! let p = area.frame().to_enu(LatLon::new(41.87846, -87.62860).unwrap());
//! let loc = grid.locate(p).expect("inside the area");
//! // … lies in one tile, at an offset inside it, and maps back exactly.
//! let back = grid.position(loc.tile, loc.offset);
//! assert!((back.x - p.x).abs() < 1e-9 && (back.y - p.y).abs() < 1e-9);
//! // Outside the area there is no tile, never a wrong one.
//! assert!(grid.locate(rewag_geo::Enu::new(5000.0, 0.0)).is_none());
//! ```

mod area;
mod error;
mod grid;
pub mod heading;
pub mod mercator;
mod odometry;
mod wgs84;

pub use area::SearchArea;
pub use error::GeoError;
pub use grid::{Offset, TileGrid, TileId, TileLocation, Tiling};
pub use odometry::{Odometry, VehicleMotion};
pub use wgs84::{Ecef, Enu, LatLon, LocalFrame};
