//! Lighting conditions: sunny, overcast, dusk.
//!
//! The paper's Fancy PCA result is about ground frames taken in other light
//! than the training frames, so each condition changes brightness, contrast
//! and colour cast, not only the sun.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Condition {
    #[default]
    Sunny,
    Overcast,
    Dusk,
}

impl std::str::FromStr for Condition {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "sunny" => Ok(Self::Sunny),
            "overcast" => Ok(Self::Overcast),
            "dusk" => Ok(Self::Dusk),
            _ => Err(format!(
                "unknown condition {s:?} (expected sunny, overcast or dusk)"
            )),
        }
    }
}

impl std::fmt::Display for Condition {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Sunny => "sunny",
            Self::Overcast => "overcast",
            Self::Dusk => "dusk",
        })
    }
}

/// Everything a renderer needs to light a scene.
#[derive(Debug, Clone, Copy)]
pub struct Lighting {
    /// Unit vector towards the sun (east, north, up).
    pub sun: [f64; 3],
    pub sun_colour: [f32; 3],
    /// Light from the sky on a surface facing up, and on any surface.
    pub ambient: [f32; 3],
    /// How dark a shadow is: 0 = none, 1 = black.
    pub shadow: f32,
    pub sky_zenith: [f32; 3],
    pub sky_horizon: [f32; 3],
    /// Distance at which haze hides about two thirds of a surface, metres.
    pub haze_distance: f64,
    /// Final colour transform: (c − 0.5)·contrast + 0.5 + offset, times cast.
    pub contrast: f32,
    pub offset: f32,
    pub cast: [f32; 3],
    pub saturation: f32,
}

/// Unit vector towards a sun at `azimuth_deg` (clockwise from north) and
/// `elevation_deg` above the horizon, in (east, north, up).
fn sun(azimuth_deg: f64, elevation_deg: f64) -> [f64; 3] {
    let (az, el) = (azimuth_deg.to_radians(), elevation_deg.to_radians());
    [az.sin() * el.cos(), az.cos() * el.cos(), el.sin()]
}

impl Condition {
    pub fn lighting(self) -> Lighting {
        match self {
            Self::Sunny => Lighting {
                sun: sun(150.0, 55.0),
                sun_colour: [1.0, 0.97, 0.9],
                ambient: [0.38, 0.42, 0.5],
                shadow: 0.55,
                sky_zenith: [0.28, 0.48, 0.85],
                sky_horizon: [0.72, 0.82, 0.93],
                haze_distance: 900.0,
                contrast: 1.05,
                offset: 0.0,
                cast: [1.0, 1.0, 1.0],
                saturation: 1.05,
            },
            Self::Overcast => Lighting {
                sun: sun(170.0, 40.0),
                sun_colour: [0.25, 0.25, 0.26],
                ambient: [0.62, 0.63, 0.66],
                shadow: 0.12,
                sky_zenith: [0.62, 0.64, 0.67],
                sky_horizon: [0.78, 0.79, 0.8],
                haze_distance: 380.0,
                contrast: 0.75,
                offset: -0.06,
                cast: [0.96, 0.98, 1.02],
                saturation: 0.6,
            },
            Self::Dusk => Lighting {
                sun: sun(250.0, 8.0),
                sun_colour: [0.85, 0.5, 0.28],
                ambient: [0.2, 0.2, 0.3],
                shadow: 0.45,
                sky_zenith: [0.14, 0.16, 0.35],
                sky_horizon: [0.95, 0.55, 0.35],
                haze_distance: 600.0,
                contrast: 0.9,
                offset: -0.12,
                cast: [1.06, 0.92, 0.86],
                saturation: 0.9,
            },
        }
    }
}

impl Lighting {
    /// The same light with the sun at another place in the sky: azimuth
    /// clockwise from north and elevation above the horizon, degrees (a
    /// sunny day at another hour; the sky's colours stay).
    pub fn with_sun(mut self, azimuth_deg: f64, elevation_deg: f64) -> Self {
        self.sun = sun(azimuth_deg, elevation_deg);
        self
    }

    /// Light arriving on a surface with unit normal `n`, in or out of shadow.
    #[inline]
    pub fn irradiance(&self, n: [f64; 3], lit: f32) -> [f32; 3] {
        let sky = 0.75 + 0.25 * n[2] as f32;
        let direct =
            ((n[0] * self.sun[0] + n[1] * self.sun[1] + n[2] * self.sun[2]).max(0.0)) as f32 * lit;
        std::array::from_fn(|c| self.ambient[c] * sky + self.sun_colour[c] * direct)
    }

    /// Sky colour for a view direction with elevation sine `s` and the cosine
    /// of its angle to the sun.
    #[inline]
    pub fn sky(&self, s: f32, to_sun: f32) -> [f32; 3] {
        let t = s.clamp(0.0, 1.0).powf(0.6);
        let glow = to_sun.max(0.0).powi(24) * 0.6;
        std::array::from_fn(|c| {
            self.sky_horizon[c]
                + (self.sky_zenith[c] - self.sky_horizon[c]) * t
                + glow * self.sun_colour[c]
        })
    }

    /// The camera's response: contrast, offset, saturation and colour cast,
    /// then 8-bit quantization.
    #[inline]
    pub fn expose(&self, c: [f32; 3]) -> [u8; 3] {
        let grey = 0.3 * c[0] + 0.59 * c[1] + 0.11 * c[2];
        std::array::from_fn(|i| {
            let v = grey + (c[i] - grey) * self.saturation;
            let v = ((v - 0.5) * self.contrast + 0.5 + self.offset) * self.cast[i];
            (v.clamp(0.0, 1.0) * 255.0 + 0.5) as u8
        })
    }
}
