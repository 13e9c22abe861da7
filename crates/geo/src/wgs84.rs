//! WGS84 ellipsoid, ECEF and the local east-north-up (ENU) frame.

use crate::GeoError;
use serde::{Deserialize, Serialize};

/// WGS84 semi-major axis (m).
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS84 flattening.
pub const WGS84_F: f64 = 1.0 / 298.257_223_563;
/// First eccentricity squared.
const E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// A WGS84 latitude/longitude in degrees, validated on construction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LatLon {
    pub lat: f64,
    pub lon: f64,
}

impl LatLon {
    /// Checks the ranges; a NaN is rejected too.
    pub fn new(lat: f64, lon: f64) -> Result<Self, GeoError> {
        if !(-90.0..=90.0).contains(&lat) {
            return Err(GeoError::Latitude(lat));
        }
        if !(-180.0..=180.0).contains(&lon) {
            return Err(GeoError::Longitude(lon));
        }
        Ok(Self { lat, lon })
    }
}

/// Earth-centred, Earth-fixed coordinates in metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ecef {
    pub x: f64,
    pub y: f64,
    pub z: f64,
}

impl Ecef {
    /// Geodetic (with ellipsoidal height `h` in metres) to ECEF.
    pub fn from_geodetic(p: LatLon, h: f64) -> Self {
        let (sl, cl) = p.lat.to_radians().sin_cos();
        let (so, co) = p.lon.to_radians().sin_cos();
        let n = WGS84_A / (1.0 - E2 * sl * sl).sqrt();
        Self {
            x: (n + h) * cl * co,
            y: (n + h) * cl * so,
            z: (n * (1.0 - E2) + h) * sl,
        }
    }

    /// ECEF to geodetic latitude/longitude and ellipsoidal height.
    ///
    /// Fixed-point iteration on latitude with the height formula that stays
    /// well conditioned at every latitude; converges to below 1e-12 rad.
    pub fn to_geodetic(self) -> (LatLon, f64) {
        let p = self.x.hypot(self.y);
        let lon = self.y.atan2(self.x);
        let mut lat = self.z.atan2(p * (1.0 - E2));
        let mut h = 0.0;
        for _ in 0..8 {
            let (s, c) = lat.sin_cos();
            let n = WGS84_A / (1.0 - E2 * s * s).sqrt();
            h = p * c + self.z * s - WGS84_A * (1.0 - E2 * s * s).sqrt();
            let next = self.z.atan2(p * (1.0 - E2 * n / (n + h)));
            let done = (next - lat).abs() < 1e-14;
            lat = next;
            if done {
                break;
            }
        }
        (
            LatLon {
                lat: lat.to_degrees(),
                lon: lon.to_degrees(),
            },
            h,
        )
    }
}

/// A point in a local ENU frame, metres (x = east, y = north).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Enu {
    pub x: f64,
    pub y: f64,
}

impl Enu {
    pub const fn new(x: f64, y: f64) -> Self {
        Self { x, y }
    }

    /// Euclidean distance in metres.
    pub fn distance(self, other: Enu) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }
}

/// The ENU tangent plane at an origin on the ellipsoid (height 0).
///
/// Positions handed to [`LocalFrame::to_enu`] are taken at height 0 too, so
/// the up component is the drop of the ellipsoid below the plane; it is
/// dropped from [`Enu`] but kept by [`LocalFrame::to_enu3`] so that the round
/// trip stays exact.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LocalFrame {
    origin: LatLon,
}

impl LocalFrame {
    pub fn new(origin: LatLon) -> Self {
        Self { origin }
    }

    pub fn origin(&self) -> LatLon {
        self.origin
    }

    /// Rotation rows (east, north, up) at the origin.
    fn basis(&self) -> [[f64; 3]; 3] {
        let (sl, cl) = self.origin.lat.to_radians().sin_cos();
        let (so, co) = self.origin.lon.to_radians().sin_cos();
        [
            [-so, co, 0.0],
            [-sl * co, -sl * so, cl],
            [cl * co, cl * so, sl],
        ]
    }

    /// East, north and up (metres) of a point at ellipsoidal height `h`.
    pub fn to_enu3(&self, p: LatLon, h: f64) -> [f64; 3] {
        let o = Ecef::from_geodetic(self.origin, 0.0);
        let q = Ecef::from_geodetic(p, h);
        let d = [q.x - o.x, q.y - o.y, q.z - o.z];
        self.basis()
            .map(|row| row[0] * d[0] + row[1] * d[1] + row[2] * d[2])
    }

    /// Inverse of [`LocalFrame::to_enu3`].
    pub fn from_enu3(&self, enu: [f64; 3]) -> (LatLon, f64) {
        let o = Ecef::from_geodetic(self.origin, 0.0);
        let b = self.basis();
        // The basis is orthonormal: its transpose is its inverse.
        let d: [f64; 3] =
            std::array::from_fn(|k| b[0][k] * enu[0] + b[1][k] * enu[1] + b[2][k] * enu[2]);
        Ecef {
            x: o.x + d[0],
            y: o.y + d[1],
            z: o.z + d[2],
        }
        .to_geodetic()
    }

    /// Horizontal ENU position of a ground point (height 0).
    pub fn to_enu(&self, p: LatLon) -> Enu {
        let [x, y, _] = self.to_enu3(p, 0.0);
        Enu { x, y }
    }

    /// The ground point (height 0) whose ENU position is `p`: the point on the
    /// ellipsoid straight below `p` along the local vertical of that point.
    ///
    /// Solved by a few Newton steps on the up component, so that
    /// `to_enu(to_latlon(p)) == p` to well under a millimetre across tens of
    /// kilometres.
    pub fn to_latlon(&self, p: Enu) -> LatLon {
        let mut up = 0.0;
        let mut ll = self.origin;
        for _ in 0..4 {
            let (g, _) = self.from_enu3([p.x, p.y, up]);
            ll = g;
            let [_, _, u] = self.to_enu3(g, 0.0);
            if (u - up).abs() < 1e-9 {
                break;
            }
            up = u;
        }
        ll
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ecef_round_trip_is_exact_at_any_latitude() {
        for lat in [-89.9, -60.0, -1.0, 0.0, 23.5, 45.0, 70.0, 89.9] {
            for lon in [-179.9, -90.0, 0.0, 12.3, 179.9] {
                let p = LatLon::new(lat, lon).unwrap();
                let (q, h) = Ecef::from_geodetic(p, 123.4).to_geodetic();
                assert!((q.lat - lat).abs() < 1e-10, "{lat} {lon}: {q:?}");
                assert!((q.lon - lon).abs() < 1e-10);
                assert!((h - 123.4).abs() < 1e-6);
            }
        }
    }

    #[test]
    fn bad_coordinates_are_rejected() {
        assert_eq!(LatLon::new(91.0, 0.0), Err(GeoError::Latitude(91.0)));
        assert!(LatLon::new(f64::NAN, 0.0).is_err());
        assert_eq!(LatLon::new(0.0, 181.0), Err(GeoError::Longitude(181.0)));
    }

    #[test]
    fn enu_axes_point_east_and_north() {
        let f = LocalFrame::new(LatLon::new(42.36, -71.06).unwrap());
        let east = f.to_enu(LatLon::new(42.36, -71.05).unwrap());
        let north = f.to_enu(LatLon::new(42.37, -71.06).unwrap());
        assert!(east.x > 800.0 && east.y.abs() < 1.0, "{east:?}");
        assert!(north.y > 1100.0 && north.x.abs() < 1e-6, "{north:?}");
    }
}
