//! Where examples come from ([`ExampleSource`]: the synthetic training
//! cities or a VIGOR dataset) and the examples of each step, a function of
//! the configuration and the step alone (each example has its own generator), so that a batch is the same
//! for any number of threads, after any resume, and whether it was rendered
//! ahead on a worker thread ([`Prefetch`]) or on the spot.

use crate::config::TrainConfig;
use crate::pairs::{anywhere_tile, example, example_at, road_position, road_position_near};
use crate::pairs::{AnywhereTile, Example, ExampleTiles};
use crate::trainer::TrainError;
use crate::vigor::VigorExamples;
use image::RgbImage;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;
use rewag_world::{City, CityConfig, Condition, Style};
use std::sync::mpsc::{sync_channel, Receiver};
use std::time::Instant;

/// Where training examples come from.
pub enum ExampleSource {
    Cities(Vec<City>),
    Vigor(VigorExamples),
}

impl ExampleSource {
    pub fn open(cfg: &TrainConfig) -> Result<Self, TrainError> {
        Ok(match &cfg.vigor {
            None => {
                let mut cities = training_cities(cfg)?;
                if cfg.orthophotos {
                    let (side, px) = (cfg.pairs.tile_side, cfg.pairs.tile_px);
                    cities
                        .par_iter_mut()
                        .for_each(|c| c.keep_orthophoto(side, px, Condition::Sunny));
                }
                Self::Cities(cities)
            }
            Some(v) => {
                let cities: Vec<&str> = v.cities.iter().map(String::as_str).collect();
                let protocol = if v.cross_area {
                    rewag_data::vigor::Protocol::CrossArea
                } else {
                    rewag_data::vigor::Protocol::SameArea
                };
                Self::Vigor(VigorExamples::open(
                    rewag_data::vigor::Vigor::new(&v.root, v.corrected),
                    protocol,
                    &cities,
                )?)
            }
        })
    }
}

/// The training cities: `cfg.city` and the next seeds, alternating style.
pub fn training_cities(cfg: &TrainConfig) -> Result<Vec<City>, TrainError> {
    (0..cfg.cities.max(1) as u64)
        .map(|k| {
            let flip = if cfg.city.style == Style::Grid {
                Style::Organic
            } else {
                Style::Grid
            };
            let style = if k % 2 == 0 { cfg.city.style } else { flip };
            City::new(CityConfig {
                seed: cfg.city.seed + k,
                style,
                ..cfg.city
            })
            .map_err(|e| TrainError::Config(e.to_string()))
        })
        .collect()
}

/// What step `step` trains on before mining: its examples (with the index
/// of their city) and its anywhere tiles.
pub struct StepInput {
    pub step: usize,
    pub batch: Vec<(usize, Example)>,
    pub anywhere: Vec<AnywhereTile>,
    /// Seconds its rendering took (on whichever thread rendered it).
    pub render_seconds: f64,
}

impl StepInput {
    /// Renders step `step`'s examples and anywhere tiles.
    pub fn render(
        cfg: &TrainConfig,
        source: &ExampleSource,
        step: usize,
    ) -> Result<Self, TrainError> {
        let start = Instant::now();
        let batch = batch_at(cfg, source, step)?;
        let anywhere = anywhere_at(cfg, source, step);
        Ok(Self {
            step,
            batch,
            anywhere,
            render_seconds: start.elapsed().as_secs_f64(),
        })
    }
}

/// Steps rendered ahead, in order, on a worker thread of `scope`, so that
/// the network never waits for its examples while the renderer keeps up.
/// At most `depth` steps wait rendered; dropping the [`Prefetch`] stops the
/// worker after the step it is rendering.
pub struct Prefetch {
    rx: Receiver<Result<StepInput, TrainError>>,
}

impl Prefetch {
    pub fn start<'scope, 'env: 'scope>(
        scope: &'scope std::thread::Scope<'scope, 'env>,
        cfg: &'env TrainConfig,
        source: &'env ExampleSource,
        steps: std::ops::Range<usize>,
        depth: usize,
    ) -> Self {
        let (tx, rx) = sync_channel(depth.max(1));
        scope.spawn(move || {
            for step in steps {
                let input = StepInput::render(cfg, source, step);
                let failed = input.is_err();
                if tx.send(input).is_err() || failed {
                    break;
                }
            }
        });
        Self { rx }
    }

    /// The next step's input (in the order of the range given to `start`).
    pub fn next(&self) -> Option<Result<StepInput, TrainError>> {
        self.rx.recv().ok()
    }
}

pub(crate) fn seeded(seed: u64, a: u64, b: u64) -> Pcg64Mcg {
    Pcg64Mcg::seed_from_u64(
        seed.wrapping_mul(1_000_003)
            .wrapping_add(a.wrapping_mul(0x9e37_79b9_7f4a_7c15))
            .wrapping_add(b),
    )
}

/// The examples of step `step` (with the index of their city): each has
/// its own generator, so a batch is the same for any number of threads and
/// after any resume.
pub fn batch_at(
    cfg: &TrainConfig,
    source: &ExampleSource,
    step: usize,
) -> Result<Vec<(usize, Example)>, TrainError> {
    // The centre of the batch's square, when batches are local.
    let centre = match source {
        ExampleSource::Cities(cities) if cfg.batch_area > 0.0 => Some(road_position(
            &cities[step % cities.len()],
            &mut seeded(cfg.seed, 5, step as u64),
        )),
        _ => None,
    };
    // Mined hard negatives replace the drawn ones (rendered only where
    // mining finds none: `train_step`).
    let tiles = ExampleTiles {
        semi: cfg.loss_at(step).uses_semis(),
        hard: cfg.mining_pool == 0,
        heading_bins: cfg.net.heading_bins,
        turned: cfg.wrong_heading_negatives,
    };
    (0..cfg.batch)
        .into_par_iter()
        .map(|i| {
            let k = step * cfg.batch + i;
            let mut rng = seeded(cfg.seed, 1, k as u64);
            let (c, mut e) = match source {
                ExampleSource::Cities(cities) => {
                    // One city per batch: the in-batch negatives are other
                    // places of the same city, so the network must tell
                    // places apart, not cities (whose styles differ).
                    let c = step % cities.len();
                    let city = &cities[c];
                    let e = match centre {
                        Some(centre) => {
                            let half = cfg.batch_area / 2.0;
                            let p = road_position_near(city, centre, half, &mut rng);
                            example_at(city, &cfg.pairs, p, tiles, &mut rng)
                        }
                        None => example(city, &cfg.pairs, tiles, &mut rng),
                    };
                    (c, e)
                }
                ExampleSource::Vigor(v) => (usize::MAX, v.example(&cfg.pairs, &mut rng)?),
            };
            e.ground = augmented(cfg, e.ground, &mut rng);
            // Laid out as the model takes any view: after the light has
            // changed, as a camera's frame is.
            e.ground = rewag_net::preprocess::ground_view(e.ground, e.fov_deg, &cfg.net);
            Ok((c, e))
        })
        .collect()
}

/// A training view under the recipe's colour augmentation: Fancy PCA, then
/// the photometric transforms (each skipped, drawing nothing, when off).
pub fn augmented(cfg: &TrainConfig, mut ground: RgbImage, rng: &mut impl rand::Rng) -> RgbImage {
    if cfg.fancy_pca > 0.0 {
        ground = crate::fancy_pca::augment(&ground, cfg.fancy_pca, rng);
    }
    if !cfg.photometric.is_off() {
        ground = crate::augment::augment(&ground, &cfg.photometric, rng);
    }
    ground
}

/// The anywhere tiles of step `step` (`TrainConfig::anywhere_negatives`),
/// from the batch's city, each with its own generator as the examples.
pub fn anywhere_at(cfg: &TrainConfig, source: &ExampleSource, step: usize) -> Vec<AnywhereTile> {
    let ExampleSource::Cities(cities) = source else {
        return Vec::new();
    };
    let city = &cities[step % cities.len()];
    (0..cfg.anywhere_negatives)
        .into_par_iter()
        .map(|j| {
            let k = step * cfg.anywhere_negatives + j;
            anywhere_tile(city, &cfg.pairs, &mut seeded(cfg.seed, 6, k as u64))
        })
        .collect()
}

/// FNV-1a over each example's city, position, heading and tile offsets.
pub fn batch_digest(batch: &[(usize, Example)]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325u64;
    let mut eat = |v: u64| {
        for b in v.to_le_bytes() {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    };
    for (c, e) in batch {
        eat(*c as u64);
        for v in [
            e.position.x,
            e.position.y,
            e.heading,
            e.positive_offset[0],
            e.positive_offset[1],
            e.semi_offset[0],
            e.semi_offset[1],
        ] {
            eat(v.to_bits());
        }
    }
    h
}
