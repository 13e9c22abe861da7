//! Web Mercator (EPSG:3857 as used by XYZ tiles and static-map services).
//!
//! At zoom `z` the world is `N = 256·2^z` pixels wide; world pixel (0, 0) is
//! the north-west corner (lon −180°, lat +85.05°). The formulas are those of
//! `DESIGN.md` §2; the sphere has WGS84's semi-major axis as its radius.

use crate::{GeoError, LatLon};
use serde::{Deserialize, Serialize};

/// Largest latitude Web Mercator covers (the world map is square).
pub const MAX_LATITUDE: f64 = 85.051_128_779_806_59;
/// Ground resolution at the equator at zoom 0, metres per pixel:
/// 2π·6378137 / 256.
pub const EQUATOR_METRES_PER_PIXEL_Z0: f64 =
    2.0 * std::f64::consts::PI * crate::wgs84::WGS84_A / TILE_SIZE as f64;
/// Pixels per XYZ tile side.
pub const TILE_SIZE: u32 = 256;
/// Highest zoom we accept; beyond it world pixels lose f64 precision.
pub const MAX_ZOOM: u32 = 30;

/// World size in pixels at a zoom level.
pub fn world_size(zoom: u32) -> Result<f64, GeoError> {
    if zoom > MAX_ZOOM {
        return Err(GeoError::Zoom(zoom));
    }
    Ok(f64::from(TILE_SIZE) * f64::from(2u32).powi(zoom as i32))
}

/// A position in world pixels at some zoom (x to the east, y to the south).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct WorldPixel {
    pub x: f64,
    pub y: f64,
}

/// Geodetic → world pixel at `zoom`.
pub fn to_world_pixel(p: LatLon, zoom: u32) -> Result<WorldPixel, GeoError> {
    if p.lat.abs() > MAX_LATITUDE {
        return Err(GeoError::MercatorLatitude(p.lat));
    }
    let n = world_size(zoom)?;
    let s = p.lat.to_radians().sin();
    let x = n * (p.lon + 180.0) / 360.0;
    let y = n * (0.5 - ((1.0 + s) / (1.0 - s)).ln() / (4.0 * std::f64::consts::PI));
    Ok(WorldPixel { x, y })
}

/// World pixel at `zoom` → geodetic. Pixels west or east of the world wrap.
pub fn from_world_pixel(px: WorldPixel, zoom: u32) -> Result<LatLon, GeoError> {
    let n = world_size(zoom)?;
    let mut lon = px.x / n * 360.0 - 180.0;
    if !(-180.0..=180.0).contains(&lon) {
        lon = (lon + 180.0).rem_euclid(360.0) - 180.0;
    }
    let m = std::f64::consts::PI * (1.0 - 2.0 * px.y / n);
    let lat = m.sinh().atan().to_degrees();
    LatLon::new(lat, lon)
}

/// Ground metres per pixel at latitude `lat` (degrees), `zoom` and a
/// static-map `scale` (1, or 2 for high-DPI images: twice the pixels over
/// the same ground).
pub fn metres_per_pixel(lat: f64, zoom: u32, scale: u32) -> Result<f64, GeoError> {
    if lat.abs() > MAX_LATITUDE || lat.is_nan() {
        return Err(GeoError::MercatorLatitude(lat));
    }
    let n = world_size(zoom)?;
    Ok(
        EQUATOR_METRES_PER_PIXEL_Z0 * f64::from(TILE_SIZE) / n * lat.to_radians().cos()
            / f64::from(scale.max(1)),
    )
}

/// One slippy-map tile `z/x/y` (x east from the antimeridian, y south from
/// the top of the world).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct XyzTile {
    pub z: u32,
    pub x: u32,
    pub y: u32,
}

impl XyzTile {
    /// The tile that contains `p` at `zoom`.
    pub fn containing(p: LatLon, zoom: u32) -> Result<Self, GeoError> {
        let px = to_world_pixel(p, zoom)?;
        let count = 1u64 << zoom;
        // A tile owns its west and north edges. A point on one, carried
        // through latitude and back, lands a few ulps of the world pixel to
        // either side (3e-8 px above the top edge at zoom 19–20): within
        // 1e-12 of the world's width of an edge (2.6e-4 px, 4e-5 m at zoom
        // 20) it is on the edge.
        let clamp = |v: f64| {
            let t = v / f64::from(TILE_SIZE);
            let edge = t.round();
            let t = if (t - edge).abs() < 1e-12 * count as f64 {
                edge
            } else {
                t
            };
            (t.floor().max(0.0) as u64).min(count - 1)
        };
        Ok(Self {
            z: zoom,
            x: clamp(px.x) as u32,
            y: clamp(px.y) as u32,
        })
    }

    /// World-pixel position of the tile's north-west corner.
    pub fn origin(&self) -> WorldPixel {
        WorldPixel {
            x: f64::from(self.x) * f64::from(TILE_SIZE),
            y: f64::from(self.y) * f64::from(TILE_SIZE),
        }
    }

    /// North-west and south-east corners.
    pub fn corners(&self) -> Result<(LatLon, LatLon), GeoError> {
        let nw = self.origin();
        let se = WorldPixel {
            x: nw.x + f64::from(TILE_SIZE),
            y: nw.y + f64::from(TILE_SIZE),
        };
        Ok((from_world_pixel(nw, self.z)?, from_world_pixel(se, self.z)?))
    }

    /// Path of this tile in an XYZ folder: `z/x/y.png`.
    pub fn path(&self) -> String {
        format!("{}/{}/{}.png", self.z, self.x, self.y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_tiles_own_corner_maps_to_the_tile() {
        // Issue #22: at zoom 19/20 the north-west corner came back about
        // 3e-8 px above the top edge for a fifth of the tiles.
        let mut checked = 0;
        for zoom in [12, 16, 17, 19, 20] {
            let centre = XyzTile::containing(LatLon::new(41.88, -87.63).unwrap(), zoom).unwrap();
            for dx in 0..30u32 {
                for dy in 0..30u32 {
                    let tile = XyzTile {
                        z: zoom,
                        x: (centre.x + dx).min((1 << zoom) - 1),
                        y: (centre.y + dy).min((1 << zoom) - 1),
                    };
                    let (nw, _) = tile.corners().unwrap();
                    assert_eq!(XyzTile::containing(nw, zoom).unwrap(), tile);
                    checked += 1;
                }
            }
        }
        assert_eq!(checked, 5 * 900);
    }

    #[test]
    fn world_pixel_round_trips() {
        for (lat, lon) in [(0.0, 0.0), (41.88, -87.63), (-33.9, 151.2), (70.0, 179.0)] {
            let p = LatLon::new(lat, lon).unwrap();
            let px = to_world_pixel(p, 20).unwrap();
            let q = from_world_pixel(px, 20).unwrap();
            assert!((q.lat - lat).abs() < 1e-10 && (q.lon - lon).abs() < 1e-10);
        }
    }

    #[test]
    fn tiles_follow_the_slippy_map_scheme() {
        // Zoom 0: one tile; zoom 1: the north-east quadrant is x = 1, y = 0.
        let p = LatLon::new(10.0, 10.0).unwrap();
        assert_eq!(
            XyzTile::containing(p, 0).unwrap(),
            XyzTile { z: 0, x: 0, y: 0 }
        );
        assert_eq!(
            XyzTile::containing(p, 1).unwrap(),
            XyzTile { z: 1, x: 1, y: 0 }
        );
        let t = XyzTile::containing(p, 15).unwrap();
        let (nw, se) = t.corners().unwrap();
        assert!(nw.lat >= p.lat && p.lat >= se.lat && nw.lon <= p.lon && p.lon <= se.lon);
        assert_eq!(t.path(), format!("15/{}/{}.png", t.x, t.y));
    }

    #[test]
    fn scale_two_halves_the_ground_resolution() {
        let a = metres_per_pixel(40.0, 18, 1).unwrap();
        let b = metres_per_pixel(40.0, 18, 2).unwrap();
        assert!((a / b - 2.0).abs() < 1e-12);
    }

    #[test]
    fn out_of_range_inputs_are_errors() {
        assert!(to_world_pixel(LatLon::new(86.0, 0.0).unwrap(), 3).is_err());
        assert!(world_size(31).is_err());
        assert!(metres_per_pixel(f64::NAN, 3, 1).is_err());
    }
}
