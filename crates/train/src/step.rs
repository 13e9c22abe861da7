//! One training step on a batch of examples: the batch's plan (`plan`)
//! scored through the network, its loss, and one optimizer update.

use crate::loss::{info_nce, soft_margin_triplet, Loss, Temperature};
use crate::pairs::{AnywhereTile, Example};
use crate::plan::Plan;
pub use crate::plan::{BatchImages, BatchScores, Negatives, WRONG_OFFSET};
use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::tensor::{Tensor, TensorData};
use rand::Rng;
use rewag_net::{Model, NetConfig};
use std::time::Instant;

/// Each view's descriptor before normalization as an affine function of
/// the pose, g(u) = g0 + G u (DESIGN.md §3): [B, 1 + d, D], the rows g0
/// and then the columns of G, from backbone features [B, C, P] of views of
/// FOVs `fovs_deg` (which g0 holds, for a head told them).
pub fn view_basis(model: &Model, features: Tensor<3>, fovs_deg: &[f64]) -> Tensor<3> {
    let device = &model.device;
    let head = &model.net.ground_head;
    let [b, _, p] = features.dims();
    let dim = model.config.descriptor_dim();
    let d = model.config.pose.dim();
    let e = 1 + d;
    let heads = head.heads();
    let m = features.clone().max_dim(1).reshape([b, p]);
    let fov = model.fov_tensor(fovs_deg);
    // Attention at the basis poses 0, e_1 … e_d of every view.
    let a = if d > 0 {
        let unit: Vec<f32> = (0..b * e)
            .flat_map(|row| (0..d).map(move |j| f32::from(u8::from(row % e == j + 1))))
            .collect();
        let each = |t: Tensor<2>| {
            let w = t.dims()[1];
            t.unsqueeze_dim::<3>(1).repeat_dim(1, e).reshape([b * e, w])
        };
        head.attention(
            each(m),
            fov.map(each),
            Some(Tensor::from_data(TensorData::new(unit, [b * e, d]), device)),
        )
    } else {
        head.attention(m, fov, None)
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

/// A batch's views [B, 3, H, W] (network input) through the ground
/// backbone and [`view_basis`]: what both mining and the loss score a view
/// by, so that one pass can serve both ([`optimize`]'s `basis`).
pub fn ground_basis(model: &Model, grounds: Tensor<4>, fovs_deg: &[f64]) -> Tensor<3> {
    let features = model.net.ground_backbone.forward(grounds);
    let [b, ch, h, w] = features.dims();
    view_basis(model, features.reshape([b, ch, h * w]), fovs_deg)
}

/// [`ground_basis`] of the examples' views, each at its own FOV.
pub fn ground_pass(model: &Model, examples: &[&Example]) -> Tensor<3> {
    let c = &model.config;
    let views: Vec<_> = examples.iter().map(|e| &e.ground).collect();
    let fovs: Vec<f64> = examples.iter().map(|e| e.fov_deg).collect();
    let input = rewag_net::preprocess::batch(&views, c.ground_size, c.normalization, &model.device);
    ground_basis(model, input, &fovs)
}

/// Scores every view at each of its planned poses through the exact
/// shortcut (DESIGN.md §3): the ground head is affine in the pose u, so a
/// view's descriptor before normalization is g0 + G u, and its score
/// against a unit tile descriptor ŝ is (⟨g0, ŝ⟩ + (Gᵀŝ)ᵀu) / ‖g0 + G u‖.
/// One head pass per view and basis pose (1 + d) and one product with all
/// the batch's tiles replace a head pass per pose (2 + (B + A)·k of them).
fn shortcut_scores(
    model: &Model,
    basis: Tensor<3>,
    sat: Tensor<2>,
    poses: &[[f32; 4]],
    targets: Vec<i64>,
) -> Tensor<2> {
    let device = &model.device;
    let [b, _, _] = basis.dims(); // [B, e, D]: ground_basis
    let [t, dim] = sat.dims();
    let n = poses.len() / b;
    let d = model.config.pose.dim();
    let e = 1 + d;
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
    fovs_deg: &[f64],
    poses: &[[f32; 4]],
    targets: Vec<i64>,
) -> Tensor<2> {
    let [b, ch, p] = features.dims();
    let n = poses.len() / b;
    let rows: Vec<Tensor<2>> = (0..b)
        .map(|i| {
            let f = features.clone().narrow(0, i, 1).reshape([ch, p]);
            let g = model.net.ground_head.forward_shared(
                f,
                model.config.fov_code(fovs_deg[i]),
                model.pose_tensor(&poses[i * n..(i + 1) * n]),
            );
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
    let fovs: Vec<f64> = batch.iter().map(|e| e.fov_deg).collect();
    if scoring == Scoring::Shortcut {
        let basis = ground_basis(model, images.grounds, &fovs);
        return basis_scores(
            model,
            basis,
            images.tiles,
            images.semis,
            batch,
            anywhere,
            negatives,
            rng,
        );
    }
    let b = batch.len();
    let plan = Plan::new(model, batch, anywhere, negatives, rng);
    let sat = model.satellite(images.tiles); // [(2 or 3)·B + A, D]
    let features = model.net.ground_backbone.forward(images.grounds);
    let [_, ch, h, w] = features.dims();
    let features = features.reshape([b, ch, h * w]);
    let targets = plan.targets_in(b, images.semis);
    let s = direct_scores(model, features, sat, &fovs, &plan.poses, targets);
    plan.collect(s, images.semis, &model.device)
}

/// [`BatchScores`] through the shortcut, of views already through the
/// ground branch ([`ground_basis`]) and tiles already network input.
#[allow(clippy::too_many_arguments)]
fn basis_scores(
    model: &Model,
    basis: Tensor<3>,
    tiles: Tensor<4>,
    semis: bool,
    batch: &[Example],
    anywhere: &[AnywhereTile],
    negatives: Negatives,
    rng: &mut impl Rng,
) -> BatchScores {
    let plan = Plan::new(model, batch, anywhere, negatives, rng);
    let sat = model.satellite(tiles); // [(2 or 3)·B + A, D]
    let targets = plan.targets_in(batch.len(), semis);
    let s = shortcut_scores(model, basis, sat, &plan.poses, targets);
    plan.collect(s, semis, &model.device)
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
    /// Choosing each example's hard negative from the pool, the views'
    /// pass through the ground branch included, which the forward then
    /// reuses (`trainer::train_step`).
    pub mining: f64,
    /// Images to normalized input tensors.
    pub tensors: f64,
    /// Both branches (the satellite one alone when mining made the ground
    /// pass), the scores and the loss.
    pub forward: f64,
    /// The gradients.
    pub backward: f64,
    /// Adam's update.
    pub optimizer: f64,
}

/// One optimization step on a batch: forward, backward and Adam at
/// learning rate `lr`. Returns the updated model and the batch's loss.
/// `basis`: the batch's views already through this model's ground branch
/// ([`ground_basis`], on its tape), when mining has run that pass.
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
    basis: Option<Tensor<3>>,
    rng: &mut impl Rng,
    times: &mut StepTimes,
) -> (Model, f32) {
    let mut clock = Instant::now();
    let mut lap = |slot: &mut f64| {
        let now = Instant::now();
        *slot += (now - clock).as_secs_f64();
        clock = now;
    };
    let semis = which.uses_semis();
    let s = match basis {
        Some(basis) => {
            let tiles = BatchImages::tile_input(&model, batch, anywhere, semis);
            lap(&mut times.tensors);
            basis_scores(&model, basis, tiles, semis, batch, anywhere, negatives, rng)
        }
        None => {
            let images = BatchImages::new(&model, batch, anywhere, semis);
            lap(&mut times.tensors);
            let scoring = Scoring::Shortcut;
            scores_of(&model, images, batch, anywhere, negatives, scoring, rng)
        }
    };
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
