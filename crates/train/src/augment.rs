//! Photometric augmentation of the (sunny) training views, so that a model
//! trained on bright light meets overcast and dusk frames it never saw:
//! brightness, contrast, gamma, colour temperature, saturation, blur and a
//! gradient of light across the view, each drawn per view from the
//! example's own generator (so a batch stays a function of its step), and
//! shadows cast across it.
//! Fancy PCA ([`crate::fancy_pca`]) is the paper's
//! colour shift; these change the light itself. One more transform hides
//! parts of the view instead (`erase`, Sample4Geo's coarse dropout).

use image::RgbImage;
use rand::Rng;
use serde::{Deserialize, Serialize};

/// Strengths of each transform; 0 leaves it out (the default: off).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Photometric {
    /// Brightness ×e^b, b ~ U(−x, x) (0.7: ×0.5 … ×2).
    pub brightness: f64,
    /// Contrast about the image's mean ×e^c, c ~ U(−x, x).
    pub contrast: f64,
    /// Gamma: v ← v^(e^g), g ~ U(−x, x) (v in [0, 1]).
    pub gamma: f64,
    /// Colour temperature: red ×e^t, blue ×e^−t, t ~ U(−x, x).
    pub temperature: f64,
    /// Desaturation toward grey by s ~ U(0, x) (x ≤ 1).
    pub desaturate: f64,
    /// Gaussian blur of σ ~ U(0, x) pixels.
    pub blur: f64,
    /// A gradient of light across the view: each pixel ×e^(g·⟨u, p⟩), with
    /// p its position scaled to [−1, 1]², u a random direction and
    /// g ~ U(0, x). Low sun lights facades and leaves the ground dark, which
    /// no change of the whole image's exposure or colour imitates (and
    /// per-image normalization removes those anyway). (Left out of the
    /// serialized config when 0, so that earlier checkpoints keep their
    /// fingerprint.)
    #[serde(skip_serializing_if = "is_zero")]
    pub gradient: f64,
    /// The chance that a view has 10–25 rectangles, each 10–20% of its
    /// width and height, painted its mean colour (Sample4Geo's coarse
    /// dropout), so that no few landmarks carry a match. (Left out of the
    /// serialized config when 0, as `gradient`.)
    #[serde(skip_serializing_if = "is_zero")]
    pub erase: f64,
    /// The chance that a view has 1–3 shadows cast across it: convex
    /// quadrilaterals, corners anywhere within a quarter of the view beyond
    /// its edges, each darkening the scene ×U(0.35, 0.75) before the other
    /// transforms (overlaps darken more). A low sun's long shadows cross
    /// the road and the facades in shapes that a change of the whole
    /// view's light, or one gradient across it, does not make. (Left out
    /// of the serialized config when 0, as `gradient`.)
    #[serde(skip_serializing_if = "is_zero")]
    pub shadow: f64,
}

fn is_zero(x: &f64) -> bool {
    *x == 0.0
}

impl Photometric {
    pub fn is_off(&self) -> bool {
        *self == Self::default()
    }

    /// Refuses strengths that cannot mean anything.
    pub fn validate(&self) -> Result<(), String> {
        for (field, v) in [
            ("brightness", self.brightness),
            ("contrast", self.contrast),
            ("gamma", self.gamma),
            ("temperature", self.temperature),
            ("desaturate", self.desaturate),
            ("blur", self.blur),
            ("gradient", self.gradient),
            ("erase", self.erase),
            ("shadow", self.shadow),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!(
                    "photometric.{field} must be a non-negative number, got {v}"
                ));
            }
        }
        for (field, v) in [
            ("desaturate", self.desaturate),
            ("erase", self.erase),
            ("shadow", self.shadow),
        ] {
            if v > 1.0 {
                return Err(format!("photometric.{field} must be at most 1, got {v}"));
            }
        }
        Ok(())
    }
}

/// `img` under one draw of every transform that is on (none drawn when off,
/// so recipes without augmentation keep their examples).
pub fn augment(img: &RgbImage, p: &Photometric, rng: &mut impl Rng) -> RgbImage {
    if p.is_off() {
        return img.clone();
    }
    let mut sym = |x: f64| {
        if x > 0.0 {
            rng.random_range(-x..x)
        } else {
            0.0
        }
    };
    let gain = sym(p.brightness).exp();
    let contrast = sym(p.contrast).exp();
    let gamma = sym(p.gamma).exp();
    let t = sym(p.temperature);
    let tint = [t.exp(), 1.0, (-t).exp()];
    let grey = if p.desaturate > 0.0 {
        rng.random_range(0.0..p.desaturate)
    } else {
        0.0
    };
    let sigma = if p.blur > 0.0 {
        rng.random_range(0.0..p.blur)
    } else {
        0.0
    };
    // Drawn last, so that recipes without it keep their other draws.
    let (w, h) = (f64::from(img.width()), f64::from(img.height()));
    let ramp = (p.gradient > 0.0).then(|| {
        let (g, theta) = (
            rng.random_range(0.0..p.gradient),
            rng.random_range(0.0..std::f64::consts::TAU),
        );
        // Per pixel along x and y, so that ⟨u, p⟩ spans [−1, 1] on each axis.
        [
            g * theta.cos() * 2.0 / w.max(1.0),
            g * theta.sin() * 2.0 / h.max(1.0),
        ]
    });
    // Drawn after the ramp, so that recipes without shadows keep their
    // draws; cast on the scene, before its light is changed.
    let shade = (p.shadow > 0.0 && rng.random_bool(p.shadow)).then(|| shadows(w, h, rng));
    let n = f64::from(img.width() * img.height()).max(1.0);
    let mean: f64 = img
        .pixels()
        .map(|px| px.0.iter().map(|&v| f64::from(v)).sum::<f64>() / 3.0)
        .sum::<f64>()
        / n
        / 255.0;
    let mut out = img.clone();
    for (x, y, px) in out.enumerate_pixels_mut() {
        // At pixel centres, so that the ramp is symmetric about the middle.
        let light = ramp.map_or(1.0, |[rx, ry]| {
            let (fx, fy) = (f64::from(x) + 0.5, f64::from(y) + 0.5);
            (rx * (fx - w / 2.0) + ry * (fy - h / 2.0)).exp()
        });
        let shaded = shade
            .as_ref()
            .map_or(1.0, |s| s[(y * img.width() + x) as usize]);
        let c: [f64; 3] = std::array::from_fn(|k| {
            let v = f64::from(px.0[k]) / 255.0 * shaded;
            let v = ((v - mean) * contrast + mean).clamp(0.0, 1.0);
            (v.powf(gamma) * gain * light * tint[k]).clamp(0.0, 1.0)
        });
        let y = 0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2];
        for (out, v) in px.0.iter_mut().zip(c) {
            *out = ((v + (y - v) * grey) * 255.0).round().clamp(0.0, 255.0) as u8;
        }
    }
    if sigma > 0.05 {
        out = image::imageops::blur(&out, sigma as f32);
    }
    // Drawn after everything else, so that recipes without it keep theirs.
    if p.erase > 0.0 && rng.random_bool(p.erase) {
        erase(&mut out, rng);
    }
    out
}

/// The light left at each pixel (row-major, `w` × `h`) under 1–3 shadows
/// ([`Photometric::shadow`]).
fn shadows(w: f64, h: f64, rng: &mut impl Rng) -> Vec<f64> {
    let (wi, hi) = (w as usize, h as usize);
    let mut light = vec![1.0; wi * hi];
    for _ in 0..rng.random_range(1..=3) {
        let dark = rng.random_range(0.35..0.75);
        let mut corners: [[f64; 2]; 4] = std::array::from_fn(|_| {
            [
                rng.random_range(-0.25..1.25) * w,
                rng.random_range(-0.25..1.25) * h,
            ]
        });
        // Ordered about their centroid: a simple polygon, then its hull.
        let (cx, cy) = (
            corners.iter().map(|c| c[0]).sum::<f64>() / 4.0,
            corners.iter().map(|c| c[1]).sum::<f64>() / 4.0,
        );
        corners.sort_by(|a, b| {
            (a[1] - cy)
                .atan2(a[0] - cx)
                .total_cmp(&(b[1] - cy).atan2(b[0] - cx))
        });
        let hull = convex_hull(&corners);
        for (i, l) in light.iter_mut().enumerate() {
            let p = [(i % wi) as f64 + 0.5, (i / wi) as f64 + 0.5];
            let sides: Vec<f64> = (0..hull.len())
                .map(|k| cross(hull[k], hull[(k + 1) % hull.len()], p))
                .collect();
            if sides.iter().all(|&v| v >= 0.0) || sides.iter().all(|&v| v <= 0.0) {
                *l *= dark;
            }
        }
    }
    light
}

/// (b − a) × (p − a): which side of the line a → b the point p is on.
fn cross(a: [f64; 2], b: [f64; 2], p: [f64; 2]) -> f64 {
    (b[0] - a[0]) * (p[1] - a[1]) - (b[1] - a[1]) * (p[0] - a[0])
}

/// The convex hull of four corners ordered by angle about their centroid
/// (a simple quadrilateral): all four, or, when one lies inside the
/// triangle of the other three, that triangle.
fn convex_hull(corners: &[[f64; 2]; 4]) -> Vec<[f64; 2]> {
    (0..4)
        .filter(|&i| {
            let [a, b, c] = [1, 2, 3].map(|k| corners[(i + k) % 4]);
            let p = corners[i];
            let s = [cross(a, b, p), cross(b, c, p), cross(c, a, p)];
            !(s.iter().all(|&v| v > 0.0) || s.iter().all(|&v| v < 0.0))
        })
        .map(|i| corners[i])
        .collect()
}

/// Paints 10–25 rectangles of 10–20% of each side the image's mean colour.
fn erase(img: &mut RgbImage, rng: &mut impl Rng) {
    let (w, h) = img.dimensions();
    let mean = rewag_net::preprocess::mean_colour(img);
    for _ in 0..rng.random_range(10..=25) {
        let side = |full: u32, rng: &mut dyn rand::RngCore| {
            ((f64::from(full) * rng.random_range(0.1..0.2)).round() as u32).clamp(1, full)
        };
        let (rw, rh) = (side(w, rng), side(h, rng));
        let (x0, y0) = (rng.random_range(0..=w - rw), rng.random_range(0..=h - rh));
        for y in y0..y0 + rh {
            for x in x0..x0 + rw {
                img.put_pixel(x, y, image::Rgb(mean));
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;

    fn gradient() -> RgbImage {
        RgbImage::from_fn(32, 16, |x, y| {
            image::Rgb([(x * 8) as u8, (y * 16) as u8, 128])
        })
    }

    const STRONG: Photometric = Photometric {
        brightness: 0.7,
        contrast: 0.5,
        gamma: 0.4,
        temperature: 0.3,
        desaturate: 0.6,
        blur: 1.5,
        gradient: 0.8,
        erase: 0.5,
        shadow: 0.5,
    };

    #[test]
    fn the_same_seed_gives_the_same_view_and_another_seed_another() {
        let img = gradient();
        let a = augment(&img, &STRONG, &mut Pcg64Mcg::seed_from_u64(4));
        let b = augment(&img, &STRONG, &mut Pcg64Mcg::seed_from_u64(4));
        let c = augment(&img, &STRONG, &mut Pcg64Mcg::seed_from_u64(5));
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, img);
    }

    #[test]
    fn off_draws_nothing_and_changes_nothing() {
        let img = gradient();
        let mut rng = Pcg64Mcg::seed_from_u64(4);
        assert_eq!(augment(&img, &Photometric::default(), &mut rng), img);
        // The generator is where it started.
        assert_eq!(
            rng.random::<u64>(),
            Pcg64Mcg::seed_from_u64(4).random::<u64>()
        );
    }

    #[test]
    fn brightness_alone_spans_darker_and_brighter_views() {
        let img = RgbImage::from_pixel(8, 8, image::Rgb([100, 100, 100]));
        let p = Photometric {
            brightness: 0.7,
            ..Photometric::default()
        };
        let mut rng = Pcg64Mcg::seed_from_u64(1);
        let levels: Vec<u8> = (0..200)
            .map(|_| augment(&img, &p, &mut rng).get_pixel(0, 0).0[0])
            .collect();
        let (lo, hi) = (*levels.iter().min().unwrap(), *levels.iter().max().unwrap());
        // ×e^±0.7: from 50 to 201.
        assert!(lo < 60 && hi > 185, "levels {lo}…{hi}");
        assert!(lo >= 49 && hi <= 202, "levels {lo}…{hi}");
    }

    #[test]
    fn a_gradient_lights_one_side_and_darkens_the_other() {
        let img = RgbImage::from_pixel(16, 16, image::Rgb([100, 100, 100]));
        let p = Photometric {
            gradient: 1.0,
            ..Photometric::default()
        };
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        let mut spans = Vec::new();
        for _ in 0..50 {
            let out = augment(&img, &p, &mut rng);
            let v: Vec<f64> = out.pixels().map(|px| f64::from(px.0[0])).collect();
            let (lo, hi) = v
                .iter()
                .fold((255.0f64, 0.0f64), |(lo, hi), &x| (lo.min(x), hi.max(x)));
            // The mean light stays near the input's: the ramp is centred.
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            assert!((90.0..=120.0).contains(&mean), "mean {mean}");
            // No more than ×e^±g·(|cos θ| + |sin θ|) ≤ e^±√2 at the corners.
            assert!(lo >= 100.0 * (-(2f64.sqrt())).exp() - 1.0, "{lo}");
            spans.push(hi - lo);
        }
        // Some draws are nearly flat (g near 0), others strong.
        let most = spans.iter().cloned().fold(0.0, f64::max);
        let least = spans.iter().cloned().fold(255.0, f64::min);
        assert!(most > 100.0 && least < 30.0, "spans {least}…{most}");
    }

    /// Erasing paints some rectangles the view's mean and leaves the rest;
    /// at a chance of 1 every view is erased, at 0.3 about a third.
    #[test]
    fn erasing_hides_parts_of_some_views() {
        let img = gradient();
        let all = Photometric {
            erase: 1.0,
            ..Photometric::default()
        };
        let mut rng = Pcg64Mcg::seed_from_u64(6);
        for _ in 0..20 {
            let out = augment(&img, &all, &mut rng);
            let changed = out
                .pixels()
                .zip(img.pixels())
                .filter(|(a, b)| a != b)
                .count();
            let share = changed as f64 / f64::from(img.width() * img.height());
            // 10–25 holes of 1–4% each, overlapping: 10% to 65% of the view.
            assert!((0.08..0.7).contains(&share), "{share}");
        }
        let some = Photometric {
            erase: 0.3,
            ..Photometric::default()
        };
        let erased = changed_of_300(&img, &some, &mut rng);
        assert!((60..120).contains(&erased), "{erased} of 300");
    }

    /// A shadowed view is darker where the shadows fall and unchanged
    /// elsewhere, never brighter; at a chance of 0.3 about a third of the
    /// views have shadows.
    #[test]
    fn shadows_darken_parts_of_some_views() {
        let img = RgbImage::from_pixel(64, 32, image::Rgb([200, 200, 200]));
        let all = Photometric {
            shadow: 1.0,
            ..Photometric::default()
        };
        let mut rng = Pcg64Mcg::seed_from_u64(8);
        let mut shares = Vec::new();
        for _ in 0..50 {
            let out = augment(&img, &all, &mut rng);
            let levels: Vec<u8> = out.pixels().map(|px| px.0[0]).collect();
            assert!(levels.iter().all(|&v| v <= 200));
            // One shadow leaves at most ×0.75; three at least ×0.35³.
            let dark = levels.iter().filter(|&&v| v < 200).count();
            assert!(levels.iter().all(|&v| v == 200 || (8..=151).contains(&v)));
            shares.push(dark as f64 / levels.len() as f64);
        }
        // Some views are mostly shadowed, some barely; on average a good
        // part of the view is.
        let mean = shares.iter().sum::<f64>() / shares.len() as f64;
        let most = shares.iter().cloned().fold(0.0, f64::max);
        let least = shares.iter().cloned().fold(1.0, f64::min);
        assert!((0.2..0.8).contains(&mean), "mean share {mean}");
        assert!(most > 0.6 && least < 0.2, "shares {least}…{most}");
        let some = Photometric {
            shadow: 0.3,
            ..Photometric::default()
        };
        let shadowed = changed_of_300(&img, &some, &mut rng);
        assert!((60..120).contains(&shadowed), "{shadowed} of 300");
    }

    /// Of 300 augmentations of `img` by `p`, how many change it: an
    /// option's rate.
    fn changed_of_300(img: &RgbImage, p: &Photometric, rng: &mut Pcg64Mcg) -> usize {
        (0..300).filter(|_| augment(img, p, rng) != *img).count()
    }

    /// The hull of a convex quadrilateral is all of it; of a concave one,
    /// the triangle of its outer corners.
    #[test]
    fn a_concave_corner_leaves_the_hull() {
        let square = [[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]];
        assert_eq!(convex_hull(&square).len(), 4);
        let dart = [[0.0, 0.0], [4.0, 0.0], [1.0, 1.0], [0.0, 4.0]];
        assert_eq!(convex_hull(&dart), vec![[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]]);
    }

    #[test]
    fn nonsense_strengths_are_refused() {
        for bad in [
            Photometric {
                gamma: -0.1,
                ..Photometric::default()
            },
            Photometric {
                blur: f64::NAN,
                ..Photometric::default()
            },
            Photometric {
                desaturate: 1.5,
                ..Photometric::default()
            },
            Photometric {
                gradient: -0.5,
                ..Photometric::default()
            },
            Photometric {
                erase: 1.5,
                ..Photometric::default()
            },
            Photometric {
                shadow: -0.1,
                ..Photometric::default()
            },
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
        assert!(STRONG.validate().is_ok());
    }
}
