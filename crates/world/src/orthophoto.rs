//! A city's whole overhead image at one resolution, rendered once, from
//! which squares are cut instead of rendered.
//!
//! Training draws a fresh tile for every example of every step, and
//! rendering them was most of the cost of an example (a 64-px tile of
//! 120 m, wide enough to turn, against one 64 × 32 view). The overhead
//! renderer is a function of the position of each pixel centre, so a
//! square whose pixel grid lies on the orthophoto's is, byte for byte,
//! the image the renderer gives for it (`tests::a_cut_square_equals_the_rendered_one`;
//! only a pixel centre exactly on an edge could round the other way).

use crate::condition::Condition;
use crate::layout::Plan;
use crate::overhead::{OverheadRenderer, OverheadView};
use image::RgbImage;
use rewag_geo::Enu;

/// The overhead image of a square window of a city, north-up.
#[derive(Debug, Clone)]
pub struct Orthophoto {
    image: RgbImage,
    /// Easting of the west edge and northing of the north edge, metres.
    west: f64,
    north: f64,
    metres_per_pixel: f64,
    condition: Condition,
}

/// Side of the pieces the orthophoto is rendered in, pixels: keeps the
/// renderer's buffers small whatever the city's size.
const PIECE: u32 = 256;

impl Orthophoto {
    /// Renders the square of `side_px` pixels of `metres_per_pixel` whose
    /// north-west corner is at (`west`, `north`).
    pub fn render(
        plan: &Plan,
        west: f64,
        north: f64,
        metres_per_pixel: f64,
        side_px: u32,
        condition: Condition,
    ) -> Self {
        let mpp = metres_per_pixel;
        let light = condition.lighting();
        let mut image = RgbImage::new(side_px, side_px);
        let mut renderer = OverheadRenderer::default();
        for py in (0..side_px).step_by(PIECE as usize) {
            for px in (0..side_px).step_by(PIECE as usize) {
                let (w, h) = (PIECE.min(side_px - px), PIECE.min(side_px - py));
                let view = OverheadView {
                    centre: Enu::new(
                        west + (f64::from(px) + f64::from(w) / 2.0) * mpp,
                        north - (f64::from(py) + f64::from(h) / 2.0) * mpp,
                    ),
                    metres_per_pixel: mpp,
                    width: w,
                    height: h,
                };
                let piece = renderer.render(plan, &view, &light);
                image::imageops::replace(&mut image, &piece, i64::from(px), i64::from(py));
            }
        }
        Self {
            image,
            west,
            north,
            metres_per_pixel: mpp,
            condition,
        }
    }

    /// The whole image, north-west corner first.
    pub fn into_image(self) -> RgbImage {
        self.image
    }

    pub fn metres_per_pixel(&self) -> f64 {
        self.metres_per_pixel
    }

    pub fn condition(&self) -> Condition {
        self.condition
    }

    /// The pixel of the orthophoto where a square of `px` pixels centred
    /// at `centre` would start (column, row), fractional when its grid is
    /// off the orthophoto's.
    fn corner(&self, centre: Enu, px: u32) -> (f64, f64) {
        let half = f64::from(px) / 2.0;
        (
            (centre.x - self.west) / self.metres_per_pixel - half,
            (self.north - centre.y) / self.metres_per_pixel - half,
        )
    }

    /// The point nearest `centre` at which a square of `px` pixels lies on
    /// the orthophoto's pixel grid.
    pub fn snap(&self, centre: Enu, px: u32) -> Enu {
        let (c, r) = self.corner(centre, px);
        let half = f64::from(px) / 2.0;
        let mpp = self.metres_per_pixel;
        Enu::new(
            self.west + (c.round() + half) * mpp,
            self.north - (r.round() + half) * mpp,
        )
    }

    /// The square of `px` pixels centred at `centre`, cut from the
    /// orthophoto: None unless `centre` is on its grid ([`Self::snap`])
    /// and the square lies inside it.
    pub fn cut(&self, centre: Enu, px: u32) -> Option<RgbImage> {
        let (c, r) = self.corner(centre, px);
        let on_grid = |v: f64| (v - v.round()).abs() < 1e-6;
        if !(on_grid(c) && on_grid(r)) {
            return None;
        }
        let (c, r) = (c.round(), r.round());
        let side = f64::from(self.image.width());
        if c < 0.0 || r < 0.0 || c + f64::from(px) > side || r + f64::from(px) > side {
            return None;
        }
        Some(image::imageops::crop_imm(&self.image, c as u32, r as u32, px, px).to_image())
    }
}

#[cfg(test)]
mod tests {
    use crate::{City, CityConfig, Condition, Style};
    use rewag_geo::Enu;

    fn city(style: Style) -> City {
        City::new(CityConfig {
            seed: 12,
            style,
            size: 800.0,
            origin: None,
        })
        .unwrap()
    }

    /// The differing bytes of two images of the same size.
    fn differing(a: &image::RgbImage, b: &image::RgbImage) -> usize {
        assert_eq!(a.dimensions(), b.dimensions());
        a.as_raw()
            .iter()
            .zip(b.as_raw())
            .filter(|(x, y)| x != y)
            .count()
    }

    #[test]
    fn a_cut_square_equals_the_rendered_one() {
        for style in [Style::Grid, Style::Organic] {
            let rendered = city(style);
            let mut kept = rendered.clone();
            kept.keep_orthophoto(120.0, 64, Condition::Sunny);
            let (mut bytes, mut differ) = (0, 0);
            for (x, y) in [
                (0.0, 0.0),
                (-213.7, 151.2),
                (260.4, -288.9),
                (77.7, 7.3),
                (-390.0, -395.5),
                (401.3, 333.3),
            ] {
                let centre = kept.snap_tile_centre(Enu::new(x, y), 120.0, 64);
                // Snapped to the pixel grid: within half a pixel each axis.
                assert!((centre.x - x).abs() <= 0.94 && (centre.y - y).abs() <= 0.94);
                let cut = kept.square_for_turns(centre, 120.0, 64, Condition::Sunny);
                let render = rendered.square_for_turns(centre, 120.0, 64, Condition::Sunny);
                bytes += cut.as_raw().len();
                differ += differing(&cut, &render);
                // North-up squares are cut too.
                let cut = kept.square(centre, 120.0, 64, Condition::Sunny);
                let render = rendered.square(centre, 120.0, 64, Condition::Sunny);
                differ += differing(&cut, &render);
                bytes += cut.as_raw().len();
            }
            assert_eq!(
                differ, 0,
                "{style:?}: {differ} of {bytes} bytes differ between cut and rendered squares"
            );
        }
    }

    #[test]
    fn squares_off_its_grid_or_its_light_are_rendered() {
        let rendered = city(Style::Grid);
        let mut kept = rendered.clone();
        kept.keep_orthophoto(120.0, 64, Condition::Sunny);
        let snapped = kept.snap_tile_centre(Enu::new(10.0, 20.0), 120.0, 64);
        let off = Enu::new(snapped.x + 0.3, snapped.y);
        assert_eq!(
            kept.square(off, 120.0, 64, Condition::Sunny),
            rendered.square(off, 120.0, 64, Condition::Sunny)
        );
        assert_eq!(
            kept.square(snapped, 120.0, 64, Condition::Overcast),
            rendered.square(snapped, 120.0, 64, Condition::Overcast)
        );
        // Another resolution is not snapped, and a city without an
        // orthophoto snaps nothing.
        assert_eq!(kept.snap_tile_centre(off, 120.0, 128), off);
        assert_eq!(rendered.snap_tile_centre(off, 120.0, 64), off);
    }
}
