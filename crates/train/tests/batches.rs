//! How batches are composed: local batches stay in their square, an
//! example whose pose lies in another's positive tile is not that example's
//! negative, and the tiles drawn from anywhere in the city are negatives of
//! every example whose pose they do not contain.

use burn::tensor::Device;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use rewag_geo::Enu;
use rewag_net::{Model, NetConfig};
use rewag_train::config::TrainConfig;
use rewag_train::pairs::{
    example_at, on_road, tile, AnywhereTile, Example, ExampleTiles, PairConfig,
};
use rewag_train::sampling::ExampleSource;
use rewag_train::sampling::{anywhere_at, batch_at};
use rewag_train::step::{scores, Negatives};
use rewag_world::City;

mod common;
use common::{city, city_of, examples, small_pairs, values};

/// Largest extent (metres, either axis) of a batch's positions.
fn spread(cfg: &TrainConfig, source: &ExampleSource, step: usize) -> f64 {
    let batch = batch_at(cfg, source, step).unwrap();
    let (xs, ys): (Vec<f64>, Vec<f64>) = batch
        .iter()
        .map(|(_, e)| (e.position.x, e.position.y))
        .unzip();
    range(&xs).max(range(&ys))
}

/// Largest minus smallest value.
fn range(v: &[f64]) -> f64 {
    v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
}

#[test]
fn local_batches_stay_in_their_square() {
    let source = ExampleSource::Cities(vec![city()]);
    let mut cfg = TrainConfig {
        batch: 12,
        pairs: small_pairs(),
        batch_area: 300.0,
        ..TrainConfig::default()
    };
    for step in 0..4 {
        let s = spread(&cfg, &source, step);
        assert!(s <= 300.0, "step {step}: positions spread over {s:.0} m");
    }
    // Drawn from the whole city, the same batches spread much wider.
    cfg.batch_area = 0.0;
    let widest = (0..4).map(|s| spread(&cfg, &source, s)).fold(0.0, f64::max);
    assert!(
        widest > 600.0,
        "whole-city batches spread only {widest:.0} m"
    );
}

#[test]
fn a_tile_that_contains_the_pose_is_no_negative() {
    let city = city();
    let cfg = small_pairs();
    let mut rng = Pcg64Mcg::seed_from_u64(4);
    let t = cfg.tile_side;
    // Two examples 10 m apart (each inside the other's positive tile, whose
    // centre is within T/4 of its pose) and one far away.
    let poses = [
        Enu::new(0.0, 0.0),
        Enu::new(10.0, 0.0),
        Enu::new(400.0, 300.0),
    ];
    let batch = examples(&city, &cfg, &poses, &mut rng);
    let model = Model::new(NetConfig::tiny(), &Device::flex(), 1).unwrap();
    let mut valid = |tile_side| {
        let negatives = Negatives {
            tile_side,
            wrong_offset: false,
            wrong_heading: false,
            best_offset: false,
        };
        values(scores(&model, &batch, &[], negatives, &mut rng).valid)
    };
    // Rows: the hard negative first, then the other examples in order.
    assert_eq!(
        valid(Some(t)),
        vec![1.0, 0.0, 1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0]
    );
    // Without a shared metric frame nothing is left out.
    assert_eq!(valid(None), vec![1.0; 9]);
}

/// Whether the positive tile of `other` (its centre: the pose less the
/// offset, in tile sides) holds the pose of `e`.
fn positive_holds(other: &Example, e: &Example, t: f64) -> bool {
    let cx = other.position.x - other.positive_offset[0] * t;
    let cy = other.position.y - other.positive_offset[1] * t;
    (e.position.x - cx).abs() < t / 2.0 && (e.position.y - cy).abs() < t / 2.0
}

#[test]
fn neighbourhood_batches_never_make_a_positive_another_examples_negative() {
    // Batches from 90 m squares: many examples lie in each other's tiles.
    let source = ExampleSource::Cities(vec![city()]);
    let cfg = TrainConfig {
        batch: 10,
        pairs: small_pairs(),
        batch_area: 90.0,
        ..TrainConfig::default()
    };
    let t = cfg.pairs.tile_side;
    let model = Model::new(NetConfig::tiny(), &Device::flex(), 1).unwrap();
    let negatives = Negatives {
        tile_side: Some(t),
        ..Negatives::default()
    };
    let (mut shared, mut pairs) = (0, 0);
    for step in 0..3 {
        let batch: Vec<Example> = batch_at(&cfg, &source, step)
            .unwrap()
            .into_iter()
            .map(|(_, e)| e)
            .collect();
        let mut rng = Pcg64Mcg::seed_from_u64(step as u64);
        let valid = values(scores(&model, &batch, &[], negatives, &mut rng).valid);
        let b = batch.len();
        // Rows: the hard negative, then the other examples in order.
        for (i, e) in batch.iter().enumerate() {
            let row = &valid[i * b..(i + 1) * b];
            assert_eq!(row[0], 1.0, "step {step}, example {i}: hard negative");
            for (k, j) in (0..b).filter(|&j| j != i).enumerate() {
                let holds = positive_holds(&batch[j], e, t);
                assert_eq!(
                    row[1 + k],
                    if holds { 0.0 } else { 1.0 },
                    "step {step}: example {j}'s positive tile and example {i}'s pose"
                );
                shared += usize::from(holds);
                pairs += 1;
            }
        }
    }
    // The case the mask is for must occur, and not everywhere.
    assert!(
        shared > 0 && shared < pairs,
        "{shared} of {pairs} pairs share a tile"
    );
}

#[test]
fn wrong_offset_and_heading_negatives_only_where_the_pose_has_that_input() {
    use rewag_net::PoseEncoding::{self, *};
    let city = city();
    let cfg = small_pairs();
    let mut rng = Pcg64Mcg::seed_from_u64(5);
    let poses = [
        Enu::new(0.0, 0.0),
        Enu::new(300.0, 0.0),
        Enu::new(0.0, 300.0),
    ];
    let batch = examples(&city, &cfg, &poses, &mut rng);
    // (pose input, wrong offset, wrong heading, negative columns): the
    // hard one and two in-batch, then one per wrong input the pose has.
    let cases: [(PoseEncoding, bool, bool, usize); 8] = [
        (Full, true, false, 4),
        (CameraFrame, true, false, 4),
        (HeadingOnly, true, false, 3),
        (None, true, false, 3),
        (Full, false, true, 4),
        (Full, true, true, 5),
        (HeadingOnly, true, true, 4),
        (None, true, true, 3),
    ];
    for (pose, wrong_offset, wrong_heading, columns) in cases {
        let negatives = Negatives {
            tile_side: Some(cfg.tile_side),
            wrong_offset,
            wrong_heading,
            best_offset: false,
        };
        let net = NetConfig {
            pose,
            ..NetConfig::tiny()
        };
        let model = Model::new(net, &Device::flex(), 1).unwrap();
        let s = scores(&model, &batch, &[], negatives, &mut rng);
        assert_eq!(s.neg.dims(), [3, columns], "{pose:?}");
        assert_eq!(s.valid.dims(), [3, columns], "{pose:?}");
        // Each example's own tile at a wrong pose is a true negative.
        let valid = values(s.valid);
        for col in 3..columns {
            assert!(valid.iter().skip(col).step_by(columns).all(|v| *v == 1.0));
        }
    }
}

#[test]
fn anywhere_tiles_come_from_the_whole_city_and_repeat_per_step() {
    let source = ExampleSource::Cities(vec![city(), city_of(32)]);
    let cfg = TrainConfig {
        pairs: small_pairs(),
        anywhere_negatives: 24,
        ..TrainConfig::default()
    };
    let centres = |step| -> Vec<Enu> {
        anywhere_at(&cfg, &source, step)
            .iter()
            .map(|t| t.centre)
            .collect()
    };
    let first = anywhere_at(&cfg, &source, 3);
    assert_eq!(first.len(), 24);
    // The same step gives the same tiles (a resumed run sees them again)...
    assert_eq!(
        centres(3),
        first.iter().map(|t| t.centre).collect::<Vec<_>>()
    );
    // ...another step other ones.
    assert_ne!(centres(5), centres(3));
    // Step 3 is the second city's batch: its tiles are that city's.
    let ExampleSource::Cities(cities) = &source else {
        unreachable!()
    };
    for t in &first {
        assert_eq!(t.image, tile(&cities[1], &cfg.pairs, t.centre));
    }
    // Centred anywhere: many not on a road, spread over the city.
    let all: Vec<Enu> = (0..4).flat_map(centres).collect();
    let road = |p: Enu| on_road(cities[1].plan().surface(p));
    let off_road = all.iter().filter(|&&p| !road(p)).count();
    assert!(
        off_road * 3 > all.len(),
        "{off_road} of {} centres off the roads",
        all.len()
    );
    let xs: Vec<f64> = all.iter().map(|p| p.x).collect();
    let range = range(&xs);
    assert!(range > 800.0, "centres spread over only {range:.0} m");
}

#[test]
fn anywhere_tiles_are_negatives_unless_they_contain_the_pose() {
    use rewag_net::{preprocess, shortcut::FrameScorer, PoseEncoding};
    let city = city();
    let cfg = small_pairs();
    let mut rng = Pcg64Mcg::seed_from_u64(9);
    let poses = [
        Enu::new(0.0, 0.0),
        Enu::new(300.0, 0.0),
        Enu::new(-200.0, 250.0),
    ];
    let batch = examples(&city, &cfg, &poses, &mut rng);
    // One tile with the third pose in it, one far from every pose.
    let anywhere: Vec<AnywhereTile> = [Enu::new(-210.0, 262.0), Enu::new(500.0, -500.0)]
        .into_iter()
        .map(|centre| AnywhereTile {
            centre,
            image: tile(&city, &cfg, centre),
        })
        .collect();
    let net = NetConfig {
        pose: PoseEncoding::None,
        ..NetConfig::tiny()
    };
    let model = Model::new(net, &Device::flex(), 2).unwrap();
    let negatives = Negatives {
        tile_side: Some(cfg.tile_side),
        wrong_offset: false,
        wrong_heading: false,
        best_offset: false,
    };
    let s = scores(&model, &batch, &anywhere, negatives, &mut rng);
    // Columns: the hard negative, the two other examples, the two tiles.
    assert_eq!(s.neg.dims(), [3, 5]);
    let valid = values(s.valid);
    assert_eq!(
        valid,
        vec![
            1.0, 1.0, 1.0, 1.0, 1.0, //
            1.0, 1.0, 1.0, 1.0, 1.0, //
            1.0, 1.0, 1.0, 0.0, 1.0,
        ]
    );
    // Each tile's column is the similarity of that view and that tile.
    let neg = values(s.neg);
    let c = &model.config;
    for (i, e) in batch.iter().enumerate() {
        let image = preprocess::batch(&[&e.ground], c.ground_size, c.normalization, &model.device);
        let scorer = FrameScorer::new(model.pose_basis(&model.ground_frame(image, &[e.fov_deg])));
        for (j, t) in anywhere.iter().enumerate() {
            let coef = scorer.tile(&model.tile_descriptors(&[&t.image]));
            let want = scorer.similarity(&coef, c.pose.encode(e.heading as f32, 0.0, 0.0));
            let got = neg[i * 5 + 3 + j];
            assert!(
                (got - want).abs() < 1e-4,
                "view {i}, tile {j}: {got} vs {want}"
            );
        }
    }
}

/// With heading bins every tile of an example is turned so that the bin
/// nearest its heading faces up, and the batch scores its positive in
/// that turn's axes, as the localizer will (`NetConfig::encode_pose`).
#[test]
fn heading_bins_turn_every_tile_of_an_example() {
    use rewag_net::preprocess;
    use rewag_net::shortcut::FrameScorer;
    let city = city();
    let cfg = small_pairs();
    let model = binned_model();
    let c = &model.config;
    let tiles = ExampleTiles {
        heading_bins: 8,
        ..ExampleTiles::ALL
    };
    let mut rng = Pcg64Mcg::seed_from_u64(12);
    let batch = two_binned(&city, tiles, 12);
    for e in &batch {
        let turn = c.tile_pose(e.heading, 0.0, 0.0);
        assert_eq!(e.up, Some(turn.up), "the bin nearest the heading");
        let (centre, want) = positive_turned(&city, e, turn.up);
        assert_eq!(e.positive, want, "the positive tile is turned");
        assert_ne!(e.positive, tile(&city, &cfg, centre), "…not north-up");
    }
    let s = scores(&model, &batch, &[], Negatives::default(), &mut rng);
    let pos = values(s.pos);
    for (i, e) in batch.iter().enumerate() {
        let image = preprocess::batch(&[&e.ground], c.ground_size, c.normalization, &model.device);
        let scorer = FrameScorer::new(model.pose_basis(&model.ground_frame(image, &[e.fov_deg])));
        let (_, u) = c.encode_pose(e.heading, e.positive_offset[0], e.positive_offset[1]);
        let want = scorer.similarity(&scorer.tile(&model.tile_descriptors(&[&e.positive])), u);
        assert!(
            (pos[i] - want).abs() < 1e-4,
            "example {i}: batch {} vs {want}",
            pos[i]
        );
        // The pose in the north-up axes would score otherwise.
        let raw = c.pose.encode(
            e.heading as f32,
            e.positive_offset[0] as f32,
            e.positive_offset[1] as f32,
        );
        let north = scorer.similarity(&scorer.tile(&model.tile_descriptors(&[&e.positive])), raw);
        assert!(
            (north - want).abs() > 1e-3,
            "example {i}: the turn's axes changed nothing"
        );
    }
}

/// A tiny pose-aware model with 8 heading bins, its head weights large
/// enough for the pose to matter (SAFA's initialization makes the
/// attention nearly constant).
fn binned_model() -> Model {
    let net = NetConfig {
        heading_bins: 8,
        ..NetConfig::tiny()
    };
    let mut model = Model::new(net, &Device::flex(), 2).unwrap();
    let head = &mut model.net.ground_head;
    head.w1 = burn::module::Param::from_tensor((head.w1.val() * 60.0).detach());
    head.w2 = burn::module::Param::from_tensor((head.w2.val() * 60.0).detach());
    model
}

/// Two examples 600 m apart in `city`, with `tiles`, each with its own
/// generator (seeded `seed` and `seed + 1`), as training draws them.
fn two_binned(city: &City, tiles: ExampleTiles, seed: u64) -> Vec<Example> {
    let poses = [Enu::new(-300.0, 0.0), Enu::new(300.0, 0.0)];
    (0..2)
        .map(|k| {
            let mut rng = Pcg64Mcg::seed_from_u64(seed + k as u64);
            example_at(
                city,
                &small_pairs(),
                road_near(city, poses[k]),
                tiles,
                &mut rng,
            )
        })
        .collect()
}

/// The centre of `e`'s positive tile and that tile turned so that the
/// heading `up` faces its top, rendered afresh.
fn positive_turned(city: &City, e: &Example, up: f64) -> (Enu, image::RgbImage) {
    let cfg = small_pairs();
    let t = cfg.tile_side;
    let centre = Enu::new(
        e.position.x - e.positive_offset[0] * t,
        e.position.y - e.positive_offset[1] * t,
    );
    let mut turned =
        city.squares_turned(centre, t, cfg.tile_px, &[up], rewag_world::Condition::Sunny);
    (centre, turned.remove(0))
}

/// With heading bins a wrong-heading negative is the positive tile turned
/// for the wrong heading (at least 30° off) and scored in that turn's axes,
/// as a particle at the true place with that heading is; asking for it
/// changes nothing else of the example.
#[test]
fn heading_bins_score_a_wrong_heading_against_its_own_turn() {
    use rewag_net::preprocess;
    use rewag_net::shortcut::FrameScorer;
    let city = city();
    let model = binned_model();
    let c = &model.config;
    let plain = ExampleTiles {
        heading_bins: 8,
        ..ExampleTiles::ALL
    };
    let turned = ExampleTiles {
        turned: true,
        ..plain
    };
    let batch = two_binned(&city, turned, 12);
    let without = two_binned(&city, plain, 12);
    for (e, w) in batch.iter().zip(&without) {
        assert!(w.turned.is_none());
        assert_eq!(
            (e.position, e.heading, e.positive_offset),
            (w.position, w.heading, w.positive_offset),
            "the turned tile is drawn last"
        );
        assert!(e.positive == w.positive && e.ground == w.ground);
        let t = e.turned.as_ref().expect("asked for");
        let off = rewag_geo::heading::diff_rad(t.heading, e.heading).abs();
        assert!(
            off >= 30f64.to_radians() - 1e-9,
            "{}° off",
            off.to_degrees()
        );
        let turn = c.tile_pose(t.heading, 0.0, 0.0);
        assert_eq!(t.up, turn.up, "the bin nearest the wrong heading");
        let (_, want) = positive_turned(&city, e, turn.up);
        assert!(t.image == want, "the positive tile in the wrong turn");
        assert!(t.image != e.positive, "…not the positive's turn");
    }
    let negatives = Negatives {
        tile_side: Some(60.0),
        wrong_heading: true,
        ..Negatives::default()
    };
    let s = scores(
        &model,
        &batch,
        &[],
        negatives,
        &mut Pcg64Mcg::seed_from_u64(4),
    );
    let [b, m] = s.neg.dims();
    assert_eq!(
        [b, m],
        [2, 3],
        "hard, the other positive, the wrong heading"
    );
    let neg = values(s.neg);
    for (i, e) in batch.iter().enumerate() {
        let t = e.turned.as_ref().unwrap();
        let image = preprocess::batch(&[&e.ground], c.ground_size, c.normalization, &model.device);
        let scorer = FrameScorer::new(model.pose_basis(&model.ground_frame(image, &[e.fov_deg])));
        let (_, u) = c.encode_pose(t.heading, e.positive_offset[0], e.positive_offset[1]);
        let want = scorer.similarity(&scorer.tile(&model.tile_descriptors(&[&t.image])), u);
        let got = neg[i * m + m - 1];
        assert!(
            (got - want).abs() < 1e-4,
            "example {i}: batch {got} vs {want}"
        );
    }
}

/// A road position near `p`.
fn road_near(city: &City, p: Enu) -> Enu {
    let mut rng = Pcg64Mcg::seed_from_u64(3);
    rewag_train::pairs::road_position_near(city, p, 100.0, &mut rng)
}

/// With the city's orthophoto kept (`TrainConfig::orthophotos`), each
/// positive tile is cut from it at a centre on its pixel grid, within the
/// positive reach of the pose, and is the tile rendered afresh there.
#[test]
fn positives_cut_from_the_orthophoto_are_the_rendered_tiles() {
    let rendered = city();
    let cfg = small_pairs();
    let mut kept = rendered.clone();
    kept.keep_orthophoto(cfg.tile_side, cfg.tile_px, rewag_world::Condition::Sunny);
    let tiles = ExampleTiles {
        heading_bins: 8,
        ..ExampleTiles::ALL
    };
    let pixel = cfg.tile_side / f64::from(cfg.tile_px);
    for seed in 0..24 {
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let p = road_near(&kept, Enu::new(-500.0 + 40.0 * seed as f64, 100.0));
        let e = example_at(&kept, &cfg, p, tiles, &mut rng);
        assert!(
            e.positive_offset
                .iter()
                .all(|o| o.abs() <= cfg.positive_reach),
            "offset {:?} beyond the reach",
            e.positive_offset
        );
        let (centre, want) = positive_turned(&rendered, &e, e.up.unwrap());
        assert_eq!(
            kept.snap_tile_centre(centre, cfg.tile_side, cfg.tile_px),
            centre
        );
        assert_eq!(
            e.positive, want,
            "seed {seed}: the cut tile is the rendered one"
        );
        // The same draw without the orthophoto: the centre moved by at
        // most a pixel (half a pixel, or one more to stay in reach).
        let mut rng = Pcg64Mcg::seed_from_u64(seed);
        let plain = example_at(&rendered, &cfg, p, tiles, &mut rng);
        for k in 0..2 {
            let moved = (plain.positive_offset[k] - e.positive_offset[k]).abs() * cfg.tile_side;
            assert!(moved <= pixel + 1e-9, "seed {seed}: moved {moved} m");
        }
        assert_eq!(plain.ground, e.ground, "the view is the same");
    }
}

#[test]
fn a_canvas_model_trains_on_views_laid_out_on_its_canvas() {
    // 60-61° views for a model with a 90° canvas: each example keeps its
    // FOV, and its view fills the central tan 30.5° / tan 45° of the image,
    // the rim one flat colour; without the canvas the view fills it all.
    let source = ExampleSource::Cities(vec![city()]);
    let plain = TrainConfig {
        batch: 6,
        pairs: PairConfig {
            fov_range_deg: Some([60.0, 61.0]),
            ground_size: [64, 32],
            ..small_pairs()
        },
        net: NetConfig {
            ground_size: [32, 64],
            ..NetConfig::tiny()
        },
        ..TrainConfig::default()
    };
    let on_canvas = TrainConfig {
        net: NetConfig {
            ground_canvas_deg: 90.0,
            ..plain.net.clone()
        },
        ..plain.clone()
    };
    let rim_is_flat = |e: &Example| {
        let g = &e.ground;
        let corner = g.get_pixel(0, 0);
        [
            (63, 0),
            (0, 31),
            (63, 31),
            (5, 16),
            (58, 16),
            (32, 2),
            (32, 29),
        ]
        .iter()
        .all(|&(x, y)| g.get_pixel(x, y) == corner)
    };
    let canvas = batch_at(&on_canvas, &source, 0).unwrap();
    let stretched = batch_at(&plain, &source, 0).unwrap();
    for ((_, c), (_, s)) in canvas.iter().zip(&stretched) {
        assert!((60.0..61.0).contains(&c.fov_deg), "{}", c.fov_deg);
        assert_eq!(c.ground.dimensions(), (64, 32));
        assert!(rim_is_flat(c), "the canvas around a 60° view is flat");
        // The same view, stretched: its centre is the canvas's centre
        // scaled up, and its rim shows the street.
        assert_eq!((c.position, c.heading), (s.position, s.heading));
        assert!(!rim_is_flat(s));
    }
}
