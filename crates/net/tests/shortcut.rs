//! The shortcut against the full SAFA head, evaluated per particle.

use burn::tensor::{Device, Tensor};
mod common;
use common::{noise, to_vec};
use rewag_net::shortcut::{similarities, FrameScorer, Headings, ParticlePoses, TileCache};
use rewag_net::{Model, NetConfig, PoseEncoding};

fn uniform(state: &mut u64) -> f32 {
    *state = state
        .wrapping_mul(6364136223846793005)
        .wrapping_add(1442695040888963407);
    ((*state >> 40) as f32) / (1u64 << 24) as f32
}

#[test]
fn shortcut_equals_direct_evaluation_at_10000_poses() {
    let device = Device::flex();
    // Mirrored models too: two frames' bases end to end, the second's pose
    // mirrored (NetConfig::mirror); and models that sum a view's descriptor
    // with its central crop's (NetConfig::ground_crop), a frame of two
    // images; and models whose ground head is told the FOV
    // (NetConfig::fov_input), which joins g0.
    for (seed, pose, mirror, crop, fov) in [
        (1u64, PoseEncoding::Full, false, false, false),
        (2, PoseEncoding::HeadingOnly, false, false, false),
        (3, PoseEncoding::None, false, false, false),
        (4, PoseEncoding::CameraFrame, false, false, false),
        (5, PoseEncoding::Full, true, false, false),
        (2, PoseEncoding::HeadingOnly, true, false, false),
        (7, PoseEncoding::CameraFrame, true, false, false),
        (8, PoseEncoding::Full, false, true, false),
        (5, PoseEncoding::Full, true, true, false),
        (1, PoseEncoding::Full, false, false, true),
        (11, PoseEncoding::HeadingOnly, false, false, true),
        (10, PoseEncoding::Full, true, true, true),
    ] {
        let mut config = NetConfig::small();
        config.sat_size = [64, 64];
        config.ground_size = [64, 32];
        config.pose = pose;
        config.mirror = mirror;
        config.ground_crop = if crop { 0.8 } else { 0.0 };
        config.fov_input = fov;
        let mut model = Model::new(config, &device, seed).unwrap();
        // Larger pose weights than SAFA's init, so the pose really matters.
        let [_, zin, _] = model.net.ground_head.w1.val().dims();
        let (_, p) = model.config.positions();
        let shared = p + model.config.frame_inputs();
        let scale: Vec<f32> = (0..zin)
            .map(|r| if r < shared { 1.0 } else { 300.0 })
            .collect();
        let scale = Tensor::<1>::from_data(burn::tensor::TensorData::new(scale, [zin]), &device)
            .reshape([1, zin, 1]);
        model.net.ground_head.w1 =
            burn::module::Param::from_tensor(model.net.ground_head.w1.val() * scale);
        // Unit tile descriptors: a mirrored model's are two unit halves
        // over √2 (any two do for the algebra).
        let halves = if mirror { 2 } else { 1 };
        let tiles: Vec<f32> =
            to_vec(model.satellite(noise([12 * halves, 3, 64, 64], 124, &device)))
                .into_iter()
                .map(|v| v / (halves as f32).sqrt())
                .collect();
        let dim = model.config.descriptor_dim();
        assert_eq!(tiles.len(), 12 * dim);
        let images = if crop { 2 } else { 1 };
        let frame = model.ground_frame(
            noise([images, 3, 64, 32], 814, &device),
            &[72.0, 59.8][..images],
        );
        assert_eq!(frame.features.len(), images);
        let scorer = FrameScorer::new(model.pose_basis(&frame));

        let n = 10_000;
        let mut rng = seed * 77 + 5;
        let tile_of: Vec<Option<u32>> = (0..n)
            .map(|_| Some((uniform(&mut rng) * 12.0) as u32 % 12))
            .collect();
        let offsets: Vec<[f32; 2]> = (0..n)
            .map(|_| [uniform(&mut rng) - 0.5, uniform(&mut rng) - 0.5])
            .collect();
        let headings: Vec<f32> = (0..n)
            .map(|_| uniform(&mut rng) * std::f32::consts::TAU)
            .collect();
        // Per-particle headings, then one heading shared by the frame (the
        // localizer's case, which has its own fast path).
        let shared = vec![1.3f32; n];
        for (headings, kind) in [
            (&headings, Headings::PerParticle(&headings)),
            (&shared, Headings::Shared(1.3)),
        ] {
            let poses = ParticlePoses {
                tiles: &tile_of,
                offsets: &offsets,
                headings: kind,
            };
            let mut fast = vec![0.0; n];
            similarities(
                &scorer,
                &|t| Some(&tiles[t as usize * dim..(t as usize + 1) * dim]),
                &poses,
                &mut TileCache::default(),
                &mut fast,
            );

            let u: Vec<[f32; 4]> = (0..n)
                .map(|i| pose.encode(headings[i], offsets[i][0], offsets[i][1]))
                .collect();
            let g = to_vec(model.ground_at_poses(&frame, model.pose_tensor(&u)));
            let (mut worst, mut spread) = (0.0f32, (f32::MAX, f32::MIN));
            for i in 0..n {
                let t = tile_of[i].unwrap() as usize;
                let direct: f32 = g[i * dim..(i + 1) * dim]
                    .iter()
                    .zip(&tiles[t * dim..(t + 1) * dim])
                    .map(|(a, b)| a * b)
                    .sum();
                worst = worst.max((direct - fast[i]).abs());
                spread = (spread.0.min(direct), spread.1.max(direct));
            }
            let which = match poses.headings {
                Headings::Shared(_) => "shared heading",
                Headings::PerParticle(_) => "per-particle headings",
            };
            let which = format!(
                "{which}{}{}{}",
                if mirror { ", mirrored" } else { "" },
                if crop { ", cropped" } else { "" },
                if fov { ", told the FOV" } else { "" }
            );
            eprintln!(
                "{pose:?}, {which}: max |shortcut − direct| = {worst:e}, similarities in {spread:?}"
            );
            assert!(worst <= 1e-5, "{pose:?}, {which}: {worst:e}");
            // The test is only meaningful if the similarities vary.
            assert!(
                spread.1 - spread.0 > 0.005,
                "{pose:?}, {which}: similarities barely vary: {spread:?}"
            );
        }
    }
}

#[test]
fn outside_particles_score_nan() {
    let device = Device::flex();
    let mut config = NetConfig::small();
    config.sat_size = [32, 32];
    config.ground_size = [32, 16];
    let model = Model::new(config, &device, 9).unwrap();
    let frame = model.ground_frame(noise([1, 3, 32, 16], 328, &device), &[90.0]);
    let scorer = FrameScorer::new(model.pose_basis(&frame));
    let dim = model.config.descriptor_dim();
    let tile = vec![1.0 / (dim as f32).sqrt(); dim];
    let tiles = [Some(0), None, Some(7)];
    let poses = ParticlePoses {
        tiles: &tiles,
        offsets: &[[0.0; 2]; 3],
        headings: Headings::Shared(1.0),
    };
    let mut out = [0.0; 3];
    similarities(
        &scorer,
        &|t| (t == 0).then_some(&tile[..]),
        &poses,
        &mut TileCache::default(),
        &mut out,
    );
    assert!(out[0].is_finite() && out[1].is_nan() && out[2].is_nan());
}

/// A head told the FOV scores the same image differently as a 60° and as a
/// 90° view (and the FOV reaches the shortcut's basis); one not told it
/// scores both alike.
#[test]
fn a_head_told_the_fov_scores_a_view_by_it() {
    let device = Device::flex();
    for told in [false, true] {
        let mut config = NetConfig::small();
        config.sat_size = [32, 32];
        config.ground_size = [32, 16];
        config.fov_input = told;
        let mut model = Model::new(config, &device, 4).unwrap();
        // The rows after m (the FOV's, then the pose's) larger than SAFA's
        // init, so that they matter.
        let [_, zin, _] = model.net.ground_head.w1.val().dims();
        let (_, p) = model.config.positions();
        let scale: Vec<f32> = (0..zin).map(|r| if r < p { 1.0 } else { 300.0 }).collect();
        let scale = Tensor::<1>::from_data(burn::tensor::TensorData::new(scale, [zin]), &device)
            .reshape([1, zin, 1]);
        let head = &mut model.net.ground_head;
        head.w1 = burn::module::Param::from_tensor(head.w1.val() * scale);
        let dim = model.config.descriptor_dim();
        let tile = to_vec(model.satellite(noise([1, 3, 32, 32], 5, &device)));
        assert_eq!(tile.len(), dim);
        let images = noise([1, 3, 32, 16], 328, &device);
        let score = |fov: f64| {
            let scorer =
                FrameScorer::new(model.pose_basis(&model.ground_frame(images.clone(), &[fov])));
            scorer.similarity(
                &scorer.tile(&tile),
                PoseEncoding::Full.encode(0.4, 0.1, -0.2),
            )
        };
        let (narrow, wide) = (score(60.0), score(90.0));
        if told {
            // Rounding moves a score by ~1e-7; the FOV here by ~2e-4.
            assert!((narrow - wide).abs() > 5e-5, "{narrow} against {wide}");
        } else {
            assert_eq!(narrow, wide);
        }
    }
}
