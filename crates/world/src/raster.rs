//! Small 2-D helpers for the overhead renderer: convex hulls and convex
//! polygon scan conversion at pixel centres.

/// Convex hull (counter-clockwise) of a few points, by monotone chain.
pub fn hull(points: &mut [[f64; 2]]) -> Vec<[f64; 2]> {
    points.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut h: Vec<[f64; 2]> = Vec::with_capacity(points.len() * 2);
    for pass in 0..2 {
        let start = h.len();
        let iter: Box<dyn Iterator<Item = &[f64; 2]>> = if pass == 0 {
            Box::new(points.iter())
        } else {
            Box::new(points.iter().rev())
        };
        for &p in iter {
            while h.len() >= start + 2 && cross(h[h.len() - 2], h[h.len() - 1], p) <= 0.0 {
                h.pop();
            }
            h.push(p);
        }
        h.pop();
    }
    h
}

/// Calls `f(col, row)` for every pixel whose centre lies in the convex
/// polygon, given in pixel coordinates (x right, y down).
pub fn fill_convex(
    poly: &[[f64; 2]],
    width: usize,
    height: usize,
    mut f: impl FnMut(usize, usize),
) {
    if poly.len() < 3 {
        return;
    }
    let (ymin, ymax) = poly
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p[1]), b.max(p[1])));
    let r0 = (ymin - 0.5).ceil().max(0.0) as usize;
    let r1 = ((ymax - 0.5).floor() + 1.0).clamp(0.0, height as f64) as usize;
    for r in r0..r1 {
        let yc = r as f64 + 0.5;
        let (mut x0, mut x1) = (f64::MAX, f64::MIN);
        for i in 0..poly.len() {
            let (a, b) = (poly[i], poly[(i + 1) % poly.len()]);
            if (a[1] <= yc) != (b[1] <= yc) {
                let x = a[0] + (yc - a[1]) / (b[1] - a[1]) * (b[0] - a[0]);
                x0 = x0.min(x);
                x1 = x1.max(x);
            }
        }
        if x0 > x1 {
            continue;
        }
        let c0 = (x0 - 0.5).ceil().max(0.0) as usize;
        let c1 = ((x1 - 0.5).floor() + 1.0).clamp(0.0, width as f64) as usize;
        for c in c0..c1 {
            f(c, r);
        }
    }
}

/// Calls `f(col, row, dx, dy)` for every pixel whose centre lies inside the
/// disc (pixel coordinates, y down), with (dx, dy) the pixel centre's offset
/// from the disc's centre in radii (dy positive downwards).
pub fn fill_disc(
    centre: [f64; 2],
    radius: f64,
    width: usize,
    height: usize,
    mut f: impl FnMut(usize, usize, f64, f64),
) {
    let span = |c: f64, n: usize| {
        (
            ((c - radius).floor().max(0.0)) as usize,
            ((c + radius).ceil().max(0.0) as usize).min(n),
        )
    };
    let ((c0, c1), (r0, r1)) = (span(centre[0], width), span(centre[1], height));
    for r in r0..r1 {
        for c in c0..c1 {
            let (dx, dy) = (
                (c as f64 + 0.5 - centre[0]) / radius,
                (r as f64 + 0.5 - centre[1]) / radius,
            );
            if dx * dx + dy * dy < 1.0 {
                f(c, r, dx, dy);
            }
        }
    }
}

/// The centre `px` × `px` of `src` turned so that the heading `up`
/// (radians clockwise from north; `src` north-up) faces the top, sampled
/// bilinearly. `src` must cover the turned square: a side of at least
/// px·√2 (its corners reach that far).
pub fn turned(src: &image::RgbImage, px: u32, up: f64) -> image::RgbImage {
    let (cw, ch) = (f64::from(src.width()), f64::from(src.height()));
    let half = f64::from(px) / 2.0;
    let at = |x: i64, y: i64| -> [f64; 3] {
        let x = x.clamp(0, i64::from(src.width()) - 1) as u32;
        let y = y.clamp(0, i64::from(src.height()) - 1) as u32;
        let p = src.get_pixel(x, y).0;
        [f64::from(p[0]), f64::from(p[1]), f64::from(p[2])]
    };
    image::RgbImage::from_fn(px, px, |col, row| {
        // Pixel centre in the turned frame (right, up), then east and north.
        let (xr, yr) = (f64::from(col) + 0.5 - half, half - f64::from(row) - 0.5);
        let (e, n) = rewag_geo::heading::from_turned(up, xr, yr);
        let (sx, sy) = (cw / 2.0 + e - 0.5, ch / 2.0 - n - 0.5);
        let (x0, y0) = (sx.floor(), sy.floor());
        let (fx, fy) = (sx - x0, sy - y0);
        let (x0, y0) = (x0 as i64, y0 as i64);
        let (a, b, c, d) = (
            at(x0, y0),
            at(x0 + 1, y0),
            at(x0, y0 + 1),
            at(x0 + 1, y0 + 1),
        );
        let mut out = [0u8; 3];
        for k in 0..3 {
            let top = a[k] + (b[k] - a[k]) * fx;
            let bottom = c[k] + (d[k] - c[k]) * fx;
            out[k] = (top + (bottom - top) * fy).round().clamp(0.0, 255.0) as u8;
        }
        image::Rgb(out)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hull_and_fill_a_square() {
        let mut pts = [[0.0, 0.0], [4.0, 0.0], [4.0, 4.0], [0.0, 4.0], [2.0, 2.0]];
        let h = hull(&mut pts);
        assert_eq!(h.len(), 4);
        let mut n = 0;
        fill_convex(&h, 10, 10, |c, r| {
            assert!(c < 4 && r < 4);
            n += 1;
        });
        assert_eq!(n, 16);
    }
}
