//! The street-level renderer: a pinhole camera or an equirectangular
//! panorama at about 2 m above the road.
//!
//! Every image column is one vertical plane of rays from the camera, so the
//! walls, trunks and crowns it meets are found once per column (2-D ray
//! against oriented boxes and circles) and sorted by distance; each pixel of
//! the column then takes the nearest of them that its ray passes through,
//! or the ground in front of it, or the sky.

use crate::condition::Lighting;
use crate::hash::{grain, hash, unit};
use crate::layout::{Building, Facade, Plan, Scene};
use crate::palette;
use crate::surface::{BlockMemo, Surface};
use image::RgbImage;
use rewag_geo::Enu;
use std::f64::consts::{FRAC_PI_2, PI, TAU};

/// A pinhole camera on the street.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub position: Enu,
    /// Height of the optical centre above the road, metres.
    pub height: f64,
    /// Azimuth of the optical axis, radians clockwise from north.
    pub heading: f64,
    /// Upward tilt of the optical axis, radians.
    pub pitch: f64,
    /// Horizontal field of view, radians (30°–180°).
    pub hfov: f64,
    pub width: u32,
    pub height_px: u32,
}

/// How far the camera sees, metres; haze hides what is beyond.
pub const RANGE: f64 = 450.0;

#[derive(Debug, Clone, Copy)]
enum What {
    /// A building wall: building index, face normal, coordinate along the face.
    Wall {
        b: usize,
        normal: [f64; 2],
        along: f64,
    },
    Crown {
        t: usize,
        lateral: f64,
    },
    Trunk,
}

#[derive(Debug, Clone, Copy)]
struct Hit {
    d: f64,
    z_lo: f64,
    z_hi: f64,
    what: What,
}

/// Buffers reused between views.
#[derive(Default)]
pub struct GroundRenderer {
    scene: Scene,
    buildings: Vec<usize>,
    trees: Vec<usize>,
    hits: Vec<Hit>,
}

/// A view direction per pixel, factored as column azimuth and per-row
/// elevation tangents (exact for an untilted pinhole and for panoramas).
struct Rays {
    azimuth: Vec<f64>,
    /// tan(elevation) for each (row, column), row-major.
    tan_el: Vec<f64>,
    width: usize,
    height: usize,
}

impl GroundRenderer {
    /// Renders a pinhole view.
    pub fn view(&mut self, plan: &Plan, cam: &Camera, light: &Lighting) -> RgbImage {
        let (w, h) = (cam.width as usize, cam.height_px as usize);
        let f = (w as f64 / 2.0) / (cam.hfov / 2.0).tan();
        let (sp, cp) = cam.pitch.sin_cos();
        // With a tilt, a pixel's ray leaves its column's vertical plane; we
        // take the azimuth and elevation of each pixel's true ray and keep
        // the column's azimuth for the hit list (exact at zero pitch; within
        // a fraction of a pixel for moderate tilts).
        let mut azimuth = Vec::with_capacity(w);
        let mut tan_el = vec![0.0; w * h];
        for c in 0..w {
            let x = (c as f64 + 0.5 - w as f64 / 2.0) / f;
            azimuth.push(cam.heading + x.atan2(cp));
            for r in 0..h {
                let y = (h as f64 / 2.0 - r as f64 - 0.5) / f;
                // Camera frame (right x, up y, forward 1), tilted up by pitch.
                let fwd = cp - y * sp;
                let up = sp + y * cp;
                tan_el[r * w + c] = up / x.hypot(fwd);
            }
        }
        let rays = Rays {
            azimuth,
            tan_el,
            width: w,
            height: h,
        };
        let sector = Some((cam.heading, cam.hfov / 2.0 + 0.05));
        self.render(plan, cam.position, cam.height, &rays, sector, light)
    }

    /// Renders an equirectangular panorama: north at the centre column,
    /// azimuth of column c = 360°·c/W − 180°, rows from +90° to −90°.
    pub fn panorama(
        &mut self,
        plan: &Plan,
        position: Enu,
        height: f64,
        width: u32,
        height_px: u32,
        light: &Lighting,
    ) -> RgbImage {
        let (w, h) = (width as usize, height_px as usize);
        let azimuth: Vec<f64> = (0..w).map(|c| TAU * c as f64 / w as f64 - PI).collect();
        let mut tan_el = vec![0.0; w * h];
        for r in 0..h {
            let el = (FRAC_PI_2 - PI * (r as f64 + 0.5) / h as f64).clamp(-1.55, 1.55);
            tan_el[r * w..(r + 1) * w].fill(el.tan());
        }
        let rays = Rays {
            azimuth,
            tan_el,
            width: w,
            height: h,
        };
        self.render(plan, position, height, &rays, None, light)
    }

    fn render(
        &mut self,
        plan: &Plan,
        at: Enu,
        cam_h: f64,
        rays: &Rays,
        sector: Option<(f64, f64)>,
        light: &Lighting,
    ) -> RgbImage {
        let (min, max) = (
            Enu::new(at.x - RANGE, at.y - RANGE),
            Enu::new(at.x + RANGE, at.y + RANGE),
        );
        plan.scene(min, max, &mut self.scene);
        // Keep what can be seen: in range and, for a pinhole, in the sector.
        let visible = |c: [f64; 2], radius: f64| {
            let (dx, dy) = (c[0] - at.x, c[1] - at.y);
            let d = dx.hypot(dy);
            if d - radius > RANGE {
                return false;
            }
            match sector {
                None => true,
                Some((heading, half)) => {
                    if d <= radius {
                        return true;
                    }
                    let bearing = dx.atan2(dy);
                    let off = (bearing - heading + PI).rem_euclid(TAU) - PI;
                    off.abs() <= half + (radius / d).asin()
                }
            }
        };
        self.buildings.clear();
        self.buildings
            .extend((0..self.scene.buildings.len()).filter(|&i| {
                let b = &self.scene.buildings[i];
                visible(b.centre, b.radius())
            }));
        self.trees.clear();
        self.trees.extend((0..self.scene.trees.len()).filter(|&i| {
            let t = &self.scene.trees[i];
            visible(t.centre, t.crown_radius)
        }));

        let (w, h) = (rays.width, rays.height);
        let mut img = RgbImage::new(w as u32, h as u32);
        let o = [at.x, at.y];
        let mut memo = BlockMemo::default();
        for c in 0..w {
            let az = rays.azimuth[c];
            let dir = [az.sin(), az.cos()];
            self.column_hits(o, dir);
            for r in 0..h {
                let t = rays.tan_el[r * w + c];
                let colour = self.shade(plan, &mut memo, o, dir, cam_h, t, light);
                img.put_pixel(c as u32, r as u32, image::Rgb(light.expose(colour)));
            }
        }
        img
    }

    /// Everything the column's ray plane meets, nearest first.
    fn column_hits(&mut self, o: [f64; 2], dir: [f64; 2]) {
        self.hits.clear();
        for &i in &self.buildings {
            let b = &self.scene.buildings[i];
            if let Some(hit) = ray_box(b, o, dir) {
                self.hits.push(Hit {
                    d: hit.0,
                    z_lo: 0.0,
                    z_hi: b.height,
                    what: What::Wall {
                        b: i,
                        normal: hit.1,
                        along: hit.2,
                    },
                });
            }
        }
        for &i in &self.trees {
            let t = &self.scene.trees[i];
            let oc = [t.centre[0] - o[0], t.centre[1] - o[1]];
            let tc = oc[0] * dir[0] + oc[1] * dir[1];
            if tc <= 0.0 {
                continue;
            }
            let e2 = oc[0] * oc[0] + oc[1] * oc[1] - tc * tc;
            let r2 = t.crown_radius * t.crown_radius;
            if e2 < r2 {
                let chord = (r2 - e2).sqrt();
                let s = (1.0 - e2 / r2).sqrt();
                let (zc, hh) = ((t.crown_base + t.top) / 2.0, (t.top - t.crown_base) / 2.0);
                self.hits.push(Hit {
                    d: (tc - chord).max(0.1),
                    z_lo: zc - hh * s,
                    z_hi: zc + hh * s,
                    what: What::Crown {
                        t: i,
                        lateral: e2.sqrt() / t.crown_radius,
                    },
                });
            }
            if e2 < 0.04 {
                self.hits.push(Hit {
                    d: tc,
                    z_lo: 0.0,
                    z_hi: t.crown_base + 0.3,
                    what: What::Trunk,
                });
            }
        }
        self.hits.sort_unstable_by(|a, b| a.d.total_cmp(&b.d));
    }

    #[allow(clippy::too_many_arguments)]
    fn shade(
        &self,
        plan: &Plan,
        memo: &mut BlockMemo,
        o: [f64; 2],
        dir: [f64; 2],
        cam_h: f64,
        t: f64,
        light: &Lighting,
    ) -> [f32; 3] {
        let ground = if t < 0.0 { cam_h / -t } else { f64::INFINITY };
        for hit in &self.hits {
            if hit.d > ground || hit.d > RANGE {
                break;
            }
            let z = cam_h + hit.d * t;
            if z < hit.z_lo || z > hit.z_hi {
                continue;
            }
            let c = match hit.what {
                What::Wall { b, normal, along } => {
                    wall(&self.scene.buildings[b], normal, along, z, dir, t, light)
                }
                What::Crown { t: ti, lateral } => {
                    let tr = &self.scene.trees[ti];
                    let g = grain(tr.centre[0].to_bits(), along_key(hit.d, dir), z, 0.35) as f32;
                    let up = ((z - (tr.crown_base + tr.top) / 2.0)
                        / ((tr.top - tr.crown_base) / 2.0))
                        .clamp(-1.0, 1.0);
                    let side = (1.0 - up * up).sqrt() * (1.0 - 0.5 * lateral);
                    let n = [-dir[0] * side, -dir[1] * side, up];
                    mul(palette::foliage(tr.tint, g), light.irradiance(n, 1.0))
                }
                What::Trunk => mul(
                    palette::TRUNK,
                    light.irradiance([-dir[0], -dir[1], 0.0], 1.0),
                ),
            };
            return haze(c, hit.d, light);
        }
        if ground < RANGE {
            let p = Enu::new(o[0] + dir[0] * ground, o[1] + dir[1] * ground);
            let s = plan.surface_memo(p, memo);
            let cell = 0.08 + ground * 0.015;
            let g = grain(plan.seed, p.x, p.y, cell) as f32;
            let mut a = palette::surface(s, g);
            if s == Surface::Water {
                // Water mirrors the sky.
                let sky = light.sky(0.2, 0.0);
                a = std::array::from_fn(|i| 0.5 * a[i] + 0.35 * sky[i]);
            }
            return haze(
                mul(a, light.irradiance([0.0, 0.0, 1.0], 1.0)),
                ground,
                light,
            );
        }
        let s = (t / (1.0 + t * t).sqrt()) as f32;
        let c = (1.0 - (s as f64).powi(2)).max(0.0).sqrt();
        let to_sun =
            (c * (dir[0] * light.sun[0] + dir[1] * light.sun[1]) + s as f64 * light.sun[2]) as f32;
        light.sky(s, to_sun)
    }
}

/// A stable key for crown texture along the ray.
fn along_key(d: f64, dir: [f64; 2]) -> f64 {
    d * 0.7 + dir[0] * 13.0
}

fn mul(a: [f32; 3], e: [f32; 3]) -> [f32; 3] {
    [a[0] * e[0], a[1] * e[1], a[2] * e[2]]
}

fn haze(c: [f32; 3], d: f64, light: &Lighting) -> [f32; 3] {
    let k = (1.0 - (-d / light.haze_distance).exp()) as f32;
    std::array::from_fn(|i| c[i] + (light.sky_horizon[i] - c[i]) * k)
}

/// 2-D ray against a building's box: distance, outward face normal and the
/// coordinate along that face.
fn ray_box(b: &Building, o: [f64; 2], dir: [f64; 2]) -> Option<(f64, [f64; 2], f64)> {
    let lo = b.local(o);
    let [ux, uy] = b.axis;
    let ld = [dir[0] * ux + dir[1] * uy, -dir[0] * uy + dir[1] * ux];
    let half = [b.half_len, b.half_depth];
    let (mut t_in, mut t_out, mut axis, mut sign) = (f64::MIN, f64::MAX, 0usize, 0.0);
    for a in 0..2 {
        if ld[a].abs() < 1e-12 {
            if lo[a].abs() > half[a] {
                return None;
            }
            continue;
        }
        let (t1, t2) = ((-half[a] - lo[a]) / ld[a], (half[a] - lo[a]) / ld[a]);
        let (near, far) = if t1 < t2 { (t1, t2) } else { (t2, t1) };
        if near > t_in {
            t_in = near;
            axis = a;
            sign = if ld[a] > 0.0 { -1.0 } else { 1.0 };
        }
        t_out = t_out.min(far);
    }
    if t_in > t_out || t_in <= 0.0 {
        return None;
    }
    let hit = [lo[0] + ld[0] * t_in, lo[1] + ld[1] * t_in];
    let (normal_local, along) = if axis == 0 {
        ([sign, 0.0], hit[1] + half[1])
    } else {
        ([0.0, sign], hit[0] + half[0])
    };
    let normal = [
        normal_local[0] * ux - normal_local[1] * uy,
        normal_local[0] * uy + normal_local[1] * ux,
    ];
    Some((t_in, normal, along))
}

/// A facade's colour at height z and coordinate `along` the face.
fn wall(
    b: &Building,
    normal: [f64; 2],
    along: f64,
    z: f64,
    dir: [f64; 2],
    t: f64,
    light: &Lighting,
) -> [f32; 3] {
    let e = light.irradiance([normal[0], normal[1], 0.0], 1.0);
    let base = palette::facade(b.facade, b.tint);
    let floor = (z / b.floor_height).floor();
    let fz = z / b.floor_height - floor;
    let bay = (along / b.bay).floor();
    let fb = along / b.bay - bay;
    if z > b.height - 0.6 {
        // Cornice.
        return mul(base.map(|v| v * 0.8), e);
    }
    let ground_floor = floor < 1.0;
    let window = if ground_floor && b.shopfront {
        fz > 0.08 && fz < 0.78 && fb > 0.06 && fb < 0.94
    } else if ground_floor && b.facade != Facade::Glass {
        // A door in some bays, otherwise a plain wall.
        hash(b.id, 3, bay as i64, 0).is_multiple_of(5) && fb > 0.3 && fb < 0.7 && fz < 0.7
    } else {
        let ww = b.window_w / 2.0;
        (fz > 0.3 && fz < 0.3 + b.window_h) && (fb > 0.5 - ww && fb < 0.5 + ww)
    };
    if window {
        // Glass: dark, with the sky reflected more towards the top of the
        // window and more for rays that graze the facade.
        let r = unit(hash(b.id, 9, floor as i64, bay as i64)) as f32;
        let graze = (1.0 - (normal[0] * -dir[0] + normal[1] * -dir[1]).abs()) as f32;
        let sky = light.sky((0.3 + 0.5 * t.clamp(-1.0, 1.0)) as f32, 0.0);
        let k = 0.18 + 0.35 * graze + 0.12 * r;
        let lit = if r > 0.93 {
            [0.9, 0.8, 0.55]
        } else {
            [0.05, 0.07, 0.09]
        };
        return std::array::from_fn(|i| lit[i] * (1.0 - k) + sky[i] * k * e[i].max(0.4) * 1.2);
    }
    let g = grain(b.id, along, z, 0.25) as f32;
    let joint = if b.facade == Facade::Brick && (z * 13.0).fract() < 0.12 {
        0.9
    } else {
        1.0
    };
    mul(base.map(|v| v * (0.94 + 0.12 * g) * joint), e)
}
