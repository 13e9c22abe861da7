//! The synthetic city end to end: determinism, variety, drives, renders.

use rewag_geo::{Enu, TileGrid};
use rewag_world::export::png;
use rewag_world::surface::Surface;
use rewag_world::{Camera, City, CityConfig, Condition, DriveConfig, Style};

fn city(seed: u64, style: Style) -> City {
    City::new(CityConfig {
        seed,
        style,
        size: 2000.0,
        origin: None,
    })
    .unwrap()
}

/// One tile, one 90° view, one 72° view and one panorama at a drive pose.
fn renders(c: &City) -> Vec<Vec<u8>> {
    let grid = TileGrid::new(*c.area(), 60.0).unwrap();
    let f = c
        .drive(DriveConfig {
            frames: 5,
            ..DriveConfig::default()
        })
        .unwrap()
        .frames[4];
    let tile = grid.locate(f.truth.position).unwrap().tile;
    vec![
        png(&c.tile(&grid, tile, 128, Condition::Sunny)).unwrap(),
        png(&c.view(
            &Camera::street(f.truth.position, f.camera_heading, 90.0, 128, 64),
            Condition::Sunny,
        ))
        .unwrap(),
        png(&c.view(
            &Camera::street(f.truth.position, f.camera_heading, 72.0, 128, 64),
            Condition::Dusk,
        ))
        .unwrap(),
        png(&c.panorama(f.truth.position, 256, 128, Condition::Overcast)).unwrap(),
    ]
}

#[test]
fn same_seed_same_bytes_different_seed_different_city() {
    for style in [Style::Grid, Style::Organic] {
        let a = renders(&city(7, style));
        let b = renders(&city(7, style));
        assert_eq!(a, b, "{style:?}: same seed must give byte-identical images");
        let c = renders(&city(8, style));
        for (x, y) in a.iter().zip(&c) {
            assert_ne!(x, y, "{style:?}: another seed gave an identical image");
        }
    }
    // And the layouts themselves differ.
    let (p, q) = (city(7, Style::Grid), city(8, Style::Grid));
    assert_ne!(p.plan().vertical[5].base, q.plan().vertical[5].base);
}

fn mean_abs_diff(a: &image::RgbImage, b: &image::RgbImage) -> f64 {
    a.as_raw()
        .iter()
        .zip(b.as_raw())
        .map(|(x, y)| (*x as f64 - *y as f64).abs())
        .sum::<f64>()
        / a.as_raw().len() as f64
}

#[test]
fn places_far_apart_look_different() {
    let c = city(3, Style::Grid);
    let grid = TileGrid::new(*c.area(), 60.0).unwrap();
    let drive = c
        .drive(DriveConfig {
            frames: 40,
            spacing: 45.0,
            ..DriveConfig::default()
        })
        .unwrap();
    let tiles: Vec<_> = drive
        .frames
        .iter()
        .step_by(8)
        .map(|f| {
            c.tile(
                &grid,
                grid.locate(f.truth.position).unwrap().tile,
                64,
                Condition::Sunny,
            )
        })
        .collect();
    for i in 0..tiles.len() {
        for j in i + 1..tiles.len() {
            let d = mean_abs_diff(&tiles[i], &tiles[j]);
            assert!(d > 8.0, "tiles {i} and {j} differ by only {d:.1} levels");
        }
    }
}

#[test]
fn drives_follow_the_roads_with_the_papers_noise() {
    for style in [Style::Grid, Style::Organic] {
        let c = City::new(CityConfig {
            seed: 5,
            style,
            size: 4000.0,
            origin: None,
        })
        .unwrap();
        let cfg = DriveConfig {
            frames: 400,
            spacing: 30.0,
            mount_yaw_deg: 30.0,
            ..DriveConfig::default()
        };
        let drive = c.drive(cfg).unwrap();
        assert_eq!(drive.frames.len(), 400, "{style:?}");
        let (mut rel, mut on_road, mut turns) = (Vec::new(), 0, 0);
        for w in drive.frames.windows(2) {
            let (a, b) = (w[0], w[1]);
            let truth = Enu::new(
                b.truth.position.x - a.truth.position.x,
                b.truth.position.y - a.truth.position.y,
            );
            let len = truth.x.hypot(truth.y);
            // 30 m of road between frames, shorter across a corner.
            assert!(
                len <= 30.0 + 4.0 && len > 15.0,
                "{style:?}: step of {len:.1} m"
            );
            rel.push((
                (b.odometry.x - truth.x) / len,
                (b.odometry.y - truth.y) / len,
            ));
            if (b.truth.heading - a.truth.heading).abs() > 0.6 {
                turns += 1;
            }
            let expect = rewag_geo::heading::wrap_rad(b.truth.heading + 30f64.to_radians());
            assert!((b.camera_heading - expect).abs() < 1e-9);
        }
        for f in &drive.frames {
            let s = c.plan().surface(f.truth.position);
            if matches!(
                s,
                Surface::Asphalt | Surface::LaneWhite | Surface::LaneYellow | Surface::Crosswalk
            ) {
                on_road += 1;
            }
            assert!(c.area().contains(f.truth.position));
        }
        assert!(
            on_road >= 390,
            "{style:?}: only {on_road} of 400 poses on the carriageway"
        );
        assert!(turns >= 5, "{style:?}: a drive should turn ({turns} turns)");
        // Odometry noise: per-axis σ ≈ 2% of the displacement.
        let n = rel.len() as f64;
        let var = rel.iter().map(|(x, y)| x * x + y * y).sum::<f64>() / (2.0 * n);
        assert!(
            (var.sqrt() - 0.02).abs() < 0.003,
            "{style:?}: odometry σ {:.4}",
            var.sqrt()
        );
        // Compass noise ≈ 3.6°.
        let dev: Vec<f64> = drive
            .frames
            .iter()
            .map(|f| rewag_geo::heading::diff_rad(f.compass, f.truth.heading).to_degrees())
            .collect();
        let sd = (dev.iter().map(|d| d * d).sum::<f64>() / dev.len() as f64).sqrt();
        assert!((sd - 3.6).abs() < 0.5, "{style:?}: compass σ {sd:.2}°");
    }
}

/// The third frame of a short drive (a pose on a road, looking along it).
fn third_frame(c: &City) -> rewag_world::Frame {
    c.drive(DriveConfig {
        frames: 3,
        ..DriveConfig::default()
    })
    .unwrap()
    .frames[2]
}

#[test]
fn a_street_view_shows_road_below_and_sky_above() {
    let c = city(7, Style::Grid);
    let f = third_frame(&c);
    let img = c.view(
        &Camera::street(f.truth.position, f.truth.heading, 90.0, 129, 64),
        Condition::Sunny,
    );
    let bottom = img.get_pixel(64, 63).0;
    let top = img.get_pixel(64, 0).0;
    // Looking down the road: dark grey asphalt under a bluish or hazy sky (or a facade, never road).
    assert!(
        bottom[0].abs_diff(bottom[2]) < 25 && bottom[0] < 120,
        "bottom {bottom:?}"
    );
    assert!(top != bottom);
    // Overcast is darker and flatter than sunny.
    let grey = |img: &image::RgbImage| {
        img.as_raw().iter().map(|&v| v as f64).sum::<f64>() / img.as_raw().len() as f64
    };
    let dusk = c.view(
        &Camera::street(f.truth.position, f.truth.heading, 90.0, 129, 64),
        Condition::Dusk,
    );
    assert!(
        grey(&dusk) < grey(&img) - 10.0,
        "dusk {} vs sunny {}",
        grey(&dusk),
        grey(&img)
    );
}

#[test]
fn an_organic_city_has_a_river_with_bridges() {
    let c = City::new(CityConfig {
        seed: 11,
        style: Style::Organic,
        size: 4000.0,
        origin: None,
    })
    .unwrap();
    let plan = c.plan();
    let river = plan.river.as_ref().expect("organic cities have a river");
    let js = plan.river_south.unwrap();
    assert!(plan.horizontal[js].riverside && plan.horizontal[js + 1].riverside);
    let bridges = (0..plan.vertical.len())
        .filter(|&k| plan.vertical_segment(k, js))
        .count();
    assert!(
        bridges >= 3 && bridges < plan.vertical.len() / 2,
        "{bridges} bridges"
    );
    assert_eq!(
        plan.surface(Enu::new(0.0, river.centre.pos(0.0))),
        Surface::Water
    );
}

#[test]
fn the_sun_moved_relights_the_view_and_in_its_place_changes_nothing() {
    let c = city(7, Style::Grid);
    let f = third_frame(&c);
    let cam = Camera::street(f.truth.position, f.truth.heading, 90.0, 128, 64);
    let sunny = c.view(&cam, Condition::Sunny);
    let light = Condition::Sunny.lighting();
    // The sunny sun is at azimuth 150°, elevation 55°.
    let same = light.with_sun(150.0, 55.0);
    for (a, b) in same.sun.iter().zip(light.sun) {
        assert!((a - b).abs() < 1e-12, "{:?} vs {:?}", same.sun, light.sun);
    }
    assert_eq!(c.view_lit(&cam, &same).as_raw(), sunny.as_raw());
    // From the opposite side of the sky other walls are lit.
    let moved = c.view_lit(&cam, &light.with_sun(330.0, 40.0));
    let d = mean_abs_diff(&moved, &sunny);
    assert!(
        d > 10.0,
        "moving the sun changed the view by only {d:.2} levels"
    );
}

/// A turned tile is the north-up one turned: turn 0 is the plain render,
/// a quarter turn its pixels rotated (no resampling at right angles), an
/// eighth turn neither (the view really turns).
#[test]
fn turned_tiles_are_the_north_up_tile_turned() {
    let c = city(7, Style::Grid);
    let centre = Enu::new(40.0, -25.0);
    let plain = c.square(centre, 60.0, 48, Condition::Sunny);
    let quarter = std::f64::consts::FRAC_PI_2;
    let turns = c.squares_turned(
        centre,
        60.0,
        48,
        &[0.0, quarter, quarter / 2.0],
        Condition::Sunny,
    );
    assert_eq!(turns[0], plain, "turn 0 is the north-up tile");
    // East faces up: the top row of the turned tile is the plain tile's
    // right column, read from north (its left) to south.
    let east_up = &turns[1];
    for r in 0..48 {
        for col in 0..48 {
            assert_eq!(
                east_up.get_pixel(col, r),
                plain.get_pixel(47 - r, col),
                "pixel ({col}, {r})"
            );
        }
    }
    let d = mean_abs_diff(&turns[2], &plain);
    assert!(d > 5.0, "an eighth turn barely changed the tile ({d:.2})");
}
