//! The views retrieval is measured on: drive frames look along their road.

use rewag_eval::HeldOutCity;
use rewag_geo::Tiling;
use rewag_train::pairs::on_road;
use rewag_world::Style;

#[test]
fn drive_views_stand_on_the_road_and_look_along_it() {
    let test = HeldOutCity::new(31, Style::Grid, 1200.0, Tiling::PAPER).unwrap();
    // More than one drive's 200 frames: the second drive fills the rest.
    let poses = test.drive_poses(250).unwrap();
    assert_eq!(poses.len(), 250);
    for &(p, _) in &poses {
        assert!(
            on_road(test.city.plan().surface(p)),
            "a drive frame at {p:?} is off the road"
        );
    }
    // Frames are 30 m apart along the road: between most consecutive
    // frames of a drive the camera moves 30 m straight ahead (not at a
    // turn). Views at random headings would almost never do so.
    let ahead = poses[..200]
        .windows(2)
        .filter(|w| {
            let ((a, heading), (b, _)) = (w[0], w[1]);
            let (dx, dy) = (b.x - a.x, b.y - a.y);
            let forward = dx * heading.sin() + dy * heading.cos();
            let sideways = dx * heading.cos() - dy * heading.sin();
            (forward - 30.0).abs() < 1.0 && sideways.abs() < 1.0
        })
        .count();
    assert!(
        ahead >= 150,
        "only {ahead} of 199 steps go straight ahead of the camera"
    );
}

#[test]
fn views_near_a_tile_edge_are_counted_apart() {
    use burn::tensor::Device;
    use rewag_geo::Enu;
    use rewag_net::{Model, NetConfig};
    let model = Model::new(NetConfig::tiny(), &Device::flex(), 5).unwrap();
    let setting = (90.0, rewag_world::Condition::Sunny, 3);
    let on_60 = HeldOutCity::new(31, Style::Grid, 600.0, Tiling::PAPER).unwrap();
    // One view at a tile's centre, one 0.45 tile east of another's, one
    // 0.42 tile south of a third's: two of three near their tile's edge.
    let centre = |test: &HeldOutCity, k: usize| test.grid.centre(test.grid.tile(k).unwrap());
    let at = |test: &HeldOutCity| {
        let (a, b, c) = (centre(test, 12), centre(test, 34), centre(test, 56));
        vec![
            (a, 0.3),
            (Enu::new(b.x + 27.0, b.y), 1.0),
            (Enu::new(c.x, c.y - 25.2), 2.0),
        ]
    };
    let r = on_60.recall_at(&model, &on_60.tiles(&model), &at(&on_60), setting);
    assert_eq!(r.queries, 3);
    assert!((r.near_edge - 2.0 / 3.0).abs() < 1e-9, "{r:?}");
    let b = r.bottom_half_near_edge.expect("two views near an edge");
    assert!(b == 0.0 || b == 0.5 || b == 1.0, "{r:?}");
    // On tiles every 30 m the nearest centre is within a quarter tile: the
    // same poses are near no edge.
    let on_30 = HeldOutCity::new(31, Style::Grid, 600.0, Tiling::new(60.0, 30.0).unwrap()).unwrap();
    let r = on_30.recall_at(&model, &on_30.tiles(&model), &at(&on_60), setting);
    assert_eq!(
        (r.queries, r.near_edge, r.bottom_half_near_edge),
        (3, 0.0, None),
        "{r:?}"
    );
}
