//! What the extra negatives teach a fresh model: wrong-offset and
//! wrong-heading negatives its pose inputs, semi-positive triplets the
//! off-centre tiles, and best-offset negatives the best cell of a tile.

use burn::tensor::Device;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use rewag_geo::Enu;
use rewag_net::{Model, NetConfig};
use rewag_train::pairs::Example;
use rewag_train::step::{scores, Negatives};

mod common;
use common::{city, examples, small_pairs, values};

/// The negatives that add each positive tile at a wrong offset, or at a
/// wrong heading, and nothing else.
fn wrong(offset: bool) -> Negatives {
    Negatives {
        tile_side: Some(60.0),
        wrong_offset: offset,
        wrong_heading: !offset,
        best_offset: false,
    }
}

/// Mean over examples of the positive's similarity minus that of the last
/// negative column (the wrong offset or heading, whichever comes last).
fn last_margin(model: &Model, batch: &[Example], seed: u64, negatives: Negatives) -> f32 {
    let s = scores(
        model,
        batch,
        &[],
        negatives,
        &mut Pcg64Mcg::seed_from_u64(seed),
    );
    let [b, m] = s.neg.dims();
    let (pos, neg) = (values(s.pos), values(s.neg));
    (0..b).map(|i| pos[i] - neg[i * m + m - 1]).sum::<f32>() / b as f32
}

/// Four examples 250 m apart on the test city's small views.
fn four_apart() -> Vec<Example> {
    let poses: Vec<_> = (0..4).map(|k| Enu::new(250.0 * k as f64, 0.0)).collect();
    examples(
        &city(),
        &small_pairs(),
        &poses,
        &mut Pcg64Mcg::seed_from_u64(6),
    )
}

/// `model` after 40 Adam steps (lr 3e-3) of `which` loss on `batch`.
fn fit(
    mut model: Model,
    batch: &[Example],
    which: rewag_train::loss::Loss,
    negatives: Negatives,
) -> Model {
    use burn::optim::{AdamConfig, GradientsParams};
    let mut opt = AdamConfig::new().init();
    for step in 0..40 {
        let l = rewag_train::step::loss(
            &model,
            batch,
            &[],
            which,
            negatives,
            &mut Pcg64Mcg::seed_from_u64(step),
        );
        let grads = GradientsParams::from_grads(l.backward(), &model.net);
        model.net = opt.step(3e-3, model.net, grads);
    }
    model
}

/// A fresh tiny pose-aware model on the autodiff device.
fn untrained() -> Model {
    Model::new(NetConfig::tiny(), &Device::flex().autodiff(), 3).unwrap()
}

const TRIPLET: rewag_train::loss::Loss = rewag_train::loss::Loss::Triplet {
    alpha: 10.0,
    semi_positives: false,
};

/// Trained with wrong-offset (or wrong-heading) negatives, a fresh model's
/// positive pulls ahead of its own tile at offsets (headings) it never
/// trained on.
fn teaches(offset: bool) {
    let what = if offset { "offset" } else { "heading" };
    let batch = four_apart();
    let model = untrained();
    let before = last_margin(&model, &batch, 1, wrong(offset));
    let model = fit(model, &batch, TRIPLET, wrong(offset));
    // Scored at wrong offsets or headings it never trained on (another seed).
    let after = last_margin(&model, &batch, 99, wrong(offset));
    eprintln!("positive − wrong-{what} similarity: {before:.4} → {after:.4}");
    assert!(
        before.abs() < 0.01 && after > 0.05,
        "positive − wrong-{what} similarity: {before:.4} → {after:.4}"
    );
}

#[test]
fn wrong_offset_negatives_teach_the_offset_input() {
    teaches(true);
}

#[test]
fn wrong_heading_negatives_teach_the_heading_input() {
    teaches(false);
}

/// Mean over examples of the semi-positive's similarity minus its best
/// true negative's.
fn semi_margin(model: &Model, batch: &[Example]) -> f32 {
    let negatives = Negatives {
        tile_side: Some(60.0),
        ..Negatives::default()
    };
    let s = scores(
        model,
        batch,
        &[],
        negatives,
        &mut Pcg64Mcg::seed_from_u64(5),
    );
    let [b, m] = s.neg.dims();
    let (semi, neg, valid) = (
        values(s.semi.expect("scores() scores the semi-positives")),
        values(s.neg),
        values(s.valid),
    );
    (0..b)
        .map(|i| {
            let best = (0..m)
                .filter(|&j| valid[i * m + j] > 0.5)
                .map(|j| neg[i * m + j])
                .fold(f32::MIN, f32::max);
            semi[i] - best
        })
        .sum::<f32>()
        / b as f32
}

/// With `semi_positives`, the triplet loss pulls each off-centre tile that
/// holds the pose (seen at its true offset) above the negatives; without,
/// only the centred positive is pulled up. Same model, batch and steps.
#[test]
fn semi_positive_triplets_lift_off_centre_tiles() {
    let batch = four_apart();
    let negatives = Negatives {
        tile_side: Some(60.0),
        ..Negatives::default()
    };
    let trained = |semi_positives| {
        let which = rewag_train::loss::Loss::Triplet {
            alpha: 10.0,
            semi_positives,
        };
        semi_margin(&fit(untrained(), &batch, which, negatives), &batch)
    };
    let (without, with) = (trained(false), trained(true));
    eprintln!("semi-positive − best negative: {without:.4} without, {with:.4} with");
    assert!(
        with > 0.0 && with > without + 0.05,
        "semi-positive − best negative: {without:.4} without, {with:.4} with"
    );
}

/// Best-offset negatives: each is the best of one offset per cell of a
/// 3 × 3 grid over the tile, so it lies between the best cell's worst
/// score and the tile's best score (both found here on a dense grid
/// through the exact shortcut, independently of `scores`). The lower bound
/// says something only for a model whose scores vary with the offset, so
/// the model is first taught its offset input with wrong-offset negatives
/// (an untrained one varies by 10⁻⁶ over a tile; the shipped one, trained
/// with best-offset negatives, has learnt to ignore the offset: 3·10⁻⁵).
#[test]
fn best_offset_negatives_take_the_best_cell() {
    use rewag_net::{preprocess, shortcut::FrameScorer};
    let batch = four_apart();
    let taught = Negatives {
        tile_side: Some(60.0),
        wrong_offset: true,
        wrong_heading: false,
        best_offset: false,
    };
    let model = fit(untrained(), &batch, TRIPLET, taught);
    let negatives = Negatives {
        tile_side: Some(60.0),
        wrong_offset: false,
        wrong_heading: false,
        best_offset: true,
    };
    let s = scores(
        &model,
        &batch,
        &[],
        negatives,
        &mut Pcg64Mcg::seed_from_u64(8),
    );
    let nb = batch.len();
    assert_eq!(s.neg.dims(), [nb, nb]);
    let neg = values(s.neg);
    let c = &model.config;
    let n = 30; // dense grid points per axis, 10 per cell
    let mut meaningful = 0;
    for (i, e) in batch.iter().enumerate() {
        let image = preprocess::batch(&[&e.ground], c.ground_size, c.normalization, &model.device);
        let scorer = FrameScorer::new(model.pose_basis(&model.ground_frame(image, &[e.fov_deg])));
        // Columns: the hard negative, then the other examples' positives.
        let tiles = std::iter::once(
            e.hard
                .as_ref()
                .expect("ExampleTiles::ALL renders the hard negative"),
        )
        .chain(
            batch
                .iter()
                .enumerate()
                .filter(|&(j, _)| j != i)
                .map(|(_, o)| &o.positive),
        );
        for (col, tile) in tiles.enumerate() {
            let t = scorer.tile(&model.tile_descriptors(&[tile]));
            let (mut best, mut worst) = (f32::MIN, f32::MAX);
            let mut cell_worst = [f32::MAX; 9];
            for a in 0..n {
                for b in 0..n {
                    let at = |k: usize| (k as f32 + 0.5) / n as f32 - 0.5;
                    let u = c.pose.encode(e.heading as f32, at(a), at(b));
                    let v = scorer.similarity(&t, u);
                    let cell = (a * 3 / n) + 3 * (b * 3 / n);
                    cell_worst[cell] = cell_worst[cell].min(v);
                    best = best.max(v);
                    worst = worst.min(v);
                }
            }
            let floor = cell_worst.iter().cloned().fold(f32::MIN, f32::max);
            let got = neg[i * nb + col];
            assert!(
                got >= floor - 1e-4 && got <= best + 1e-4,
                "example {i}, negative {col}: {got} not in [{floor}, {best}]"
            );
            // The lower bound says something only where the scores vary.
            if floor - worst > 1e-3 {
                meaningful += 1;
            }
        }
    }
    assert!(
        meaningful >= nb * nb * 2 / 3,
        "only {meaningful} of {} pairs vary with the offset",
        nb * nb
    );
}
