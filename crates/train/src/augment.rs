//! Photometric augmentation of the (sunny) training views, so that a model
//! trained on bright light meets overcast and dusk frames it never saw:
//! brightness, contrast, gamma, colour temperature, saturation and blur,
//! each drawn per view from the example's own generator (so a batch stays a
//! function of its step). Fancy PCA ([`crate::fancy_pca`]) is the paper's
//! colour shift; these change the light itself.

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
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!(
                    "photometric.{field} must be a non-negative number, got {v}"
                ));
            }
        }
        if self.desaturate > 1.0 {
            return Err(format!(
                "photometric.desaturate must be at most 1, got {}",
                self.desaturate
            ));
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
    let n = f64::from(img.width() * img.height()).max(1.0);
    let mean: f64 = img
        .pixels()
        .map(|px| px.0.iter().map(|&v| f64::from(v)).sum::<f64>() / 3.0)
        .sum::<f64>()
        / n
        / 255.0;
    let mut out = img.clone();
    for px in out.pixels_mut() {
        let c: [f64; 3] = std::array::from_fn(|k| {
            let v = f64::from(px.0[k]) / 255.0;
            let v = ((v - mean) * contrast + mean).clamp(0.0, 1.0);
            (v.powf(gamma) * gain * tint[k]).clamp(0.0, 1.0)
        });
        let y = 0.299 * c[0] + 0.587 * c[1] + 0.114 * c[2];
        for (out, v) in px.0.iter_mut().zip(c) {
            *out = ((v + (y - v) * grey) * 255.0).round().clamp(0.0, 255.0) as u8;
        }
    }
    if sigma > 0.05 {
        out = image::imageops::blur(&out, sigma as f32);
    }
    out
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
        ] {
            assert!(bad.validate().is_err(), "{bad:?}");
        }
        assert!(STRONG.validate().is_ok());
    }
}
