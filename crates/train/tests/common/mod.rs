//! What the batch tests share: a small grid city, small views and tiles,
//! examples at given poses, a tensor's values.
#![allow(dead_code)] // each test binary uses its own part

use rand_pcg::Pcg64Mcg;
use rewag_geo::Enu;
use rewag_train::pairs::{example_at, Example, ExampleTiles, PairConfig};
use rewag_world::{City, CityConfig, Style};

pub fn city() -> City {
    city_of(31)
}

pub fn city_of(seed: u64) -> City {
    City::new(CityConfig {
        seed,
        style: Style::Grid,
        size: 1500.0,
        origin: None,
    })
    .unwrap()
}

pub fn small_pairs() -> PairConfig {
    PairConfig {
        tile_px: 32,
        ground_size: [32, 16],
        ..PairConfig::default()
    }
}

/// One example at each of `poses`.
pub fn examples(city: &City, cfg: &PairConfig, poses: &[Enu], rng: &mut Pcg64Mcg) -> Vec<Example> {
    poses
        .iter()
        .map(|&p| example_at(city, cfg, p, ExampleTiles::ALL, rng))
        .collect()
}

/// A tensor's values, row-major.
pub fn values<const D: usize>(t: burn::tensor::Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
}
