//! The search area: the rectangle a vehicle is localized in (`DESIGN.md` §2),
//! held in the ENU frame of its origin. The tile grid (`grid.rs`) cuts it up.

use crate::{Enu, GeoError, LatLon, LocalFrame};
use serde::{Deserialize, Serialize};

/// A rectangle in the ENU frame of its origin: the region to localize in.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SearchArea {
    frame: LocalFrame,
    /// South-west corner in ENU metres.
    min: Enu,
    width: f64,
    height: f64,
}

pub(crate) fn positive(what: &'static str, value: f64) -> Result<f64, GeoError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(GeoError::Length { what, value })
    }
}

impl SearchArea {
    /// An area `width` (east) by `height` (north) metres centred on `origin`,
    /// which is also the origin of its ENU frame.
    pub fn around(origin: LatLon, width: f64, height: f64) -> Result<Self, GeoError> {
        let width = positive("area width", width)?;
        let height = positive("area height", height)?;
        Ok(Self {
            frame: LocalFrame::new(origin),
            min: Enu::new(-width / 2.0, -height / 2.0),
            width,
            height,
        })
    }

    /// The smallest ENU rectangle holding a latitude/longitude box; the ENU
    /// origin is the box's centre. (A lat/lon box is not quite a rectangle in
    /// ENU; its corners and edge midpoints are all inside the result.)
    pub fn from_bbox(south: f64, west: f64, north: f64, east: f64) -> Result<Self, GeoError> {
        let bad = GeoError::BoundingBox {
            south,
            west,
            north,
            east,
        };
        let (sw, ne) = (LatLon::new(south, west)?, LatLon::new(north, east)?);
        // The comparisons are written so that a NaN fails them.
        if !(sw.lat < ne.lat && sw.lon < ne.lon) {
            return Err(bad);
        }
        let centre = LatLon::new((south + north) / 2.0, (west + east) / 2.0)?;
        let frame = LocalFrame::new(centre);
        let (mut lo, mut hi) = (Enu::new(f64::MAX, f64::MAX), Enu::new(f64::MIN, f64::MIN));
        for lat in [south, centre.lat, north] {
            for lon in [west, centre.lon, east] {
                let p = frame.to_enu(LatLon { lat, lon });
                lo = Enu::new(lo.x.min(p.x), lo.y.min(p.y));
                hi = Enu::new(hi.x.max(p.x), hi.y.max(p.y));
            }
        }
        Ok(Self {
            frame,
            min: lo,
            width: hi.x - lo.x,
            height: hi.y - lo.y,
        })
    }

    /// An area given directly in an ENU frame: south-west corner and size.
    pub fn in_frame(
        frame: LocalFrame,
        min: Enu,
        width: f64,
        height: f64,
    ) -> Result<Self, GeoError> {
        if !(min.x.is_finite() && min.y.is_finite()) {
            return Err(GeoError::Length {
                what: "area corner",
                value: if min.x.is_finite() { min.y } else { min.x },
            });
        }
        Ok(Self {
            frame,
            min,
            width: positive("area width", width)?,
            height: positive("area height", height)?,
        })
    }

    pub fn frame(&self) -> &LocalFrame {
        &self.frame
    }
    /// South-west corner.
    pub fn min(&self) -> Enu {
        self.min
    }
    /// North-east corner.
    pub fn max(&self) -> Enu {
        Enu::new(self.min.x + self.width, self.min.y + self.height)
    }
    pub fn width(&self) -> f64 {
        self.width
    }
    pub fn height(&self) -> f64 {
        self.height
    }
    pub fn centre(&self) -> Enu {
        Enu::new(
            self.min.x + self.width / 2.0,
            self.min.y + self.height / 2.0,
        )
    }
    /// Whether `p` is inside (edges included).
    pub fn contains(&self, p: Enu) -> bool {
        let max = self.max();
        (self.min.x..=max.x).contains(&p.x) && (self.min.y..=max.y).contains(&p.y)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bbox_area_contains_its_corners() {
        let a = SearchArea::from_bbox(41.80, -87.70, 41.90, -87.60).unwrap();
        for (lat, lon) in [
            (41.80, -87.70),
            (41.90, -87.60),
            (41.80, -87.60),
            (41.9, -87.7),
        ] {
            let p = a.frame().to_enu(LatLon::new(lat, lon).unwrap());
            assert!(a.contains(p), "{lat},{lon} -> {p:?}");
        }
        assert!((a.width() - 8300.0).abs() < 100.0, "{}", a.width());
        assert!((a.height() - 11120.0).abs() < 30.0, "{}", a.height());
    }
}
