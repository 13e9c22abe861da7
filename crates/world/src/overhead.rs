//! The overhead renderer: an orthographic, north-up view of the city, as a
//! satellite or aerial image, with the sun's shadows.
//!
//! Painter's order: ground cover per pixel, then roofs (lowest first) and
//! tree crowns into a height buffer, then shadows: a pixel is shadowed by a
//! building or tree when its own height is below it and it lies inside the
//! footprint swept away from the sun.

use crate::condition::Lighting;
use crate::hash::{grain, hash, unit, value_noise};
use crate::layout::{bracket, Bracket, Building, Plan, Scene};
use crate::surface::{BlockMemo, Surface};
use crate::{palette, raster};
use image::RgbImage;
use rewag_geo::Enu;

/// What to render: a north-up window onto the city.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OverheadView {
    pub centre: Enu,
    pub metres_per_pixel: f64,
    pub width: u32,
    pub height: u32,
}

/// The highest shadow we draw, metres (a 150 m tower at the sunny sun).
const MAX_SHADOW: f64 = 220.0;

/// Buffers reused between calls.
#[derive(Default)]
pub struct OverheadRenderer {
    scene: Scene,
    albedo: Vec<[f32; 3]>,
    normal: Vec<[f32; 3]>,
    height: Vec<f32>,
    lit: Vec<f32>,
}

impl OverheadRenderer {
    pub fn render(&mut self, plan: &Plan, view: &OverheadView, light: &Lighting) -> RgbImage {
        let (w, h) = (view.width as usize, view.height as usize);
        let mpp = view.metres_per_pixel;
        let x0 = view.centre.x - w as f64 * mpp / 2.0;
        let y1 = view.centre.y + h as f64 * mpp / 2.0;
        let to_px = |p: [f64; 2]| [(p[0] - x0) / mpp, (y1 - p[1]) / mpp];
        let at =
            |c: usize, r: usize| Enu::new(x0 + (c as f64 + 0.5) * mpp, y1 - (r as f64 + 0.5) * mpp);

        // Shadows reach in from outside the window, up sun.
        let el_tan = light.sun[2] / light.sun[0].hypot(light.sun[1]).max(1e-9);
        let reach = (160.0 / el_tan).min(MAX_SHADOW);
        let (min, max) = (
            Enu::new(x0 - reach, y1 - h as f64 * mpp - reach),
            Enu::new(x0 + w as f64 * mpp + reach, y1 + reach),
        );
        plan.scene(min, max, &mut self.scene);

        let n = w * h;
        self.albedo.clear();
        self.albedo.resize(n, [0.0; 3]);
        self.normal.clear();
        self.normal.resize(n, [0.0, 0.0, 1.0]);
        self.height.clear();
        self.height.resize(n, 0.0);
        self.lit.clear();
        self.lit.resize(n, 1.0);

        self.ground(plan, w, h, &at);
        let mut order: Vec<usize> = (0..self.scene.buildings.len()).collect();
        order.sort_by(|&a, &b| {
            let (ba, bb) = (&self.scene.buildings[a], &self.scene.buildings[b]);
            ba.height.total_cmp(&bb.height).then(ba.id.cmp(&bb.id))
        });
        for &i in &order {
            let b = self.scene.buildings[i];
            self.roof(&b, w, h, &to_px, &at);
        }
        self.crowns(w, h, &to_px, &at, mpp);
        self.shadows(w, h, &to_px, &at, light, el_tan, mpp);

        let mut img = RgbImage::new(view.width, view.height);
        for (i, px) in img.pixels_mut().enumerate() {
            let n = self.normal[i];
            let e = light.irradiance([n[0] as f64, n[1] as f64, n[2] as f64], self.lit[i]);
            let a = self.albedo[i];
            px.0 = light.expose([a[0] * e[0], a[1] * e[1], a[2] * e[2]]);
        }
        img
    }

    fn ground(&mut self, plan: &Plan, w: usize, h: usize, at: &impl Fn(usize, usize) -> Enu) {
        let seed = plan.seed;
        // Vertical lines depend on y only (constant along a row), horizontal
        // ones on x only (constant down a column): compute each once.
        let mut cols: Vec<Option<Bracket>> = (0..w)
            .map(|c| {
                let p = at(c, 0);
                bracket(&plan.horizontal, p.y, p.x)
            })
            .collect();
        let mut memo = BlockMemo::default();
        for r in 0..h {
            let y = at(0, r).y;
            let mut v: Option<Bracket> = None;
            for (c, col) in cols.iter_mut().enumerate() {
                let p = Enu::new(at(c, r).x, y);
                // Along a row the vertical bracket changes only at streets,
                // down a column the horizontal one likewise.
                if !v.is_some_and(|b| b.lo <= p.x && p.x < b.hi) {
                    v = bracket(&plan.vertical, p.x, p.y);
                }
                if !col.is_some_and(|b| b.lo <= p.y && p.y < b.hi) {
                    *col = bracket(&plan.horizontal, p.y, p.x);
                }
                let hb = *col;
                let s = match (v, hb) {
                    (Some(v), Some(hb)) => plan.surface_in(p, v, hb, &mut memo),
                    _ => Surface::Grass,
                };
                let g = if matches!(s, Surface::Grass | Surface::Yard) {
                    (0.6 * value_noise(seed, 11, p.x, p.y, 7.0) + 0.4 * grain(seed, p.x, p.y, 0.6))
                        as f32
                } else {
                    grain(seed, p.x, p.y, 0.4) as f32
                };
                self.albedo[r * w + c] = palette::surface(s, g);
            }
        }
    }

    fn roof(
        &mut self,
        b: &Building,
        w: usize,
        h: usize,
        to_px: &impl Fn([f64; 2]) -> [f64; 2],
        at: &impl Fn(usize, usize) -> Enu,
    ) {
        let poly: Vec<[f64; 2]> = b.corners().iter().map(|&p| to_px(p)).collect();
        let base = palette::roof(b.roof, b.tint);
        let pitched = b.roof.pitched();
        // Rooftop plant on flat roofs: a few boxes placed by the building id.
        let units: Vec<[f64; 4]> = if pitched {
            Vec::new()
        } else {
            (0..(b.half_len * b.half_depth / 60.0).min(5.0) as u64)
                .map(|k| {
                    let hh = hash(b.id, 77, k as i64, 0);
                    let (u1, u2) = (unit(hh), unit(hh.rotate_left(21)));
                    let (sx, sy) = (
                        1.0 + 2.0 * unit(hh.rotate_left(42)),
                        1.0 + 1.5 * unit(hh.rotate_left(7)),
                    );
                    [
                        (u1 - 0.5) * (2.0 * b.half_len - 2.0 * sx - 2.0),
                        (u2 - 0.5) * (2.0 * b.half_depth - 2.0 * sy - 2.0),
                        sx,
                        sy,
                    ]
                })
                .collect()
        };
        let along_long = b.half_len >= b.half_depth;
        let [ux, uy] = b.axis;
        raster::fill_convex(&poly, w, h, |c, r| {
            let i = r * w + c;
            let p = at(c, r);
            let [lx, ly] = b.local([p.x, p.y]);
            let g = grain(b.id, p.x, p.y, 0.5) as f32;
            let mut col = base.map(|v| v * (0.92 + 0.16 * g));
            let mut normal = [0.0f32, 0.0, 1.0];
            if pitched {
                // Ridge along the long axis: the two slopes face away from it.
                let (across, dir) = if along_long {
                    (ly, [-uy, ux])
                } else {
                    (lx, [ux, uy])
                };
                let s = if across >= 0.0 { 1.0 } else { -1.0 };
                let (sp, cp) = (0.55f64.sin(), 0.55f64.cos());
                normal = [
                    (dir[0] * s * sp) as f32,
                    (dir[1] * s * sp) as f32,
                    cp as f32,
                ];
                if across.abs() < 0.25 {
                    col = col.map(|v| v * 0.8);
                }
            } else {
                let edge = (b.half_len - lx.abs()).min(b.half_depth - ly.abs());
                if edge < 0.6 {
                    col = col.map(|v| (v * 1.15).min(1.0));
                }
                for u in &units {
                    if (lx - u[0]).abs() < u[2] && (ly - u[1]).abs() < u[3] {
                        col = [0.7, 0.7, 0.7].map(|v: f32| v * (0.9 + 0.1 * g));
                    }
                }
            }
            self.albedo[i] = col;
            self.normal[i] = normal;
            self.height[i] = b.height as f32;
        });
    }

    fn crowns(
        &mut self,
        w: usize,
        h: usize,
        to_px: &impl Fn([f64; 2]) -> [f64; 2],
        at: &impl Fn(usize, usize) -> Enu,
        mpp: f64,
    ) {
        let (albedo, normal, height) = (&mut self.albedo, &mut self.normal, &mut self.height);
        for t in &self.scene.trees {
            raster::fill_disc(
                to_px(t.centre),
                t.crown_radius / mpp,
                w,
                h,
                |col, r, dx, dy| {
                    let i = r * w + col;
                    if (height[i] as f64) > t.top {
                        return;
                    }
                    // Pixel rows grow southwards; the crown's normal points north for −dy.
                    let (dx, dy) = (dx, -dy);
                    let nz = (1.0 - dx * dx - dy * dy).max(0.0).sqrt();
                    let p = at(col, r);
                    let g = grain(t.centre[0].to_bits(), p.x, p.y, 0.45) as f32;
                    albedo[i] = palette::foliage(t.tint, g);
                    normal[i] = [dx as f32 * 0.8, dy as f32 * 0.8, nz as f32];
                    height[i] = (t.crown_base + (t.top - t.crown_base) * (0.5 + 0.5 * nz)) as f32;
                },
            );
        }
    }

    #[allow(clippy::too_many_arguments)]
    fn shadows(
        &mut self,
        w: usize,
        h: usize,
        to_px: &impl Fn([f64; 2]) -> [f64; 2],
        at: &impl Fn(usize, usize) -> Enu,
        light: &Lighting,
        el_tan: f64,
        mpp: f64,
    ) {
        let horiz = light.sun[0].hypot(light.sun[1]).max(1e-9);
        // Shadows fall away from the sun: −(sun east, sun north) per metre of height.
        let away = [
            -light.sun[0] / horiz / el_tan,
            -light.sun[1] / horiz / el_tan,
        ];
        let dark = 1.0 - light.shadow;
        let to_sun = [light.sun[0] / horiz, light.sun[1] / horiz];
        let sweep = |corners: &[[f64; 2]; 4], len: f64| {
            let mut pts: Vec<[f64; 2]> = corners.to_vec();
            pts.extend(
                corners
                    .iter()
                    .map(|c| [c[0] + away[0] * len, c[1] + away[1] * len]),
            );
            raster::hull(&mut pts)
        };
        for b in &self.scene.buildings {
            let corners = b.corners();
            let shadow = sweep(&corners, b.height.min(MAX_SHADOW * el_tan));
            let px: Vec<[f64; 2]> = shadow.iter().map(|&p| to_px(p)).collect();
            let (height, lit) = (&self.height, &mut self.lit);
            raster::fill_convex(&px, w, h, |c, r| {
                let i = r * w + c;
                let hp = height[i] as f64;
                if hp >= b.height {
                    return;
                }
                if hp > 0.0 {
                    // A lower roof is shadowed only where the way to the sun
                    // passes through the building below its top.
                    let p = at(c, r);
                    let len = (b.height - hp) / el_tan;
                    if !segment_hits(b, [p.x, p.y], to_sun, len) {
                        return;
                    }
                }
                lit[i] = lit[i].min(dark);
            });
        }
        let (height, lit) = (&self.height, &mut self.lit);
        for t in &self.scene.trees {
            let mid = (t.crown_base + t.top) / 2.0;
            let c = to_px([t.centre[0] + away[0] * mid, t.centre[1] + away[1] * mid]);
            raster::fill_disc(c, t.crown_radius / mpp, w, h, |col, r, _, _| {
                let i = r * w + col;
                if (height[i] as f64) < t.crown_base {
                    lit[i] = lit[i].min(1.0 - 0.8 * light.shadow);
                }
            });
        }
    }
}

/// Renders one overhead view with fresh buffers.
pub fn render(plan: &Plan, view: &OverheadView, light: &Lighting) -> RgbImage {
    OverheadRenderer::default().render(plan, view, light)
}

/// Whether the segment from `p` along unit `dir` for `len` metres meets the
/// building's footprint (slab test in the building's frame).
fn segment_hits(b: &Building, p: [f64; 2], dir: [f64; 2], len: f64) -> bool {
    let o = b.local(p);
    let [ux, uy] = b.axis;
    let d = [dir[0] * ux + dir[1] * uy, -dir[0] * uy + dir[1] * ux];
    let half = [b.half_len, b.half_depth];
    let (mut t0, mut t1) = (0.0f64, len);
    for a in 0..2 {
        if d[a].abs() < 1e-12 {
            if o[a].abs() > half[a] {
                return false;
            }
        } else {
            let (ta, tb) = ((-half[a] - o[a]) / d[a], (half[a] - o[a]) / d[a]);
            t0 = t0.max(ta.min(tb));
            t1 = t1.min(ta.max(tb));
        }
    }
    t0 <= t1
}
