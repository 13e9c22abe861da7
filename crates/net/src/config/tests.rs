//! What a configuration accepts, and how its options derive one another.

use super::{NetConfig, PoseEncoding};

#[test]
fn a_tile_sector_needs_heading_bins_and_a_half_angle() {
    let binned = NetConfig {
        heading_bins: 8,
        tile_sector_deg: 60.0,
        ..NetConfig::tiny()
    };
    assert_eq!(binned.validate(), Ok(()));
    let north_up = NetConfig {
        heading_bins: 0,
        ..binned.clone()
    };
    assert!(north_up.validate().unwrap_err().contains("heading bins"));
    for a in [-1.0, 181.0, f64::NAN] {
        let bad = NetConfig {
            tile_sector_deg: a,
            ..binned.clone()
        };
        assert!(
            bad.validate().unwrap_err().contains("tile_sector_deg"),
            "{a}"
        );
    }
    // Left out of the serialized config at 0, so older hashes hold.
    let plain = serde_json::to_string(&NetConfig::tiny()).unwrap();
    assert!(!plain.contains("tile_sector_deg"));
    assert!(serde_json::to_string(&binned)
        .unwrap()
        .contains("tile_sector_deg"));
}

#[test]
fn training_sees_the_architecture_without_how_it_is_used() {
    let used = NetConfig {
        heading_bins: 16,
        mirror: true,
        ground_crop: 0.8,
        turn_blend: true,
        ground_gamma: 0.5,
        ..NetConfig::small()
    };
    let trained = used.as_trained();
    assert!(!trained.mirror && trained.ground_crop == 0.0 && !trained.turn_blend);
    assert_eq!(trained.ground_gamma, 0.0);
    assert_eq!(trained.heading_bins, 16);
    assert_eq!(trained.used_as(&used), used);
    // A plain model is trained as it is used.
    let plain = NetConfig::small();
    assert_eq!(plain.as_trained(), plain);
}

#[test]
fn mirror_signs_mirror_the_pose() {
    // Mirrored left to right, a pose at heading ψ and offset (δx, δy)
    // in the tile's (column, row-up) axes is at −ψ and (−δx, δy).
    for pose in [
        PoseEncoding::Full,
        PoseEncoding::CameraFrame,
        PoseEncoding::HeadingOnly,
        PoseEncoding::None,
    ] {
        let c = NetConfig {
            pose,
            ..NetConfig::tiny()
        };
        for (h, dx, dy) in [
            (0.4f32, 0.3f32, -0.2f32),
            (-2.5, -0.1, 0.45),
            (3.1, 0.25, 0.0),
        ] {
            let got = c.mirror_pose(pose.encode(h, dx, dy));
            let want = pose.encode(-h, -dx, dy);
            for i in 0..4 {
                assert!(
                    (got[i] - want[i]).abs() < 1e-6,
                    "{pose:?} {i}: {got:?} {want:?}"
                );
            }
        }
    }
    // Left out of the serialized config when off, so older hashes hold.
    assert!(!serde_json::to_string(&NetConfig::tiny())
        .unwrap()
        .contains("mirror"));
}

#[test]
fn a_ground_canvas_is_a_fov_and_left_out_when_off() {
    let canvas = NetConfig {
        ground_canvas_deg: 90.0,
        ..NetConfig::tiny()
    };
    assert_eq!(canvas.validate(), Ok(()));
    for c in [-1.0, 180.0, f64::INFINITY, f64::NAN] {
        let bad = NetConfig {
            ground_canvas_deg: c,
            ..NetConfig::tiny()
        };
        assert!(
            bad.validate().unwrap_err().contains("ground_canvas_deg"),
            "{c}"
        );
    }
    let plain = serde_json::to_string(&NetConfig::tiny()).unwrap();
    assert!(!plain.contains("ground_canvas_deg"));
    assert!(serde_json::to_string(&canvas)
        .unwrap()
        .contains("ground_canvas_deg"));
}

#[test]
fn a_head_told_the_fov_codes_it_and_is_left_out_when_off() {
    let told = NetConfig {
        fov_input: true,
        ..NetConfig::tiny()
    };
    assert_eq!(told.fov_code(90.0), Some(0.0));
    assert_eq!(told.fov_code(60.0), Some(-1.0));
    assert_eq!(NetConfig::tiny().fov_code(60.0), None);
    // One more input row of the ground head's attention per head.
    let (_, pg) = told.positions();
    let more = told.parameters() - NetConfig::tiny().parameters();
    assert_eq!(more, (told.heads * (pg / 2)) as f64);
    assert!(!serde_json::to_string(&NetConfig::tiny())
        .unwrap()
        .contains("fov_input"));
    assert!(serde_json::to_string(&told).unwrap().contains("fov_input"));
}
