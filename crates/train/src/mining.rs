//! Hard-negative mining: a pool of tiles described by the current model at
//! the start of each epoch, from which each example takes the tile it
//! scores highest among those that do not contain its pose.

use crate::config::TrainConfig;
use crate::pairs::{anywhere_tile, road_position, tile, tile_up, Example};
use crate::sampling::seeded;
use crate::step::ground_pass;
use burn::tensor::{Tensor, TensorData};
use image::RgbImage;
use rand::Rng;
use rayon::prelude::*;
use rewag_geo::Enu;
use rewag_net::Model;
use rewag_world::{turn_square, City, Condition};

/// The hard-negative pool of one epoch: tiles of the training cities
/// (centred near roads, or anywhere with `mining_anywhere`), with the
/// current model's descriptors.
pub struct Pool {
    pub(crate) tiles: Vec<(usize, Enu, RgbImage)>,
    /// For a model with heading bins, each tile's render wide enough to
    /// turn ([`City::square_for_turns`]): a mined negative is then turned
    /// from it, byte for byte the tile [`tile_up`] would render, without a
    /// render per example and step. Empty for a north-up model.
    pub(crate) wide: Vec<RgbImage>,
    descriptors: Descriptors,
}

/// The pool's unit descriptors that mining scores the views against.
#[derive(Clone)]
enum Descriptors {
    /// Of the north-up tiles, [tiles, D] (boxed: a tensor handle is large).
    NorthUp(Box<Tensor<2>>),
    /// With `TrainConfig::mining_turns`: of every tile in each turn of the
    /// model, [turn][tile][D] row-major.
    Turned(Vec<f32>),
}

impl Pool {
    pub fn draw(model: &Model, cities: &[City], cfg: &TrainConfig, epoch: usize) -> Self {
        let t = cfg.pairs.tile_side;
        let tiles: Vec<(usize, Enu, RgbImage)> = (0..cfg.mining_pool)
            .into_par_iter()
            .map(|k| {
                let mut rng = seeded(cfg.seed, 4 + epoch as u64, k as u64);
                let c = k % cities.len();
                if cfg.mining_anywhere {
                    let a = anywhere_tile(&cities[c], &cfg.pairs, &mut rng);
                    return (c, a.centre, a.image);
                }
                let p = road_position(&cities[c], &mut rng);
                let centre = cities[c].snap_tile_centre(
                    Enu::new(
                        p.x + rng.random_range(-0.5..0.5) * t,
                        p.y + rng.random_range(-0.5..0.5) * t,
                    ),
                    t,
                    cfg.pairs.tile_px,
                );
                (c, centre, tile(&cities[c], &cfg.pairs, centre))
            })
            .collect();
        let c = &model.config;
        let wide = if c.heading_bins > 0 {
            tiles
                .par_iter()
                .map(|(city, centre, _)| {
                    cities[*city].square_for_turns(*centre, t, cfg.pairs.tile_px, Condition::Sunny)
                })
                .collect()
        } else {
            Vec::new()
        };
        let describe = |images: &[&RgbImage]| {
            images
                .chunks(64)
                .flat_map(|chunk| model.tile_descriptors(chunk))
                .collect::<Vec<f32>>()
        };
        let descriptors = if cfg.mining_turns && c.heading_bins > 0 {
            let px = cfg.pairs.tile_px;
            let turned = c.turn_ups().into_iter().flat_map(|up| {
                let images: Vec<RgbImage> =
                    wide.par_iter().map(|w| turn_square(w, px, up)).collect();
                describe(&images.iter().collect::<Vec<_>>())
            });
            Descriptors::Turned(turned.collect())
        } else {
            let images: Vec<&RgbImage> = tiles.iter().map(|(_, _, img)| img).collect();
            Descriptors::NorthUp(Box::new(Tensor::from_data(
                TensorData::new(describe(&images), [tiles.len(), c.descriptor_dim()]),
                &model.device,
            )))
        };
        Self {
            tiles,
            wide,
            descriptors,
        }
    }

    /// The same pool without its wide renders, so that each mined turned
    /// negative is rendered afresh (what mining did before session 37):
    /// the reference `rewag bench train` times mining against.
    pub fn rendering_each_negative(&self) -> Self {
        Self {
            tiles: self.tiles.clone(),
            wide: Vec::new(),
            descriptors: self.descriptors.clone(),
        }
    }

    /// Replaces each example's hard negative by the pool tile of its own
    /// city it scores highest (at a random in-tile offset, as a particle
    /// there would see it), among tiles at least a tile side from its pose.
    pub fn mine(
        &self,
        model: &Model,
        cities: &[City],
        batch: &mut [(usize, Example)],
        cfg: &TrainConfig,
        rng: &mut impl Rng,
    ) {
        let examples: Vec<&Example> = batch.iter().map(|(_, e)| e).collect();
        let basis = ground_pass(model, &examples);
        self.mine_with(model, basis, cities, batch, cfg, rng);
    }

    /// [`mine`](Self::mine) with the batch's views already through
    /// `model`'s ground branch ([`ground_pass`]: [B, 1 + d, D], on
    /// `model`'s device), as the training step has them.
    pub fn mine_with(
        &self,
        model: &Model,
        basis: Tensor<3>,
        cities: &[City],
        batch: &mut [(usize, Example)],
        cfg: &TrainConfig,
        rng: &mut impl Rng,
    ) {
        let c = &model.config;
        let t = cfg.pairs.tile_side;
        let [b, e, _] = basis.dims();
        let d = c.pose.dim();
        assert_eq!((b, e), (batch.len(), 1 + d), "one basis per example");
        // Every view's affine descriptor against every pool tile at once
        // (the shortcut of DESIGN.md §3): ⟨g0, ŝ⟩, Gᵀŝ and the Gram matrix
        // of [g0 | G] that gives ‖g(u)‖.
        let gram = values(basis.clone().matmul(basis.clone().swap_dims(1, 2)));
        let n = self.tiles.len();
        let dim = c.descriptor_dim();
        // North-up: every view against every tile at once, [B·e, tiles].
        // In each example's own turn: the views' basis rows on the host
        // ([B, e, D]), each mixed at the example's pose and dotted with the
        // pool's descriptors in that turn.
        let (coef, basis_rows) = match &self.descriptors {
            Descriptors::NorthUp(d) => (
                values(
                    basis
                        .reshape([b * e, dim])
                        .matmul((**d).clone().transpose()),
                ),
                Vec::new(),
            ),
            Descriptors::Turned(_) => (Vec::new(), values(basis)),
        };
        for (i, (city, ex)) in batch.iter_mut().enumerate() {
            let (bin, u) = c.encode_pose(
                ex.heading,
                rng.random_range(-0.5..0.5),
                rng.random_range(-0.5..0.5),
            );
            let ut: Vec<f32> = std::iter::once(1.0).chain(u[..d].iter().copied()).collect();
            let g = &gram[i * e * e..(i + 1) * e * e];
            let q: f32 = (0..e)
                .map(|r| ut[r] * (0..e).map(|s| g[r * e + s] * ut[s]).sum::<f32>())
                .sum();
            let norm = q.sqrt().max(1e-12);
            // The view's descriptor at this pose, unnormalized, in a turned pool.
            let mixed: Vec<f32> = match &self.descriptors {
                Descriptors::NorthUp(_) => Vec::new(),
                Descriptors::Turned(_) => {
                    let rows = &basis_rows[i * e * dim..(i + 1) * e * dim];
                    (0..dim)
                        .map(|k| (0..e).map(|r| ut[r] * rows[r * dim + k]).sum())
                        .collect()
                }
            };
            let score = |j: usize| -> f32 {
                match &self.descriptors {
                    Descriptors::NorthUp(_) => {
                        (0..e).map(|r| ut[r] * coef[(i * e + r) * n + j]).sum()
                    }
                    Descriptors::Turned(d) => {
                        let tile = &d[(bin * n + j) * dim..(bin * n + j + 1) * dim];
                        mixed.iter().zip(tile).map(|(a, b)| a * b).sum()
                    }
                }
            };
            let best = self
                .tiles
                .iter()
                .enumerate()
                .filter(|(_, (pc, centre, _))| {
                    *pc == *city
                        && (centre.x - ex.position.x)
                            .abs()
                            .max((centre.y - ex.position.y).abs())
                            >= t
                })
                .map(|(j, _)| (j, score(j) / norm))
                .max_by(|a, b| a.1.total_cmp(&b.1));
            if let Some((j, _)) = best {
                let (pc, centre, image) = &self.tiles[j];
                // The pool's tiles are north-up; a turned example's negative
                // is turned as its other tiles are.
                ex.hard = Some(match (ex.up, self.wide.get(j)) {
                    (None, _) => image.clone(),
                    (Some(up), Some(wide)) => turn_square(wide, cfg.pairs.tile_px, up),
                    (Some(_), None) => tile_up(&cities[*pc], &cfg.pairs, *centre, ex.up),
                });
            }
        }
    }
}

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data()
        .convert::<f32>()
        .as_slice::<f32>()
        .expect("f32")
        .to_vec()
}

#[cfg(test)]
mod tests {
    use super::Pool;
    use crate::config::TrainConfig;
    use crate::sampling::ExampleSource;
    use crate::sampling::{seeded, StepInput};
    use burn::tensor::Tensor;
    use rand::Rng;

    /// A small recipe of a tiny 4-bin model, 6 examples, a pool of 24.
    fn binned_recipe() -> TrainConfig {
        let mut net = rewag_net::NetConfig::tiny();
        net.heading_bins = 4;
        TrainConfig {
            batch: 6,
            mining_pool: 24,
            net,
            city: rewag_world::CityConfig {
                size: 800.0,
                ..TrainConfig::default().city
            },
            pairs: crate::pairs::PairConfig {
                tile_px: 32,
                ground_size: [32, 16],
                ..Default::default()
            },
            ..TrainConfig::default()
        }
    }

    /// With `mining_turns`, each example's mined negative is the pool tile
    /// of its city (a tile side or more from its pose) that the model
    /// scores highest turned to the example's heading bin, at the offset
    /// mining draws: checked against each candidate described afresh and
    /// scored through the localizer's shortcut.
    #[test]
    fn mining_in_the_examples_turn_takes_the_best_turned_tile() {
        use rewag_net::shortcut::FrameScorer;
        let cfg = TrainConfig {
            mining_turns: true,
            ..binned_recipe()
        };
        let mut model =
            rewag_net::Model::new(cfg.net.clone(), &burn::tensor::Device::flex(), 1).unwrap();
        // Head weights large enough for the pose to matter.
        let head = &mut model.net.ground_head;
        head.w1 = burn::module::Param::from_tensor((head.w1.val() * 60.0).detach());
        let source = ExampleSource::open(&cfg).unwrap();
        let ExampleSource::Cities(cities) = &source else {
            unreachable!("synthetic recipe")
        };
        let pool = Pool::draw(&model, cities, &cfg, 0);
        let super::Descriptors::Turned(turned) = &pool.descriptors else {
            panic!("mining_turns describes the pool in every turn")
        };
        assert_eq!(turned.len(), 4 * 24 * model.config.descriptor_dim());
        let mut batch = StepInput::render(&cfg, &source, 2).unwrap().batch;
        pool.mine(&model, cities, &mut batch, &cfg, &mut seeded(1, 3, 2));
        let mut offsets = seeded(1, 3, 2);
        let c = &model.config;
        let t = cfg.pairs.tile_side;
        let mut differs = 0;
        for (city, ex) in &batch {
            let (dx, dy) = (
                offsets.random_range(-0.5..0.5),
                offsets.random_range(-0.5..0.5),
            );
            let (bin, u) = c.encode_pose(ex.heading, dx, dy);
            let up = ex.up.expect("binned");
            assert!((up - c.turn_ups()[bin]).abs() < 1e-12);
            let scorer =
                FrameScorer::new(model.pose_basis(&model.view_frame(&ex.ground, ex.fov_deg)));
            let candidates: Vec<usize> = (0..pool.tiles.len())
                .filter(|&j| {
                    let (pc, centre, _) = &pool.tiles[j];
                    pc == city
                        && (centre.x - ex.position.x)
                            .abs()
                            .max((centre.y - ex.position.y).abs())
                            >= t
                })
                .collect();
            let score = |tile: &image::RgbImage| {
                scorer.similarity(&scorer.tile(&model.tile_descriptors(&[tile])), u)
            };
            let turned = |j: usize| rewag_world::turn_square(&pool.wide[j], cfg.pairs.tile_px, up);
            let argmax = |f: &dyn Fn(usize) -> f32| {
                *candidates
                    .iter()
                    .max_by(|&&a, &&b| f(a).total_cmp(&f(b)))
                    .expect("candidates")
            };
            let best = argmax(&|j| score(&turned(j)));
            assert_eq!(
                ex.hard.as_ref(),
                Some(&turned(best)),
                "the best tile in the example's turn"
            );
            // The north-up score picks another tile for some examples.
            let north = argmax(&|j| score(&pool.tiles[j].2));
            differs += usize::from(north != best);
        }
        assert!(
            differs > 0,
            "north-up scores pick the same tiles: the test shows nothing"
        );
    }

    /// Mining from the training step's own ground pass (the model on the
    /// autodiff tape, its values moved to the plain copy) takes the
    /// negatives mining's own pass through the plain copy takes.
    #[test]
    fn mining_from_the_steps_ground_pass_takes_the_same_negatives() {
        let cfg = TrainConfig {
            mining_turns: true,
            ..binned_recipe()
        };
        let taped =
            rewag_net::Model::new(cfg.net.clone(), &burn::tensor::Device::flex().autodiff(), 1)
                .unwrap();
        let plain = crate::trainer::inference_copy(&taped);
        let source = ExampleSource::open(&cfg).unwrap();
        let ExampleSource::Cities(cities) = &source else {
            unreachable!("synthetic recipe")
        };
        let pool = Pool::draw(&plain, cities, &cfg, 0);
        let input = StepInput::render(&cfg, &source, 2).unwrap();
        let mut own = input.batch.clone();
        pool.mine(&plain, cities, &mut own, &cfg, &mut seeded(1, 3, 2));
        let examples: Vec<_> = input.batch.iter().map(|(_, e)| e).collect();
        let basis = super::ground_pass(&taped, &examples);
        let values = Tensor::<3>::from_data(basis.into_data(), &plain.device);
        let mut reused = input.batch.clone();
        pool.mine_with(
            &plain,
            values,
            cities,
            &mut reused,
            &cfg,
            &mut seeded(1, 3, 2),
        );
        let first: Vec<_> = input.batch.iter().map(|(_, e)| e.hard.clone()).collect();
        let mut changed = 0;
        for (((_, a), (_, b)), drawn) in own.iter().zip(&reused).zip(&first) {
            assert!(a.hard.is_some());
            assert_eq!(a.hard, b.hard, "the same mined negative");
            changed += usize::from(&a.hard != drawn);
        }
        assert!(
            changed > 0,
            "mining changed no negative: the test shows nothing"
        );
    }

    /// A mined negative turned from the pool's wide render is, byte for
    /// byte, the tile rendered for it at its example's heading bin.
    #[test]
    fn a_turned_negative_from_the_pool_equals_the_one_rendered() {
        let cfg = binned_recipe();
        let model =
            rewag_net::Model::new(cfg.net.clone(), &burn::tensor::Device::flex(), 1).unwrap();
        let source = ExampleSource::open(&cfg).unwrap();
        let ExampleSource::Cities(cities) = &source else {
            unreachable!("synthetic recipe")
        };
        let pool = Pool::draw(&model, cities, &cfg, 0);
        assert_eq!(pool.wide.len(), pool.tiles.len());
        let mine = |pool: &Pool| {
            let mut input = StepInput::render(&cfg, &source, 3).unwrap();
            pool.mine(&model, cities, &mut input.batch, &cfg, &mut seeded(1, 3, 3));
            input.batch
        };
        let turned = mine(&pool);
        let rendered = mine(&pool.rendering_each_negative());
        assert!(turned
            .iter()
            .all(|(_, e)| e.up.is_some() && e.hard.is_some()));
        for ((_, a), (_, b)) in turned.iter().zip(&rendered) {
            assert_eq!(a.hard, b.hard);
        }
    }
}
