//! Fixtures in each real format, written by the synthetic world's
//! exporters, read back by the loaders: every label, pose and row returns
//! to its true position.

use rewag_data::sources::{SatelliteSource, VigorTiles, XyzTiles};
use rewag_data::vigor::{Part, Protocol, Vigor};
use rewag_data::{kitti, sequence};
use rewag_geo::mercator::{metres_per_pixel, XyzTile};
use rewag_geo::{Enu, Odometry, TileGrid};
use rewag_world::export::{self, save_png, SequenceOptions, VigorOptions};
use rewag_world::{City, CityConfig, Condition, DriveConfig, OverheadView, Style};

fn city() -> City {
    City::new(CityConfig {
        seed: 12,
        style: Style::Grid,
        size: 1500.0,
        origin: None,
    })
    .unwrap()
}

#[test]
fn vigor_export_round_trips_every_label_within_a_pixel() {
    let c = city();
    let drive = c
        .drive(DriveConfig {
            frames: 15,
            spacing: 20.0,
            ..DriveConfig::default()
        })
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let opts = VigorOptions {
        city_name: "Synth12".into(),
        panorama_size: (64, 32),
        test_every: 3,
        ..VigorOptions::default()
    };
    export::vigor(&c, &drive, dir.path(), &opts).unwrap();
    let mpp = metres_per_pixel(c.frame().origin().lat, 20, 1).unwrap();
    for corrected in [false, true] {
        let v = Vigor::new(dir.path(), corrected);
        let train = v
            .samples(Protocol::SameArea, Part::Train, &["Synth12"])
            .unwrap();
        let test = v
            .samples(Protocol::SameArea, Part::Test, &["Synth12"])
            .unwrap();
        assert_eq!(train.len() + test.len(), 15);
        for s in train.iter().chain(&test) {
            let truth = drive
                .frames
                .iter()
                .find(|f| s.id.ends_with(&format!("{:06}", f.index)))
                .unwrap()
                .truth
                .position;
            assert!(c.frame().to_enu(s.position).distance(truth) < 0.01);
            assert!(v.panorama_path(s).exists());
            for l in std::iter::once(&s.positive).chain(&s.semi_positives) {
                // Tile centre + offset = panorama, to within one pixel.
                let centre = c.frame().to_enu(l.centre);
                let p = Enu::new(centre.x + l.offset.x, centre.y + l.offset.y);
                assert!(
                    p.distance(truth) < mpp,
                    "{}: {:.3} m off",
                    l.tile,
                    p.distance(truth)
                );
                assert!(v.satellite_path("Synth12", &l.tile).exists());
            }
        }
    }
    assert_eq!(
        Vigor::new(dir.path(), false)
            .satellite_list("Synth12")
            .unwrap()
            .len(),
        std::fs::read_dir(dir.path().join("Synth12/satellite"))
            .unwrap()
            .count()
    );
}

#[test]
fn sequence_export_round_trips_every_row_in_both_odometry_forms() {
    let c = city();
    let drive = c
        .drive(DriveConfig {
            frames: 12,
            turn_probability: 0.8,
            ..DriveConfig::default()
        })
        .unwrap();
    let turns = drive
        .frames
        .iter()
        .filter(|f| f.vehicle_odometry.yaw.abs() > 1.0)
        .count();
    assert!(turns > 0, "the drive should turn at least once");
    for vehicle in [false, true] {
        let dir = tempfile::tempdir().unwrap();
        export::sequence(
            &c,
            &drive,
            dir.path(),
            &SequenceOptions {
                size: (32, 16),
                condition: Condition::Overcast,
                vehicle_odometry: vehicle,
                ..SequenceOptions::default()
            },
        )
        .unwrap();
        let rows = sequence::read(&dir.path().join("sequence.csv")).unwrap();
        assert_eq!(rows.len(), 12);
        for (r, f) in rows.iter().zip(&drive.frames) {
            assert!(c.frame().to_enu(r.position).distance(f.truth.position) < 0.01);
            assert!(r.image.exists());
            match (vehicle, r.odometry.unwrap()) {
                (false, Odometry::Enu(o)) => {
                    assert!((o.x - f.odometry.x).abs() < 1e-3 && (o.y - f.odometry.y).abs() < 1e-3)
                }
                (true, Odometry::Vehicle(m)) => {
                    let v = f.vehicle_odometry;
                    assert!((m.forward - v.forward).abs() < 1e-3, "{m:?} {v:?}");
                    assert!((m.left - v.left).abs() < 1e-3, "{m:?} {v:?}");
                    assert!((m.yaw - v.yaw).abs() < 1e-5, "{m:?} {v:?}");
                }
                (_, o) => panic!("{o:?} read back from a vehicle={vehicle} export"),
            }
        }
        // Vehicle odometry, chained from the first pose along the true
        // headings, rebuilds the (noisy) ENU odometry's path.
        for w in drive.frames.windows(2) {
            let d = w[1].vehicle_odometry.displacement(w[0].truth.heading);
            assert!(d.distance(w[1].odometry) < 1e-9);
        }
    }
}

/// Writes a drive in KITTI raw's oxts layout (as the loader reads it).
fn write_kitti(c: &City, drive: &rewag_world::Drive, root: &std::path::Path) {
    let oxts = root.join("oxts/data");
    std::fs::create_dir_all(&oxts).unwrap();
    let mut ts = String::new();
    for f in &drive.frames {
        let ll = c.frame().to_latlon(f.truth.position);
        let yaw = std::f64::consts::FRAC_PI_2 - f.truth.heading; // azimuth → 0 = east, counter-clockwise
        let mut v = vec![
            format!("{:.12}", ll.lat),
            format!("{:.12}", ll.lon),
            "180.0".into(),
            "0".into(),
            "0".into(),
            format!("{yaw:.12}"),
        ];
        // The drive's speed forward (vf); no sideways motion or yaw rate.
        v.extend((6..30).map(|k| match k {
            8 => format!("{:.3}", drive.config.speed),
            25.. => "4".to_string(),
            _ => "0.0".to_string(),
        }));
        std::fs::write(oxts.join(format!("{:010}.txt", f.index)), v.join(" ")).unwrap();
        let s = f.time;
        ts.push_str(&format!(
            "2011-09-30 12:{:02}:{:012.9}\n",
            (s / 60.0) as u32,
            s % 60.0
        ));
    }
    std::fs::write(root.join("oxts/timestamps.txt"), ts).unwrap();
}

#[test]
fn kitti_oxts_round_trip_every_pose_within_a_centimetre() {
    let c = city();
    let drive = c
        .drive(DriveConfig {
            frames: 20,
            ..DriveConfig::default()
        })
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let root = dir.path().join("2011_09_30_drive_0028_sync");
    write_kitti(&c, &drive, &root);
    let k = kitti::read_drive(&root).unwrap();
    assert_eq!(k.frames.len(), 20);
    let first = drive.frames[0].truth.position;
    for (kf, f) in k.frames.iter().zip(&drive.frames) {
        // The loader's frame is centred on the first pose.
        let truth = k.frame.to_enu(c.frame().to_latlon(f.truth.position));
        assert!(kf.position.distance(truth) < 0.01);
        assert!(rewag_geo::heading::diff_rad(kf.heading, f.truth.heading).abs() < 1e-9);
        assert!((kf.time - (12.0 * 3600.0 + f.time)).abs() < 1e-6);
    }
    // Vehicle odometry from the velocities: on the straights, the spacing
    // straight ahead.
    let straights: Vec<_> = k
        .frames
        .windows(2)
        .filter(|w| rewag_geo::heading::diff_rad(w[0].heading, w[1].heading).abs() < 1e-9)
        .map(|w| w[1].vehicle_odometry)
        .collect();
    assert!(straights.len() > 10);
    for m in straights {
        assert!((m.forward - drive.config.spacing).abs() < 1e-3, "{m:?}");
        assert!(m.left.abs() < 1e-9 && m.yaw.abs() < 1e-9, "{m:?}");
    }
    assert!(k.frames[0].position.distance(Enu::new(0.0, 0.0)) < 1e-6 && first.x.is_finite());
    // A missing timestamp line is a clear error naming the file.
    let ts = root.join("oxts/timestamps.txt");
    let text = std::fs::read_to_string(&ts).unwrap();
    std::fs::write(&ts, text.lines().skip(1).collect::<Vec<_>>().join("\n")).unwrap();
    let e = kitti::read_drive(&root).unwrap_err().to_string();
    assert!(
        e.contains("timestamps.txt") && e.contains("19 timestamps for 20"),
        "{e}"
    );
}

#[test]
fn satellite_sources_reproduce_the_rendered_city() {
    let c = city();
    let grid = TileGrid::new(*c.area(), 60.0).unwrap();
    let tile = grid.locate(Enu::new(100.0, -80.0)).unwrap().tile;
    let truth = c.tile(&grid, tile, 64, Condition::Sunny);
    let diff = |img: &image::RgbImage| {
        img.as_raw()
            .iter()
            .zip(truth.as_raw())
            .map(|(a, b)| f64::from(a.abs_diff(*b)))
            .sum::<f64>()
            / truth.as_raw().len() as f64
    };

    // An XYZ folder at zoom 19 covering the tile, rendered from the city.
    let dir = tempfile::tempdir().unwrap();
    let z = 19;
    let centre = grid.centre_latlon(tile);
    let t0 = XyzTile::containing(centre, z).unwrap();
    for dx in -1i64..=1 {
        for dy in -1i64..=1 {
            let t = XyzTile {
                z,
                x: (t0.x as i64 + dx) as u32,
                y: (t0.y as i64 + dy) as u32,
            };
            let (nw, se) = t.corners().unwrap();
            let mid = rewag_geo::LatLon {
                lat: (nw.lat + se.lat) / 2.0,
                lon: (nw.lon + se.lon) / 2.0,
            };
            let mpp = metres_per_pixel(mid.lat, z, 1).unwrap();
            let view = OverheadView {
                centre: c.frame().to_enu(mid),
                metres_per_pixel: mpp,
                width: 256,
                height: 256,
            };
            save_png(
                &dir.path().join(t.path()),
                &c.overhead(&view, Condition::Sunny),
            )
            .unwrap();
        }
    }
    let mut xyz = XyzTiles::open(dir.path(), z).unwrap();
    let got = xyz.tile(&grid, tile, 64).unwrap();
    assert!(
        diff(&got) < 12.0,
        "XYZ mosaic differs from the rendered tile by {:.1} levels",
        diff(&got)
    );
    assert!(xyz.describe().contains("zoom 19"));
    // A tile beyond the folder: a clear error naming the missing file.
    let far = grid.locate(Enu::new(-600.0, 600.0)).unwrap().tile;
    assert!(xyz
        .tile(&grid, far, 8)
        .unwrap_err()
        .to_string()
        .contains("missing XYZ tile"));

    // A VIGOR satellite folder from the exporter.
    let drive = c
        .drive(DriveConfig {
            frames: 30,
            spacing: 20.0,
            start: Some(grid.centre(tile)),
            ..DriveConfig::default()
        })
        .unwrap();
    let vd = tempfile::tempdir().unwrap();
    export::vigor(
        &c,
        &drive,
        vd.path(),
        &VigorOptions {
            city_name: "S".into(),
            panorama_size: (16, 8),
            ..VigorOptions::default()
        },
    )
    .unwrap();
    let mut vt = VigorTiles::open(&vd.path().join("S/satellite")).unwrap();
    let start_tile = grid.locate(drive.frames[0].truth.position).unwrap().tile;
    let truth = c.tile(&grid, start_tile, 64, Condition::Sunny);
    let got = vt.tile(&grid, start_tile, 64).unwrap();
    let d = got
        .as_raw()
        .iter()
        .zip(truth.as_raw())
        .map(|(a, b)| f64::from(a.abs_diff(*b)))
        .sum::<f64>()
        / truth.as_raw().len() as f64;
    assert!(d < 12.0, "VIGOR mosaic differs by {d:.1} levels");
}

#[test]
fn hand_written_vigor_edge_cases() {
    let root = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/vigor_edge");
    let lf = Vigor::new(root, false)
        .samples(Protocol::SameArea, Part::Train, &["Edge"])
        .unwrap();
    let crlf = Vigor::new(root, true)
        .samples(Protocol::SameArea, Part::Train, &["Edge"])
        .unwrap();
    assert_eq!(lf, crlf, "CRLF and LF files give the same samples");
    assert_eq!(lf.len(), 2);
    assert_eq!(lf[0].id, "a-b_c--9_");
    assert_eq!(lf[1].id, "_x-Y_-");
    assert!(lf[0].position.lat < 0.0 && lf[0].position.lon < 0.0);
    assert_eq!(lf[0].semi_positives[2].delta, (-7.5, 17.25));
    let tiles = Vigor::new(root, false).satellite_list("Edge").unwrap();
    assert_eq!(tiles.len(), 4);
    assert!(tiles[0].1.lon < -151.0);
    // Malformed line: file, line and field named.
    let e = Vigor::new(root, false)
        .samples(Protocol::SameArea, Part::Test, &["Edge"])
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("same_area_balanced_test.txt:2")
            && e.contains("tile 2 dCol")
            && e.contains("19.25e"),
        "{e}"
    );
    // Missing file: named.
    let e = Vigor::new(root, false)
        .labels("Edge", "pano_label_balanced")
        .unwrap_err()
        .to_string();
    assert!(e.contains("pano_label_balanced.txt"), "{e}");
    let e = Vigor::new(root, false)
        .labels("Nowhere", "pano_label_balanced")
        .unwrap_err()
        .to_string();
    assert!(e.contains("Nowhere"), "{e}");
}

#[test]
fn kitti_intrinsics_and_fov_crop() {
    let dir = tempfile::tempdir().unwrap();
    let calib = dir.path().join("calib_cam_to_cam.txt");
    std::fs::write(&calib, "calib_time: 09-Jan-2012 14:00:15\nP_rect_02: 7.070912e+02 0.000000e+00 6.018873e+02 4.688783e+01 0.000000e+00 7.070912e+02 1.831104e+02 1.178601e-01 0.000000e+00 0.000000e+00 1.000000e+00 6.203223e-03\n").unwrap();
    let (fx, cx) = kitti::read_intrinsics(&calib, 2).unwrap();
    assert!((fx - 707.0912).abs() < 1e-9 && (cx - 601.8873).abs() < 1e-9);
    assert!(kitti::read_intrinsics(&calib, 3)
        .unwrap_err()
        .to_string()
        .contains("P_rect_03"));
    // A 1242-px image whose column x holds x / 5: a 72° crop spans cx ± fx·tan 36°.
    let mut img = image::RgbImage::new(1242, 10);
    for (x, _, p) in img.enumerate_pixels_mut() {
        p.0 = [(x / 5) as u8; 3];
    }
    let crop = rewag_data::crop::pinhole(&img, fx, cx, 72.0, 100, 5);
    let half = fx * 36f64.to_radians().tan();
    let left = f64::from(crop.get_pixel(0, 2).0[0]) * 5.0;
    let right = f64::from(crop.get_pixel(99, 2).0[0]) * 5.0;
    assert!(
        (left - (cx - half)).abs() < 12.0 && (right - (cx + half)).abs() < 12.0,
        "{left} {right}"
    );
}
