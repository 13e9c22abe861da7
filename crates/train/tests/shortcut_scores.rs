//! Training scores every pose through the exact shortcut (g(u) = g0 + G u,
//! DESIGN.md §3) instead of a head pass per pose: the scores, the loss and
//! its gradients equal the direct evaluation's to float rounding, for
//! every pose encoding and every kind of negative, the ground head told
//! each view's FOV or not; and leaving the
//! semi-positive tiles out of a loss that does not use them changes
//! nothing but rounding.

use burn::module::Module;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use rewag_net::{Model, NetConfig, PoseEncoding};
use rewag_train::loss::Loss;
use rewag_train::pairs::{anywhere_tile, example, ExampleTiles, PairConfig};
use rewag_train::step::{loss_of, scores_of, BatchImages, BatchScores, Negatives, Scoring};
use rewag_world::{City, CityConfig, Style};

fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (x - y).abs())
        .fold(0.0, f32::max)
}

struct Batch {
    examples: Vec<rewag_train::pairs::Example>,
    anywhere: Vec<rewag_train::pairs::AnywhereTile>,
}

fn batch() -> Batch {
    let city = City::new(CityConfig {
        seed: 41,
        style: Style::Grid,
        size: 1200.0,
        origin: None,
    })
    .unwrap();
    // Views of several FOVs, so that a head told them sees them differ.
    let pairs = PairConfig {
        tile_px: 32,
        ground_size: [32, 16],
        fov_range_deg: Some([60.0, 100.0]),
        ..PairConfig::default()
    };
    let mut rng = Pcg64Mcg::seed_from_u64(5);
    Batch {
        examples: (0..5)
            .map(|_| example(&city, &pairs, ExampleTiles::ALL, &mut rng))
            .collect(),
        anywhere: (0..2)
            .map(|_| anywhere_tile(&city, &pairs, &mut rng))
            .collect(),
    }
}

/// A tiny model whose head weights are large enough for the pose to
/// matter (SAFA's initialization makes the attention nearly constant).
fn model(pose: PoseEncoding, fov_input: bool, device: &Device) -> Model {
    let mut m = Model::new(
        NetConfig {
            pose,
            fov_input,
            ..NetConfig::tiny()
        },
        device,
        7,
    )
    .unwrap();
    let head = &mut m.net.ground_head;
    head.w1 = burn::module::Param::from_tensor((head.w1.val() * 60.0).detach());
    head.w2 = burn::module::Param::from_tensor((head.w2.val() * 60.0).detach());
    m
}

fn scored(m: &Model, b: &Batch, negatives: Negatives, scoring: Scoring) -> BatchScores {
    let images = BatchImages::new(m, &b.examples, &b.anywhere, true);
    scores_of(
        m,
        images,
        &b.examples,
        &b.anywhere,
        negatives,
        scoring,
        &mut Pcg64Mcg::seed_from_u64(9),
    )
}

const ALL: Negatives = Negatives {
    tile_side: Some(60.0),
    wrong_offset: true,
    wrong_heading: true,
    best_offset: true,
};

#[test]
fn shortcut_scores_equal_the_direct_head_at_every_pose() {
    let b = batch();
    for (pose, fov) in [
        (PoseEncoding::Full, false),
        (PoseEncoding::CameraFrame, false),
        (PoseEncoding::HeadingOnly, false),
        (PoseEncoding::None, false),
        (PoseEncoding::Full, true),
        (PoseEncoding::None, true),
    ] {
        for negatives in [Negatives::default(), ALL] {
            let m = model(pose, fov, &Device::flex());
            let short = scored(&m, &b, negatives, Scoring::Shortcut);
            let direct = scored(&m, &b, negatives, Scoring::Direct);
            let (sn, dn) = (values(short.neg), values(direct.neg));
            let spread = dn.iter().cloned().fold(f32::MIN, f32::max)
                - dn.iter().cloned().fold(f32::MAX, f32::min);
            let diffs = [
                max_diff(&values(short.pos), &values(direct.pos)),
                max_diff(&values(short.semi.unwrap()), &values(direct.semi.unwrap())),
                max_diff(&sn, &dn),
            ];
            eprintln!("{pose:?} (FOV told: {fov}) {negatives:?}: max differences {diffs:?}, spread of negatives {spread:.3}");
            assert!(spread > 0.05, "{pose:?}: the scores hardly vary ({spread})");
            assert!(
                diffs.iter().all(|&d| d <= 1e-6),
                "{pose:?} {negatives:?}: {diffs:?}"
            );
            assert_eq!(values(short.valid), values(direct.valid));
        }
    }
}

/// The loss and the gradient of every parameter tensor, flattened.
fn loss_and_gradients(
    m: &Model,
    b: &Batch,
    which: Loss,
    semis: bool,
    scoring: Scoring,
) -> (f32, Vec<f32>) {
    let images = BatchImages::new(m, &b.examples, &b.anywhere, semis);
    let l = match scoring {
        Scoring::Shortcut => loss_of(
            m,
            images,
            &b.examples,
            &b.anywhere,
            which,
            ALL,
            &mut Pcg64Mcg::seed_from_u64(9),
        ),
        Scoring::Direct => {
            let s = scores_of(
                m,
                images,
                &b.examples,
                &b.anywhere,
                ALL,
                Scoring::Direct,
                &mut Pcg64Mcg::seed_from_u64(9),
            );
            let Loss::Triplet { alpha, .. } = which else {
                unreachable!()
            };
            rewag_train::loss::soft_margin_triplet(s.pos, s.neg, s.valid, alpha)
        }
    };
    let value = values(l.clone())[0];
    let grads = GradientsParams::from_grads(l.backward(), &m.net);
    let mut flat = Vec::new();
    let mut visit = Collect {
        grads: &grads,
        out: &mut flat,
    };
    m.net.visit(&mut visit);
    (value, flat)
}

struct Collect<'a> {
    grads: &'a GradientsParams,
    out: &'a mut Vec<f32>,
}

impl burn::module::ModuleVisitor for Collect<'_> {
    fn visit_float<const D: usize>(&mut self, param: &burn::module::Param<Tensor<D>>) {
        let g = self
            .grads
            .get::<D>(param.id)
            .expect("every parameter has a gradient");
        self.out.extend(values(g));
    }
}

#[test]
fn shortcut_loss_and_gradients_equal_the_direct_ones() {
    let b = batch();
    let device = Device::flex().autodiff();
    for fov in [false, true] {
        let m = model(PoseEncoding::Full, fov, &device);
        let triplet = Loss::Triplet {
            alpha: 10.0,
            semi_positives: false,
        };
        let (l_direct, g_direct) = loss_and_gradients(&m, &b, triplet, true, Scoring::Direct);
        let (l_short, g_short) = loss_and_gradients(&m, &b, triplet, true, Scoring::Shortcut);
        // Without the (unused) semi-positive tiles in the satellite batch.
        let (l_lean, g_lean) = loss_and_gradients(&m, &b, triplet, false, Scoring::Shortcut);
        let scale = g_direct.iter().fold(0.0f32, |a, g| a.max(g.abs()));
        eprintln!(
            "FOV told: {fov}: loss {l_direct} / {l_short} / {l_lean}; largest gradient {scale:.3e}, differences {:.2e} and {:.2e}",
            max_diff(&g_direct, &g_short),
            max_diff(&g_direct, &g_lean)
        );
        assert!(scale > 1e-4, "gradients vanish ({scale})");
        assert!((l_direct - l_short).abs() <= 1e-5 && (l_direct - l_lean).abs() <= 1e-5);
        assert!(max_diff(&g_direct, &g_short) <= 1e-5 * scale);
        assert!(max_diff(&g_direct, &g_lean) <= 1e-5 * scale);
    }
}
