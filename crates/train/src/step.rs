//! One training step on a batch of examples.

use crate::loss::{info_nce, soft_margin_triplet, Loss, Temperature};
use crate::pairs::{wrong_heading, AnywhereTile, Example};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Tensor, TensorData};
use rand::Rng;
use rewag_geo::Enu;
use rewag_net::{preprocess, Model, NetConfig};
use std::time::Instant;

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
        Self {
            tiles: preprocess::tiles(&tiles, c, &model.device),
            grounds: preprocess::batch(&grounds, c.ground_size, c.normalization, &model.device),
            semis,
        }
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
struct Plan {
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
    poses: Vec<[f32; 4]>,
    targets: Vec<usize>,
    /// [B·M], M = tn + extra.
    valid: Vec<f32>,
}

impl Plan {
    fn new(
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
    fn targets_in(&self, b: usize, semis: bool) -> Vec<i64> {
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
    fn collect(&self, s: Tensor<2>, semis: bool, device: &burn::tensor::Device) -> BatchScores {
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

/// Each view's descriptor before normalization as an affine function of
/// the pose, g(u) = g0 + G u (DESIGN.md §3): [B, 1 + d, D], the rows g0
/// and then the columns of G, from backbone features [B, C, P].
pub fn view_basis(model: &Model, features: Tensor<3>) -> Tensor<3> {
    let device = &model.device;
    let head = &model.net.ground_head;
    let [b, _, p] = features.dims();
    let dim = model.config.descriptor_dim();
    let d = model.config.pose.dim();
    let e = 1 + d;
    let heads = head.heads();
    let m = features.clone().max_dim(1).reshape([b, p]);
    // Attention at the basis poses 0, e_1 … e_d of every view.
    let a = if d > 0 {
        let unit: Vec<f32> = (0..b * e)
            .flat_map(|row| (0..d).map(move |j| f32::from(u8::from(row % e == j + 1))))
            .collect();
        let m = m.unsqueeze_dim::<3>(1).repeat_dim(1, e).reshape([b * e, p]);
        head.attention(
            m,
            Some(Tensor::from_data(TensorData::new(unit, [b * e, d]), device)),
        )
    } else {
        head.attention(m, None)
    }; // [B·e, K, P]
    let g = a
        .reshape([b, e * heads, p])
        .matmul(features.swap_dims(1, 2))
        .reshape([b, e, dim]); // rows g(0), g(e_1), …
    let g0 = g.clone().narrow(1, 0, 1);
    if d > 0 {
        Tensor::cat(vec![g0.clone(), g.narrow(1, 1, d) - g0], 1)
    } else {
        g0
    }
}

/// Scores every view at each of its planned poses through the exact
/// shortcut (DESIGN.md §3): the ground head is affine in the pose u, so a
/// view's descriptor before normalization is g0 + G u, and its score
/// against a unit tile descriptor ŝ is (⟨g0, ŝ⟩ + (Gᵀŝ)ᵀu) / ‖g0 + G u‖.
/// One head pass per view and basis pose (1 + d) and one product with all
/// the batch's tiles replace a head pass per pose (2 + (B + A)·k of them).
fn shortcut_scores(
    model: &Model,
    features: Tensor<3>,
    sat: Tensor<2>,
    poses: &[[f32; 4]],
    targets: Vec<i64>,
) -> Tensor<2> {
    let device = &model.device;
    let [b, _, _] = features.dims();
    let [t, dim] = sat.dims();
    let n = poses.len() / b;
    let d = model.config.pose.dim();
    let e = 1 + d;
    let basis = view_basis(model, features); // [B, e, D]
    let gram = basis.clone().matmul(basis.clone().swap_dims(1, 2)); // [B, e, e]
    let coef = basis
        .reshape([b * e, dim])
        .matmul(sat.transpose())
        .reshape([b, e, t]); // ⟨g0, ŝ⟩ and Gᵀŝ for every tile
    let idx: Vec<i64> = (0..b)
        .flat_map(|i| {
            let row = &targets[i * n..(i + 1) * n];
            std::iter::repeat_n(row, e).flatten().copied()
        })
        .collect();
    let idx = Tensor::<3, burn::tensor::Int>::from_data(TensorData::new(idx, [b, e, n]), device);
    let coef = coef.gather(2, idx); // [B, e, N]
    let ut: Vec<f32> = poses
        .iter()
        .flat_map(|u| std::iter::once(1.0).chain(u[..d].iter().copied()))
        .collect();
    let ut = Tensor::<3>::from_data(TensorData::new(ut, [b, n, e]), device);
    let num = (coef * ut.clone().swap_dims(1, 2))
        .sum_dim(1)
        .reshape([b, n]);
    let q = (ut.clone().matmul(gram) * ut).sum_dim(2).reshape([b, n]);
    num / q.sqrt().clamp_min(1e-12)
}

/// Scores every view at each of its planned poses with a full head pass
/// per pose: the reference the shortcut is tested against.
fn direct_scores(
    model: &Model,
    features: Tensor<3>,
    sat: Tensor<2>,
    poses: &[[f32; 4]],
    targets: Vec<i64>,
) -> Tensor<2> {
    let [b, ch, p] = features.dims();
    let n = poses.len() / b;
    let rows: Vec<Tensor<2>> = (0..b)
        .map(|i| {
            let f = features.clone().narrow(0, i, 1).reshape([ch, p]);
            let g = model
                .net
                .ground_head
                .forward_shared(f, model.pose_tensor(&poses[i * n..(i + 1) * n]));
            let idx = Tensor::<1, burn::tensor::Int>::from_data(
                TensorData::new(targets[i * n..(i + 1) * n].to_vec(), [n]),
                &model.device,
            );
            (g * sat.clone().select(0, idx)).sum_dim(1).reshape([1, n])
        })
        .collect();
    Tensor::cat(rows, 0)
}

/// How [`scores_of`] evaluates the ground head at each pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Scoring {
    /// The exact shortcut (training).
    Shortcut,
    /// A full head pass per pose (the reference).
    Direct,
}

/// The scores of a batch (see [`scores_of`]), its semi-positives included
/// when its examples carry them (a batch rendered for a loss without them
/// does not: `ExampleTiles`).
pub fn scores(
    model: &Model,
    batch: &[Example],
    anywhere: &[AnywhereTile],
    negatives: Negatives,
    rng: &mut impl Rng,
) -> BatchScores {
    let semis = batch.iter().all(|e| e.semi.is_some());
    let images = BatchImages::new(model, batch, anywhere, semis);
    scores_of(
        model,
        images,
        batch,
        anywhere,
        negatives,
        Scoring::Shortcut,
        rng,
    )
}

/// [`BatchScores`] of a batch whose images are already network input.
pub fn scores_of(
    model: &Model,
    images: BatchImages,
    batch: &[Example],
    anywhere: &[AnywhereTile],
    negatives: Negatives,
    scoring: Scoring,
    rng: &mut impl Rng,
) -> BatchScores {
    let b = batch.len();
    let plan = Plan::new(model, batch, anywhere, negatives, rng);
    let sat = model.satellite(images.tiles); // [(2 or 3)·B + A, D]
    let features = model.net.ground_backbone.forward(images.grounds);
    let [_, ch, h, w] = features.dims();
    let features = features.reshape([b, ch, h * w]);
    let targets = plan.targets_in(b, images.semis);
    let s = match scoring {
        Scoring::Shortcut => shortcut_scores(model, features, sat, &plan.poses, targets),
        Scoring::Direct => direct_scores(model, features, sat, &plan.poses, targets),
    };
    plan.collect(s, images.semis, &model.device)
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
    let images = BatchImages::new(model, batch, anywhere, which.uses_semis());
    loss_of(model, images, batch, anywhere, which, negatives, rng)
}

/// [`loss`] of a batch whose images are already network input.
pub fn loss_of(
    model: &Model,
    images: BatchImages,
    batch: &[Example],
    anywhere: &[AnywhereTile],
    which: Loss,
    negatives: Negatives,
    rng: &mut impl Rng,
) -> Tensor<1> {
    let s = scores_of(
        model,
        images,
        batch,
        anywhere,
        negatives,
        Scoring::Shortcut,
        rng,
    );
    loss_from(which, s, None)
}

/// The loss of a batch's scores; InfoNCE at the logit scale `scale` ([1]),
/// or without one at its initial scale ([`Temperature::default`]).
pub fn loss_from(which: Loss, s: BatchScores, scale: Option<Tensor<1>>) -> Tensor<1> {
    let BatchScores {
        pos,
        semi,
        neg,
        valid,
    } = s;
    let semi = || semi.expect("a loss that uses semi-positives scores them");
    match which {
        Loss::Triplet {
            alpha,
            semi_positives: false,
        } => soft_margin_triplet(pos, neg, valid, alpha),
        // The negatives of an anchor do not contain its pose whichever tile
        // is its positive, so the semi-positive shares them.
        Loss::Triplet {
            alpha,
            semi_positives: true,
        } => soft_margin_triplet(
            Tensor::cat(vec![pos, semi()], 0),
            Tensor::cat(vec![neg.clone(), neg], 0),
            Tensor::cat(vec![valid.clone(), valid], 0),
            alpha,
        ),
        Loss::Trinomial(t) => t.loss(pos, semi(), neg, valid),
        Loss::InfoNce { smoothing } => {
            let scale = scale.unwrap_or_else(|| {
                let t = Temperature::default().log_scale.exp() as f32;
                Tensor::from_data(TensorData::new(vec![t], [1]), &pos.device())
            });
            info_nce(pos, neg, valid, scale, smoothing)
        }
    }
}

/// Floating-point operations of one forward pass of [`loss_of`] on a
/// batch of `b` examples and `a` anywhere tiles: both backbones, the
/// satellite heads, the ground head at the 1 + d basis poses of each view
/// and the shortcut's products with every tile. A training step costs about
/// three times this (the backward pass about twice the forward one).
pub fn forward_flops(config: &NetConfig, b: usize, a: usize, semis: bool) -> f64 {
    let (ps, pg) = config.positions();
    let e = 1 + config.pose.dim();
    let tiles = ((2 + usize::from(semis)) * b + a) as f64;
    let bb = &config.backbone;
    let dim = config.descriptor_dim() as f64;
    tiles * (bb.flops(config.sat_size) + config.head_flops(ps, 0))
        + b as f64
            * (bb.flops(config.ground_size) + e as f64 * config.head_flops(pg, config.pose.dim()))
        + b as f64 * e as f64 * dim * 2.0 * (tiles + e as f64)
}

/// Seconds one training step spent in each part (rendering its examples is
/// timed where it happens: [`crate::sampling::StepInput`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepTimes {
    /// Choosing each example's hard negative from the pool.
    pub mining: f64,
    /// Images to normalized input tensors.
    pub tensors: f64,
    /// Both branches, the scores and the loss.
    pub forward: f64,
    /// The gradients.
    pub backward: f64,
    /// Adam's update.
    pub optimizer: f64,
}

/// One optimization step on a batch: forward, backward and Adam at
/// learning rate `lr`. Returns the updated model and the batch's loss.
#[allow(clippy::too_many_arguments)]
pub fn optimize(
    mut model: Model,
    opt: &mut ModuleOptimizer,
    lr: f64,
    batch: &[Example],
    anywhere: &[AnywhereTile],
    which: Loss,
    negatives: Negatives,
    temperature: &mut Temperature,
    rng: &mut impl Rng,
    times: &mut StepTimes,
) -> (Model, f32) {
    let mut clock = Instant::now();
    let mut lap = |slot: &mut f64| {
        let now = Instant::now();
        *slot += (now - clock).as_secs_f64();
        clock = now;
    };
    let images = BatchImages::new(&model, batch, anywhere, which.uses_semis());
    lap(&mut times.tensors);
    let s = scores_of(
        &model,
        images,
        batch,
        anywhere,
        negatives,
        Scoring::Shortcut,
        rng,
    );
    // InfoNCE's temperature, as a leaf whose gradient Adam follows.
    let log_scale = matches!(which, Loss::InfoNce { .. }).then(|| {
        Tensor::<1>::from_data(
            TensorData::new(vec![temperature.log_scale as f32], [1]),
            &model.device,
        )
        .require_grad()
    });
    let l = loss_from(which, s, log_scale.clone().map(Tensor::exp));
    let value = l
        .clone()
        .into_data()
        .convert::<f32>()
        .as_slice::<f32>()
        .expect("f32")[0];
    lap(&mut times.forward);
    let grads = l.backward();
    if let Some(g) = log_scale.and_then(|t| t.grad(&grads)) {
        let g = g
            .into_data()
            .convert::<f32>()
            .as_slice::<f32>()
            .expect("f32")[0];
        temperature.update(f64::from(g), lr);
    }
    let grads = GradientsParams::from_grads(grads, &model.net);
    lap(&mut times.backward);
    model.net = opt.step(lr, model.net, grads);
    lap(&mut times.optimizer);
    (model, value)
}
