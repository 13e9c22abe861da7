//! What a batch scores (`DESIGN.md` §5): for each example its positive
//! and semi-positive tile at their true poses, its negatives at the poses a
//! particle in a wrong tile would have, and which of those negatives are
//! true ones. `step` turns the plan into scores and a loss.

use crate::pairs::{wrong_heading, AnywhereTile, Example};
use burn::tensor::{Tensor, TensorData};
use rand::Rng;
use rewag_geo::Enu;
use rewag_net::{preprocess, Model};

/// Similarities of a batch: each ground view against its positive and
/// semi-positive tile (at their true offsets), and against negatives at a
/// random offset (as a particle in a wrong tile would see them): its own
/// hard negative (a nearby tile), every other example's positive tile and
/// the batch's tiles from anywhere in its city; optionally its own positive
/// tile at a wrong offset, and at a wrong heading ([`Negatives`]).
pub struct BatchScores {
    pub pos: Tensor<1>,
    /// Absent where the batch's images left the semi-positive tiles out
    /// (a loss that does not use them).
    pub semi: Option<Tensor<1>>,
    pub neg: Tensor<2>,
    /// 1 where `neg` is a true negative; 0 where another example's positive
    /// tile or an anywhere tile contains this example's pose (a false
    /// negative, left out).
    pub valid: Tensor<2>,
}

/// Whether the positive tile of `other` contains the pose of `e`. With
/// `tile_side` None (examples without a shared metric frame, as VIGOR's)
/// no pair is.
fn contains(other: &Example, e: &Example, tile_side: Option<f64>) -> bool {
    tile_side.is_some_and(|t| {
        let centre = Enu::new(
            other.position.x - other.positive_offset[0] * t,
            other.position.y - other.positive_offset[1] * t,
        );
        centred_contains(centre, e, t)
    })
}

/// Which negatives a batch has besides each example's hard negative and
/// the other examples' positive tiles.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Negatives {
    /// The tile side when the examples' positions share one metric frame,
    /// so that false in-batch negatives can be left out.
    pub tile_side: Option<f64>,
    /// Also each positive tile seen at a wrong in-tile offset (at least
    /// [`WRONG_OFFSET`] tile sides from the true one), for models whose pose
    /// input has the offset: the pairs that teach it to place the camera
    /// within its tile, as the particles of the true tile must be told apart.
    pub wrong_offset: bool,
    /// Also each positive tile seen at its true offset but a heading at
    /// least [`crate::pairs::WRONG_HEADING_DEG`] off, for models whose pose
    /// input has the heading: the pairs that teach it to tell headings
    /// apart, as the particles of a filter without a compass must be
    /// (docs/experiments/no-compass.md). With heading bins the tile is the
    /// one turned for that heading, which each example then carries
    /// ([`crate::pairs::TurnedTile`]).
    pub wrong_heading: bool,
    /// Score each tile-level negative (the hard one and the in-batch ones)
    /// at one offset in each cell of a 3 × 3 grid over the tile and keep the
    /// best, for models whose pose input has the offset: a wrong tile as the
    /// particles spread over it would see it at its best, which is what
    /// locks a filter onto a wrong place. Without it, one random offset.
    pub best_offset: bool,
}

/// Cells per axis of the grid [`Negatives::best_offset`] draws offsets from.
const OFFSET_CELLS: usize = 3;

/// Least distance (tile sides, either axis) of a wrong-offset negative's
/// offset from the true one.
pub const WRONG_OFFSET: f64 = 0.35;

/// An in-tile offset in [−½, ½]² at least [`WRONG_OFFSET`] from `truth`.
fn wrong_offset(truth: [f64; 2], rng: &mut impl Rng) -> [f64; 2] {
    loop {
        let o = [rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5)];
        if (o[0] - truth[0]).abs().max((o[1] - truth[1]).abs()) >= WRONG_OFFSET {
            return o;
        }
    }
}

/// Whether the tile of side `t` centred at `centre` contains the pose of `e`.
fn centred_contains(centre: Enu, e: &Example, t: f64) -> bool {
    (e.position.x - centre.x)
        .abs()
        .max((e.position.y - centre.y).abs())
        < t / 2.0
}

/// A batch's images as network input: its examples' positive tiles, their
/// semi-positive tiles (when the loss uses them), their hard negatives,
/// the anywhere tiles and their turned tiles (when they carry them)
/// [(2 or 3)·B + A (+ B), 3, H, W], and its ground views [B, 3, h, w].
pub struct BatchImages {
    pub tiles: Tensor<4>,
    pub grounds: Tensor<4>,
    pub semis: bool,
}

impl BatchImages {
    pub fn new(model: &Model, batch: &[Example], anywhere: &[AnywhereTile], semis: bool) -> Self {
        let c = &model.config;
        let grounds: Vec<_> = batch.iter().map(|e| &e.ground).collect();
        Self {
            tiles: Self::tile_input(model, batch, anywhere, semis),
            grounds: preprocess::batch(&grounds, c.ground_size, c.normalization, &model.device),
            semis,
        }
    }

    /// The batch's tiles as network input, in [`Plan`]'s layout.
    pub fn tile_input(
        model: &Model,
        batch: &[Example],
        anywhere: &[AnywhereTile],
        semis: bool,
    ) -> Tensor<4> {
        let tiles: Vec<_> = batch
            .iter()
            .map(|e| &e.positive)
            .chain(batch.iter().filter(|_| semis).map(|e| {
                e.semi
                    .as_ref()
                    .expect("a loss with semi-positives renders them (sampling::batch_at)")
            }))
            .chain(batch.iter().map(|e| {
                e.hard
                    .as_ref()
                    .expect("every hard negative is rendered or mined before the step")
            }))
            .chain(anywhere.iter().map(|t| &t.image))
            .chain(turned_tiles(batch).into_iter().flatten())
            .collect();
        preprocess::tiles(&tiles, &model.config, &model.device)
    }
}

/// The examples' turned tiles, when every one carries one.
fn turned_tiles(batch: &[Example]) -> Option<Vec<&image::RgbImage>> {
    batch
        .iter()
        .map(|e| e.turned.as_ref().map(|t| &t.image))
        .collect()
}

/// What a batch scores: for each example the same number N of poses, each
/// against one tile, in the order positive, semi-positive, each tile-level
/// negative k times (the hard one, the other examples' positives, the
/// anywhere tiles), then the wrong offset, then the wrong heading; and
/// which negatives are true.
pub(crate) struct Plan {
    /// Poses per example N.
    n: usize,
    /// Offsets per tile-level negative k.
    k: usize,
    /// Tile-level negatives per example.
    tn: usize,
    /// Wrong-pose negatives per example: the positive tile at a wrong
    /// offset and at a wrong heading, each when asked for and possible.
    extra: usize,
    /// [B·N] poses and tiles (indices into the layout with semi-positives:
    /// positives 0..B, semi-positives B..2B, hard 2B..3B, anywhere
    /// 3B..3B + A, turned 3B + A..).
    pub(crate) poses: Vec<[f32; 4]>,
    targets: Vec<usize>,
    /// [B·M], M = tn + extra.
    valid: Vec<f32>,
}

impl Plan {
    pub(crate) fn new(
        model: &Model,
        batch: &[Example],
        anywhere: &[AnywhereTile],
        negatives: Negatives,
        rng: &mut impl Rng,
    ) -> Self {
        let c = &model.config;
        let b = batch.len();
        let tile_side = negatives.tile_side;
        let offset_aware = c.pose.uses_offset();
        let wrong = negatives.wrong_offset && offset_aware;
        let turned = negatives.wrong_heading && c.pose.dim() > 0;
        // With heading bins a wrong heading is scored against its own turn.
        let own_turn = turned && c.heading_bins > 0;
        assert!(
            !own_turn || batch.iter().all(|e| e.turned.is_some()),
            "a heading-bins model's wrong-heading negatives need each example's turned tile (ExampleTiles::turned)"
        );
        let k = if negatives.best_offset && offset_aware {
            OFFSET_CELLS * OFFSET_CELLS
        } else {
            1
        };
        let a = anywhere.len();
        let tn = b + a;
        let extra = usize::from(wrong) + usize::from(turned);
        let n = 2 + tn * k + extra;
        let (mut poses, mut targets) = (Vec::with_capacity(b * n), Vec::with_capacity(b * n));
        let mut valid = Vec::with_capacity(b * (tn + extra));
        for (i, e) in batch.iter().enumerate() {
            let first = poses.len();
            let psi = e.heading;
            // Every tile of the example is turned alike (or north-up).
            let at_heading = |psi: f64, o: [f64; 2]| c.encode_in(e.up, psi, o[0], o[1]);
            let at = |o: [f64; 2]| at_heading(psi, o);
            poses.push(at(e.positive_offset));
            poses.push(at(e.semi_offset));
            // b + a negatives × k offsets: a random one (k = 1), or one per cell.
            poses.extend((0..tn * k).map(|j| {
                let cell = j % k;
                let (cx, cy) = (cell % OFFSET_CELLS, cell / OFFSET_CELLS);
                // Uniform in the cell (or, with k = 1, in the whole tile).
                let in_cell = |cell: usize, r: f64| {
                    if k == 1 {
                        r - 0.5
                    } else {
                        (cell as f64 + r) / OFFSET_CELLS as f64 - 0.5
                    }
                };
                let x = in_cell(cx, rng.random_range(0.0..1.0));
                let y = in_cell(cy, rng.random_range(0.0..1.0));
                at([x, y])
            }));
            if wrong {
                poses.push(at(wrong_offset(e.positive_offset, rng)));
            }
            if own_turn {
                let t = e.turned.as_ref().expect("checked above");
                let o = e.positive_offset;
                poses.push(c.encode_in(Some(t.up), t.heading, o[0], o[1]));
            } else if turned {
                poses.push(at_heading(wrong_heading(e.heading, rng), e.positive_offset));
            }
            if e.mirrored {
                for u in &mut poses[first..] {
                    *u = c.mirror_pose(*u);
                }
            }
            // The turned tile, or the positive itself at the wrong heading.
            let turned_target = if own_turn { 3 * b + a + i } else { i };
            let tile_negatives = [2 * b + i]
                .into_iter()
                .chain((0..b).filter(|&j| j != i))
                .chain((0..a).map(|j| 3 * b + j))
                .flat_map(|t| std::iter::repeat_n(t, k));
            targets.extend(
                [i, b + i]
                    .into_iter()
                    .chain(tile_negatives)
                    .chain(wrong.then_some(i))
                    .chain(turned.then_some(turned_target)),
            );
            valid.push(1.0f32); // the hard negative never contains the pose
            valid.extend(
                (0..b)
                    .filter(|&j| j != i)
                    .map(|j| f32::from(u8::from(!contains(&batch[j], e, tile_side)))),
            );
            valid.extend(
                anywhere
                    .iter()
                    .map(|a| tile_side.is_some_and(|t| centred_contains(a.centre, e, t)))
                    .map(|inside| f32::from(u8::from(!inside))),
            );
            // The positive tile at a wrong pose is always a true negative.
            valid.extend(std::iter::repeat_n(1.0, extra));
        }
        Self {
            n,
            k,
            tn,
            extra,
            poses,
            targets,
            valid,
        }
    }

    /// The targets as indices into a tile list without semi-positives: the
    /// semi-positive slot then scores the positive tile (and is ignored).
    pub(crate) fn targets_in(&self, b: usize, semis: bool) -> Vec<i64> {
        self.targets
            .iter()
            .enumerate()
            .map(|(j, &t)| match t {
                _ if semis => t as i64,
                t if t < b => t as i64,
                t if t < 2 * b => (j / self.n) as i64,
                t => (t - b) as i64,
            })
            .collect()
    }

    /// The batch's scores from the [B, N] scores of the planned poses.
    pub(crate) fn collect(
        &self,
        s: Tensor<2>,
        semis: bool,
        device: &burn::tensor::Device,
    ) -> BatchScores {
        let [b, _] = s.dims();
        let (k, tn) = (self.k, self.tn);
        let mut neg = s
            .clone()
            .narrow(1, 2, tn * k)
            .reshape([b, tn, k])
            .max_dim(2)
            .reshape([b, tn]);
        if self.extra > 0 {
            neg = Tensor::cat(vec![neg, s.clone().narrow(1, 2 + tn * k, self.extra)], 1);
        }
        let m = neg.dims()[1];
        BatchScores {
            pos: s.clone().narrow(1, 0, 1).reshape([b]),
            semi: semis.then(|| s.narrow(1, 1, 1).reshape([b])),
            neg,
            valid: Tensor::from_data(TensorData::new(self.valid.clone(), [b, m]), device),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::{Negatives, Plan};
    use crate::pairs::{example, ExampleTiles, PairConfig};
    use burn::tensor::Device;
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;
    use rewag_net::{Model, NetConfig};
    use rewag_world::{City, CityConfig, Style};

    #[test]
    fn a_mirrored_example_is_scored_at_its_mirrored_poses() {
        let city = City::new(CityConfig {
            seed: 3,
            style: Style::Grid,
            size: 800.0,
            origin: None,
        })
        .unwrap();
        let model = Model::new(
            NetConfig {
                heading_bins: 8,
                ..NetConfig::tiny()
            },
            &Device::flex(),
            1,
        )
        .unwrap();
        let pairs = PairConfig {
            tile_px: 32,
            ground_size: [32, 16],
            ..PairConfig::default()
        };
        let tiles = ExampleTiles {
            semi: true,
            hard: true,
            heading_bins: 8,
            turned: true,
        };
        let mut rng = Pcg64Mcg::seed_from_u64(5);
        let batch: Vec<_> = (0..3)
            .map(|_| example(&city, &pairs, tiles, &mut rng))
            .collect();
        let mut mirrored = batch.clone();
        mirrored[1].mirror();
        let negatives = Negatives {
            tile_side: Some(pairs.tile_side),
            wrong_offset: true,
            wrong_heading: true,
            best_offset: false,
        };
        let plan = |b: &[crate::pairs::Example]| {
            Plan::new(&model, b, &[], negatives, &mut Pcg64Mcg::seed_from_u64(9))
        };
        let (plain, flipped) = (plan(&batch), plan(&mirrored));
        // Example 1's poses, and only its, are the mirror images of the
        // plain plan's; what they are scored against and which count is
        // the same.
        assert_ne!(plain.poses, flipped.poses);
        for (k, (a, b)) in plain.poses.iter().zip(&flipped.poses).enumerate() {
            let want = if k / plain.n == 1 {
                model.config.mirror_pose(*a)
            } else {
                *a
            };
            assert_eq!(*b, want, "pose {k}");
        }
        assert_eq!(plain.targets, flipped.targets);
        assert_eq!(plain.valid, flipped.valid);
        // Its view and tiles are flipped about their vertical axes.
        let (g, m) = (&batch[1].ground, &mirrored[1].ground);
        assert_ne!(g, m);
        for (x, y, p) in g.enumerate_pixels() {
            assert_eq!(m.get_pixel(g.width() - 1 - x, y), p);
        }
        let turned = |e: &crate::pairs::Example| e.turned.as_ref().unwrap().image.clone();
        assert_eq!(
            turned(&mirrored[1]),
            image::imageops::flip_horizontal(&turned(&batch[1]))
        );
        // Mirrored twice, it is the example drawn.
        mirrored[1].mirror();
        let e = &mirrored[1];
        assert!(!e.mirrored);
        assert!(e.ground == batch[1].ground && e.positive == batch[1].positive);
        assert!(e.semi == batch[1].semi && e.hard == batch[1].hard);
        assert_eq!(turned(e), turned(&batch[1]));
    }
}
