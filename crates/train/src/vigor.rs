//! Training examples from a VIGOR dataset (`DESIGN.md` §7): its labelled
//! samples, each panorama cropped to the field of view at a random heading,
//! the labelled positive and semi-positive tiles at their offsets, and
//! another tile of the city as the hard negative.

use crate::pairs::{Example, PairConfig};
use image::RgbImage;
use rand::Rng;
use rewag_geo::Enu;

/// Examples from a VIGOR dataset: its labelled samples and, per city, its
/// satellite tiles (for hard negatives).
pub struct VigorExamples {
    pub data: rewag_data::vigor::Vigor,
    pub samples: Vec<rewag_data::vigor::Sample>,
    pub tiles: std::collections::BTreeMap<String, Vec<String>>,
}

fn read_rgb(path: &std::path::Path) -> Result<RgbImage, rewag_data::DataError> {
    image::open(path)
        .map(|i| i.to_rgb8())
        .map_err(|e| rewag_data::DataError::file(path, e.to_string()))
}

impl VigorExamples {
    /// Indexes the training samples of `cities` (same-area) or VIGOR's
    /// fixed cross-area training cities.
    pub fn open(
        data: rewag_data::vigor::Vigor,
        protocol: rewag_data::vigor::Protocol,
        cities: &[&str],
    ) -> Result<Self, rewag_data::DataError> {
        let samples = data.samples(protocol, rewag_data::vigor::Part::Train, cities)?;
        let mut tiles = std::collections::BTreeMap::new();
        for s in &samples {
            if !tiles.contains_key(&s.city) {
                let list = data.satellite_list(&s.city)?;
                tiles.insert(s.city.clone(), list.into_iter().map(|(n, _)| n).collect());
            }
        }
        if samples.is_empty() {
            return Err(rewag_data::DataError::file(
                &data.root,
                "no training samples in this VIGOR folder".to_string(),
            ));
        }
        Ok(Self {
            data,
            samples,
            tiles,
        })
    }

    /// One example: a random sample, its panorama cropped to the FOV at a
    /// random heading, its positive and a semi-positive tile at their
    /// labelled offsets, and another tile of the city as hard negative.
    pub fn example(
        &self,
        cfg: &PairConfig,
        rng: &mut impl Rng,
    ) -> Result<Example, rewag_data::DataError> {
        let s = &self.samples[rng.random_range(0..self.samples.len())];
        let pano = read_rgb(&self.data.panorama_path(s))?;
        let heading: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let fov = cfg.fov(rng);
        let ground = rewag_data::crop::panorama(
            &pano,
            heading.to_degrees(),
            fov,
            cfg.ground_size[0],
            cfg.ground_size[1],
        );
        let positive = read_rgb(&self.data.satellite_path(&s.city, &s.positive.tile))?;
        // The tile side in metres: the image's width at the city's scale.
        let side = f64::from(positive.width())
            * rewag_data::vigor::metres_per_pixel(&s.city, s.position.lat);
        let rel = |l: &rewag_data::vigor::TileLabel| [l.offset.x / side, l.offset.y / side];
        let semi = &s.semi_positives[rng.random_range(0..3)];
        let labelled: Vec<&str> = std::iter::once(&s.positive)
            .chain(&s.semi_positives)
            .map(|l| l.tile.as_str())
            .collect();
        let list = &self.tiles[&s.city];
        let hard = loop {
            let t = &list[rng.random_range(0..list.len())];
            if !labelled.contains(&t.as_str()) || list.len() <= labelled.len() {
                break t;
            }
        };
        Ok(Example {
            fov_deg: fov,
            position: Enu::new(0.0, 0.0),
            heading,
            ground,
            positive_offset: rel(&s.positive),
            positive,
            semi_offset: rel(semi),
            semi: Some(read_rgb(&self.data.satellite_path(&s.city, &semi.tile))?),
            hard: Some(read_rgb(&self.data.satellite_path(&s.city, hard))?),
            hard_centre: Enu::new(0.0, 0.0),
            turned: None,
            up: None,
            mirrored: false,
        })
    }
}
