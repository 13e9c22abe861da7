//! Map projections that GeoTIFFs come in: Web Mercator (EPSG:3857),
//! geographic WGS84 (EPSG:4326) and UTM (EPSG:326zz north, 327zz south).
//!
//! UTM uses the Krüger series to third order in n (Karney 2011): a forward
//! and inverse round trip agrees to about half a millimetre in a zone.

use rewag_geo::LatLon;
use std::f64::consts::PI;

const A: f64 = 6_378_137.0;
const F: f64 = 1.0 / 298.257_223_563;

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Crs {
    WebMercator,
    Geographic,
    Utm { zone: u8, north: bool },
}

impl Crs {
    /// From an EPSG code.
    pub fn from_epsg(code: u32) -> Option<Self> {
        match code {
            3857 | 900913 | 3785 => Some(Self::WebMercator),
            4326 => Some(Self::Geographic),
            32601..=32660 => Some(Self::Utm {
                zone: (code - 32600) as u8,
                north: true,
            }),
            32701..=32760 => Some(Self::Utm {
                zone: (code - 32700) as u8,
                north: false,
            }),
            _ => None,
        }
    }

    pub fn epsg(&self) -> u32 {
        match *self {
            Self::WebMercator => 3857,
            Self::Geographic => 4326,
            Self::Utm { zone, north } => (if north { 32600 } else { 32700 }) + u32::from(zone),
        }
    }

    /// Geodetic → (x, y) in the CRS's units.
    pub fn forward(&self, p: LatLon) -> (f64, f64) {
        match *self {
            Self::WebMercator => {
                let x = A * p.lon.to_radians();
                let y = A * (PI / 4.0 + p.lat.to_radians() / 2.0).tan().ln();
                (x, y)
            }
            Self::Geographic => (p.lon, p.lat),
            Self::Utm { zone, north } => utm_forward(p, zone, north),
        }
    }

    /// (x, y) → geodetic.
    pub fn inverse(&self, x: f64, y: f64) -> LatLon {
        match *self {
            Self::WebMercator => LatLon {
                lat: (y / A).sinh().atan().to_degrees(),
                lon: (x / A).to_degrees(),
            },
            Self::Geographic => LatLon { lat: y, lon: x },
            Self::Utm { zone, north } => utm_inverse(x, y, zone, north),
        }
    }
}

struct Series {
    a: f64,
    alpha: [f64; 3],
    beta: [f64; 3],
    delta: [f64; 3],
}

fn series() -> Series {
    let n = F / (2.0 - F);
    let (n2, n3) = (n * n, n * n * n);
    Series {
        a: A / (1.0 + n) * (1.0 + n2 / 4.0 + n2 * n2 / 64.0),
        alpha: [
            n / 2.0 - 2.0 * n2 / 3.0 + 5.0 * n3 / 16.0,
            13.0 * n2 / 48.0 - 3.0 * n3 / 5.0,
            61.0 * n3 / 240.0,
        ],
        beta: [
            n / 2.0 - 2.0 * n2 / 3.0 + 37.0 * n3 / 96.0,
            n2 / 48.0 + n3 / 15.0,
            17.0 * n3 / 480.0,
        ],
        delta: [
            2.0 * n - 2.0 * n2 / 3.0 - 2.0 * n3,
            7.0 * n2 / 3.0 - 8.0 * n3 / 5.0,
            56.0 * n3 / 15.0,
        ],
    }
}

const K0: f64 = 0.9996;

fn central_meridian(zone: u8) -> f64 {
    (f64::from(zone) * 6.0 - 183.0).to_radians()
}

fn utm_forward(p: LatLon, zone: u8, north: bool) -> (f64, f64) {
    let s = series();
    let n = F / (2.0 - F);
    let (phi, dl) = (
        p.lat.to_radians(),
        p.lon.to_radians() - central_meridian(zone),
    );
    let c = 2.0 * n.sqrt() / (1.0 + n);
    let t = (phi.sin().atanh() - c * (c * phi.sin()).atanh()).sinh();
    let xi = t.atan2(dl.cos());
    let eta = (dl.sin() / (1.0 + t * t).sqrt()).atanh();
    let (mut e, mut nn) = (eta, xi);
    for j in 0..3 {
        let k = 2.0 * (j + 1) as f64;
        e += s.alpha[j] * (k * xi).cos() * (k * eta).sinh();
        nn += s.alpha[j] * (k * xi).sin() * (k * eta).cosh();
    }
    (
        500_000.0 + K0 * s.a * e,
        if north { 0.0 } else { 10_000_000.0 } + K0 * s.a * nn,
    )
}

fn utm_inverse(x: f64, y: f64, zone: u8, north: bool) -> LatLon {
    let s = series();
    let xi = (y - if north { 0.0 } else { 10_000_000.0 }) / (K0 * s.a);
    let eta = (x - 500_000.0) / (K0 * s.a);
    let (mut xi1, mut eta1) = (xi, eta);
    for j in 0..3 {
        let k = 2.0 * (j + 1) as f64;
        xi1 -= s.beta[j] * (k * xi).sin() * (k * eta).cosh();
        eta1 -= s.beta[j] * (k * xi).cos() * (k * eta).sinh();
    }
    let chi = (xi1.sin() / eta1.cosh()).asin();
    let mut phi = chi;
    for j in 0..3 {
        phi += s.delta[j] * (2.0 * (j + 1) as f64 * chi).sin();
    }
    let lon = central_meridian(zone) + eta1.sinh().atan2(xi1.cos());
    LatLon {
        lat: phi.to_degrees(),
        lon: lon.to_degrees(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utm_round_trips_and_matches_gdal_corners() {
        // RGB.byte.tif's corners as GDAL reports them (shared/data/geotiff/README.md).
        let crs = Crs::from_epsg(32618).unwrap();
        let ul = crs.inverse(101_985.0, 2_826_915.0);
        let dms = |d: f64, m: f64, s: f64| d + m / 60.0 + s / 3600.0;
        assert!(
            (ul.lon + dms(78.0, 57.0, 31.14)).abs() < 1e-5
                && (ul.lat - dms(25.0, 30.0, 21.91)).abs() < 1e-5,
            "{ul:?}"
        );
        for (lat, lon) in [(25.5, -77.3), (0.1, -75.0), (-33.0, -72.0)] {
            let z = Crs::Utm {
                zone: 18,
                north: lat >= 0.0,
            };
            let (x, y) = z.forward(LatLon { lat, lon });
            let back = z.inverse(x, y);
            // Third-order series: round trips to ~0.4 mm (1e-8° ≈ 1 mm).
            assert!(
                (back.lat - lat).abs() < 1e-8 && (back.lon - lon).abs() < 1e-8,
                "{lat},{lon}: {back:?}"
            );
        }
        let m = Crs::WebMercator;
        let (x, y) = m.forward(LatLon {
            lat: 37.669,
            lon: 128.658,
        });
        let b = m.inverse(x, y);
        assert!((b.lat - 37.669).abs() < 1e-12 && (b.lon - 128.658).abs() < 1e-12);
    }
}
