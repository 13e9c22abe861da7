//! Text in figures: Liberation Sans (SIL OFL 1.1, `assets/`), rasterized
//! by `ab_glyph` and blended onto the image by glyph coverage.

use super::blend;
use ab_glyph::{point, Font, FontRef, PxScale, ScaleFont};
use image::{Rgb, RgbImage};
use std::sync::LazyLock;

static FONT: LazyLock<FontRef<'static>> = LazyLock::new(|| {
    FontRef::try_from_slice(include_bytes!("../../assets/LiberationSans-Regular.ttf"))
        .expect("the bundled font parses")
});

/// Where a text's anchor point is on the text's box.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    /// Left edge, vertical centre.
    Left,
    /// Right edge, vertical centre.
    Right,
    /// Horizontal centre, vertical centre.
    Centre,
}

/// Width of `text` at `size` pixels (em height).
pub fn width(text: &str, size: f32) -> f64 {
    let font = FONT.as_scaled(PxScale::from(size));
    let mut w = 0.0;
    let mut prev = None;
    for c in text.chars() {
        let id = font.glyph_id(c);
        if let Some(p) = prev {
            w += font.kern(p, id);
        }
        w += font.h_advance(id);
        prev = Some(id);
    }
    f64::from(w)
}

/// Visits each covered pixel of `text` laid out with its anchor at (0, 0):
/// (x, y, coverage in 0…1).
fn rasterize(text: &str, size: f32, anchor: Anchor, mut f: impl FnMut(i64, i64, f32)) {
    let scale = PxScale::from(size);
    let font = FONT.as_scaled(scale);
    let w = width(text, size) as f32;
    let x0 = match anchor {
        Anchor::Left => 0.0,
        Anchor::Right => -w,
        Anchor::Centre => -w / 2.0,
    };
    // The baseline sits so that the cap height is centred on the anchor.
    let baseline = (font.ascent() + font.descent()) / 2.0;
    let mut x = x0;
    let mut prev = None;
    for c in text.chars() {
        let id = font.glyph_id(c);
        if let Some(p) = prev {
            x += font.kern(p, id);
        }
        let glyph = id.with_scale_and_position(scale, point(x, baseline));
        if let Some(outline) = FONT.outline_glyph(glyph) {
            let b = outline.px_bounds();
            outline.draw(|gx, gy, cov| {
                f(
                    b.min.x as i64 + i64::from(gx),
                    b.min.y as i64 + i64::from(gy),
                    cov,
                );
            });
        }
        x += font.h_advance(id);
        prev = Some(id);
    }
}

/// Draws `text` at `size` pixels with its anchor at (x, y).
pub fn draw(
    img: &mut RgbImage,
    text: &str,
    (x, y): (f64, f64),
    size: f32,
    anchor: Anchor,
    c: Rgb<u8>,
) {
    rasterize(text, size, anchor, |dx, dy, cov| {
        blend(img, x as i64 + dx, y as i64 + dy, c, cov);
    });
}

/// Draws `text` turned 90° anticlockwise (reading upwards), centred on
/// (x, y): a y-axis title.
pub fn draw_vertical(img: &mut RgbImage, text: &str, (x, y): (f64, f64), size: f32, c: Rgb<u8>) {
    rasterize(text, size, Anchor::Centre, |dx, dy, cov| {
        blend(img, x as i64 + dy, y as i64 - dx, c, cov);
    });
}

/// Draws `text` on a box of `background` with a `pad`-pixel margin, so it
/// reads over any map.
pub fn label(
    img: &mut RgbImage,
    text: &str,
    (x, y): (f64, f64),
    size: f32,
    colour: Rgb<u8>,
    background: Rgb<u8>,
) {
    let pad = f64::from(size) * 0.3;
    let w = width(text, size) + 2.0 * pad;
    let h = f64::from(size) * 1.2;
    super::fill_rect(img, (x, y - h / 2.0), (w, h), background, 0.8);
    draw(img, text, (x + pad, y), size, Anchor::Left, colour);
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ink(img: &RgbImage) -> (u32, u32, u32, u32, usize) {
        let (mut x0, mut y0, mut x1, mut y1, mut n) = (u32::MAX, u32::MAX, 0, 0, 0);
        for (x, y, p) in img.enumerate_pixels() {
            if p.0[0] < 128 {
                (x0, y0, x1, y1) = (x0.min(x), y0.min(y), x1.max(x), y1.max(y));
                n += 1;
            }
        }
        (x0, y0, x1, y1, n)
    }

    #[test]
    fn text_lands_where_anchored_and_grows_with_its_size() {
        let white = Rgb([255, 255, 255]);
        let black = Rgb([0, 0, 0]);
        let mut small = RgbImage::from_pixel(200, 60, white);
        draw(
            &mut small,
            "frame 12",
            (10.0, 30.0),
            14.0,
            Anchor::Left,
            black,
        );
        let (x0, y0, x1, y1, n) = ink(&small);
        assert!(n > 50, "{n} dark pixels");
        assert!((9..=12).contains(&x0), "left edge {x0}");
        let w = width("frame 12", 14.0);
        assert!(
            (f64::from(x1 - x0) - w).abs() < 4.0,
            "ink {x0}..{x1}, width {w}"
        );
        // The cap height is centred on the anchor's y.
        assert!(y0 < 30 && y1 > 27 && y1 < 36, "rows {y0}..{y1}");
        let mut big = RgbImage::from_pixel(400, 60, white);
        draw(
            &mut big,
            "frame 12",
            (390.0, 30.0),
            28.0,
            Anchor::Right,
            black,
        );
        let (bx0, _, bx1, _, bn) = ink(&big);
        assert!((385..=390).contains(&bx1), "right edge {bx1}");
        assert!(bn > 3 * n, "{bn} vs {n} pixels at twice the size");
        assert!((f64::from(bx1 - bx0) - 2.0 * w).abs() < 6.0);
    }

    #[test]
    fn vertical_text_is_taller_than_wide() {
        let mut img = RgbImage::from_pixel(60, 200, Rgb([255, 255, 255]));
        draw_vertical(&mut img, "metres", (30.0, 100.0), 16.0, Rgb([0, 0, 0]));
        let (x0, y0, x1, y1, _) = ink(&img);
        assert!(y1 - y0 > 3 * (x1 - x0), "box {x0}..{x1} × {y0}..{y1}");
        assert!(y0 < 100 && y1 > 100);
    }
}
