//! The views retrieval is measured on: drive frames look along their road.

use rewag_eval::HeldOutCity;
use rewag_train::pairs::on_road;
use rewag_world::Style;

#[test]
fn drive_views_stand_on_the_road_and_look_along_it() {
    let test = HeldOutCity::new(31, Style::Grid, 1200.0, 60.0).unwrap();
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
