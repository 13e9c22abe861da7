//! One training step on a batch of examples.

use crate::loss::{soft_margin_triplet, Trinomial};
use crate::pairs::{AnywhereTile, Example};
use burn::tensor::{Tensor, TensorData};
use rand::Rng;
use rewag_geo::Enu;
use rewag_net::{preprocess, Model};

/// Which loss a step uses (the paper: triplet first, then trinomial).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Loss {
    /// Soft-margin triplet; with `semi_positives`, each semi-positive tile
    /// (at the pose's true offset in it) is a second positive beside the
    /// centred one.
    Triplet {
        alpha: f64,
        semi_positives: bool,
    },
    Trinomial(Trinomial),
}

/// Similarities of a batch: each ground view against its positive and
/// semi-positive tile (at their true offsets), and against negatives at a
/// random offset (as a particle in a wrong tile would see them): its own
/// hard negative (a nearby tile), every other example's positive tile and
/// the batch's tiles from anywhere in its city; optionally its own positive
/// tile at a wrong offset ([`Negatives`]).
pub struct BatchScores {
    pub pos: Tensor<1>,
    pub semi: Tensor<1>,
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

pub fn scores(
    model: &Model,
    batch: &[Example],
    anywhere: &[AnywhereTile],
    negatives: Negatives,
    rng: &mut impl Rng,
) -> BatchScores {
    let c = &model.config;
    let b = batch.len();
    let device = &model.device;
    let tile_side = negatives.tile_side;
    let offset_aware = c.pose.uses_offset();
    let wrong = negatives.wrong_offset && offset_aware;
    // Offsets at which each tile-level negative is scored (the best kept).
    let k = if negatives.best_offset && offset_aware {
        OFFSET_CELLS * OFFSET_CELLS
    } else {
        1
    };
    // Tile-level negatives per example: the hard one, the b − 1 others and
    // the anywhere tiles; then the wrong offset.
    let a = anywhere.len();
    let tn = b + a;
    let m = tn + usize::from(wrong);
    let grounds: Vec<_> = batch.iter().map(|e| &e.ground).collect();
    let tiles: Vec<_> = batch
        .iter()
        .map(|e| &e.positive)
        .chain(batch.iter().map(|e| &e.semi))
        .chain(batch.iter().map(|e| &e.hard))
        .chain(anywhere.iter().map(|t| &t.image))
        .collect();
    let sat = model.satellite(preprocess::batch(
        &tiles,
        c.sat_size,
        c.normalization,
        device,
    )); // [3B + A, D]
    let features = model.net.ground_backbone.forward(preprocess::batch(
        &grounds,
        c.ground_size,
        c.normalization,
        device,
    ));
    let [_, ch, h, w] = features.dims();
    let features = features.reshape([b, ch, h * w]);
    let (mut pos, mut semi, mut neg) = (Vec::new(), Vec::new(), Vec::new());
    let mut valid = Vec::with_capacity(b * m);
    for (i, e) in batch.iter().enumerate() {
        // Poses for this ground view: positive, semi-positive, then one per negative.
        let mut u = vec![
            c.pose.encode(
                e.heading as f32,
                e.positive_offset[0] as f32,
                e.positive_offset[1] as f32,
            ),
            c.pose.encode(
                e.heading as f32,
                e.semi_offset[0] as f32,
                e.semi_offset[1] as f32,
            ),
        ];
        // b + a negatives × k offsets: a random one (k = 1), or one per cell.
        u.extend((0..tn * k).map(|n| {
            let cell = n % k;
            let (cx, cy) = (cell % OFFSET_CELLS, cell / OFFSET_CELLS);
            // Uniform in the cell (or, with k = 1, in the whole tile).
            let at = |cell: usize, r: f64| {
                if k == 1 {
                    r - 0.5
                } else {
                    (cell as f64 + r) / OFFSET_CELLS as f64 - 0.5
                }
            };
            c.pose.encode(
                e.heading as f32,
                at(cx, rng.random_range(0.0..1.0)) as f32,
                at(cy, rng.random_range(0.0..1.0)) as f32,
            )
        }));
        if wrong {
            let o = wrong_offset(e.positive_offset, rng);
            u.push(c.pose.encode(e.heading as f32, o[0] as f32, o[1] as f32));
        }
        let f = features.clone().narrow(0, i, 1).reshape([ch, h * w]);
        // [2 + (b + a)·k (+1), D]
        let g = model
            .net
            .ground_head
            .forward_shared(f, model.pose_tensor(&u));
        // Tiles in the order of `u`: each tile-level negative k times.
        let tile_negatives = [2 * b + i]
            .into_iter()
            .chain((0..b).filter(|&j| j != i))
            .chain((0..a).map(|j| 3 * b + j))
            .flat_map(|t| std::iter::repeat_n(t, k));
        let targets: Vec<usize> = [i, b + i]
            .into_iter()
            .chain(tile_negatives)
            .chain(wrong.then_some(i))
            .collect();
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
        if wrong {
            valid.push(1.0);
        }
        let idx = Tensor::<1, burn::tensor::Int>::from_data(
            TensorData::new(
                targets.iter().map(|&t| t as i64).collect::<Vec<_>>(),
                [targets.len()],
            ),
            device,
        );
        let s = (g * sat.clone().select(0, idx))
            .sum_dim(1)
            .reshape([targets.len()]);
        pos.push(s.clone().narrow(0, 0, 1));
        semi.push(s.clone().narrow(0, 1, 1));
        let mut n = s.clone().narrow(0, 2, tn * k).reshape([tn, k]).max_dim(1); // [b + a, 1]
        if wrong {
            n = Tensor::cat(vec![n, s.narrow(0, 2 + tn * k, 1).reshape([1, 1])], 0);
        }
        neg.push(n.reshape([1, m]));
    }
    BatchScores {
        pos: Tensor::cat(pos, 0),
        semi: Tensor::cat(semi, 0),
        neg: Tensor::cat(neg, 0),
        valid: Tensor::from_data(TensorData::new(valid, [b, m]), device),
    }
}

/// The batch loss.
pub fn loss(
    model: &Model,
    batch: &[Example],
    anywhere: &[AnywhereTile],
    which: Loss,
    negatives: Negatives,
    rng: &mut impl Rng,
) -> Tensor<1> {
    let s = scores(model, batch, anywhere, negatives, rng);
    match which {
        Loss::Triplet {
            alpha,
            semi_positives: false,
        } => soft_margin_triplet(s.pos, s.neg, s.valid, alpha),
        // The negatives of an anchor do not contain its pose whichever tile
        // is its positive, so the semi-positive shares them.
        Loss::Triplet {
            alpha,
            semi_positives: true,
        } => soft_margin_triplet(
            Tensor::cat(vec![s.pos, s.semi], 0),
            Tensor::cat(vec![s.neg.clone(), s.neg], 0),
            Tensor::cat(vec![s.valid.clone(), s.valid], 0),
            alpha,
        ),
        Loss::Trinomial(t) => t.loss(s.pos, s.semi, s.neg, s.valid),
    }
}
