//! Albedos of the city's materials (linear-ish RGB in [0, 1]).

use crate::layout::{Facade, Roof};
use crate::surface::Surface;

/// Ground cover albedo; `g` is texture grain in [0, 1).
#[inline]
pub fn surface(s: Surface, g: f32) -> [f32; 3] {
    let v = 0.9 + 0.2 * g;
    let c = match s {
        Surface::Asphalt => [0.22, 0.22, 0.23],
        Surface::LaneWhite | Surface::Crosswalk => [0.82, 0.82, 0.8],
        Surface::LaneYellow => [0.8, 0.66, 0.2],
        Surface::Curb => [0.6, 0.6, 0.58],
        Surface::Sidewalk => [0.58, 0.57, 0.54],
        Surface::Grass => [0.28, 0.42, 0.2],
        Surface::Yard => [0.32, 0.44, 0.22],
        Surface::Water => [0.1, 0.2, 0.27],
        Surface::Bank => [0.45, 0.42, 0.36],
        Surface::Plaza => [0.62, 0.6, 0.56],
        Surface::Concrete => [0.52, 0.51, 0.48],
        Surface::Parking => [0.3, 0.3, 0.31],
        Surface::ParkingLine => [0.8, 0.8, 0.78],
        Surface::Path => [0.6, 0.55, 0.45],
    };
    let v = if matches!(s, Surface::Grass | Surface::Yard) {
        0.75 + 0.5 * g
    } else {
        v
    };
    [c[0] * v, c[1] * v, c[2] * v]
}

pub fn facade(f: Facade, tint: [f32; 3]) -> [f32; 3] {
    let c = match f {
        Facade::Glass => [0.3, 0.4, 0.46],
        Facade::Concrete => [0.66, 0.65, 0.62],
        Facade::Brick => [0.55, 0.3, 0.22],
        Facade::Stucco => [0.84, 0.78, 0.66],
        Facade::Siding => [0.7, 0.72, 0.74],
        Facade::Metal => [0.56, 0.6, 0.64],
    };
    std::array::from_fn(|i| (c[i] * tint[i]).min(1.0))
}

pub fn roof(r: Roof, tint: [f32; 3]) -> [f32; 3] {
    let c = match r {
        Roof::Gravel => [0.6, 0.59, 0.56],
        Roof::Tar => [0.26, 0.26, 0.27],
        Roof::Shingle => [0.32, 0.29, 0.28],
        Roof::Tile => [0.62, 0.33, 0.24],
        Roof::Metal => [0.72, 0.74, 0.75],
        Roof::Green => [0.3, 0.42, 0.26],
    };
    let t = (tint[0] + tint[1] + tint[2]) / 3.0;
    std::array::from_fn(|i| (c[i] * t).min(1.0))
}

pub fn foliage(tint: f32, g: f32) -> [f32; 3] {
    let v = tint * (0.75 + 0.5 * g);
    [0.16 * v, 0.3 * v, 0.12 * v]
}

pub const TRUNK: [f32; 3] = [0.25, 0.2, 0.16];
