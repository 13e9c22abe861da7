//! Exports in the real formats. Until the dataset loaders exist, the VIGOR
//! labels are checked from the file names alone: every delta must put the
//! panorama at its true position within 1 px.

use rewag_geo::mercator::metres_per_pixel;
use rewag_geo::LatLon;
use rewag_world::export::{self, SequenceOptions, VigorOptions, SEQUENCE_HEADER};
use rewag_world::{City, CityConfig, Condition, DriveConfig, Style};

fn latlon_of(name: &str) -> LatLon {
    // "<id>,<lat>,<lon>,.jpg" or "satellite_<lat>_<lon>.png"
    let (lat, lon) = if let Some(rest) = name.strip_prefix("satellite_") {
        let rest = rest.strip_suffix(".png").unwrap();
        let (a, b) = rest.split_once('_').unwrap();
        (a, b)
    } else {
        let parts: Vec<&str> = name.split(',').collect();
        assert_eq!(parts.len(), 4, "{name}");
        assert_eq!(parts[3], ".jpg");
        (parts[1], parts[2])
    };
    LatLon::new(lat.parse().unwrap(), lon.parse().unwrap()).unwrap()
}

#[test]
fn vigor_labels_put_every_panorama_at_its_true_position() {
    let city = City::new(CityConfig {
        seed: 4,
        style: Style::Organic,
        size: 1500.0,
        origin: None,
    })
    .unwrap();
    let drive = city
        .drive(DriveConfig {
            frames: 12,
            spacing: 25.0,
            ..DriveConfig::default()
        })
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let opts = VigorOptions {
        city_name: "Synth4".into(),
        panorama_size: (128, 64),
        tile_px: 640,
        condition: Condition::Sunny,
        test_every: 4,
    };
    let summary = export::vigor(&city, &drive, dir.path(), &opts).unwrap();
    assert_eq!(summary.panoramas, 12);
    let mpp = metres_per_pixel(city.frame().origin().lat, 20, 1).unwrap();
    let side = 640.0 * mpp;

    let splits = dir.path().join("splits/Synth4");
    let labels = std::fs::read_to_string(splits.join("pano_label_balanced.txt")).unwrap();
    assert!(!labels.contains('\r'));
    let sat_list = std::fs::read_to_string(splits.join("satellite_list.txt")).unwrap();
    assert!(!sat_list.contains('\r') && sat_list.lines().count() == summary.tiles);
    let corrected = std::fs::read_to_string(
        dir.path()
            .join("splits__corrected/Synth4/same_area_balanced_train__corrected.txt"),
    )
    .unwrap();
    assert!(
        corrected.ends_with("\r\n")
            && corrected.matches("\r\n").count() == corrected.lines().count()
    );
    let train = std::fs::read_to_string(splits.join("same_area_balanced_train.txt")).unwrap();
    let test = std::fs::read_to_string(splits.join("same_area_balanced_test.txt")).unwrap();
    assert_eq!(train.lines().count() + test.lines().count(), 12);

    let frame = city.frame();
    for (line, f) in labels.lines().zip(&drive.frames) {
        let tokens: Vec<&str> = line.split(' ').collect();
        assert_eq!(tokens.len(), 13, "{line}");
        assert!(
            tokens[0].contains('-') && tokens[0].contains('_'),
            "ids carry '-' and '_': {}",
            tokens[0]
        );
        let pano = frame.to_enu(latlon_of(tokens[0]));
        assert!(
            pano.distance(f.truth.position) < 0.01,
            "name encodes the pose to 1 cm"
        );
        assert!(dir.path().join("Synth4/panorama").join(tokens[0]).exists());
        for (k, t) in tokens[1..].chunks(3).enumerate() {
            assert!(
                dir.path().join("Synth4/satellite").join(t[0]).exists(),
                "{}",
                t[0]
            );
            let centre = frame.to_enu(latlon_of(t[0]));
            let (d_row, d_col): (f64, f64) = (t[1].parse().unwrap(), t[2].parse().unwrap());
            // The panorama sits at row 320 + dRow, column 320 − dCol.
            let (row, col) = (320.0 + d_row, 320.0 - d_col);
            let true_row = 320.0 - (pano.y - centre.y) / mpp;
            let true_col = 320.0 + (pano.x - centre.x) / mpp;
            assert!(
                (row - true_row).abs() < 1.0 && (col - true_col).abs() < 1.0,
                "{line}"
            );
            assert!(
                (0.0..640.0).contains(&row) && (0.0..640.0).contains(&col),
                "tile {k} must contain the panorama"
            );
            if k == 0 {
                // Positive: the panorama is within the central quarter.
                assert!(
                    (pano.x - centre.x).abs() <= side / 4.0 + 1e-6
                        && (pano.y - centre.y).abs() <= side / 4.0 + 1e-6
                );
            }
        }
    }
    // Images decode with a real decoder at the right sizes.
    let first = labels
        .lines()
        .next()
        .unwrap()
        .split(' ')
        .collect::<Vec<_>>();
    let pano = image::open(dir.path().join("Synth4/panorama").join(first[0])).unwrap();
    assert_eq!((pano.width(), pano.height()), (128, 64));
    let tile = image::open(dir.path().join("Synth4/satellite").join(first[1])).unwrap();
    assert_eq!((tile.width(), tile.height()), (640, 640));
}

#[test]
fn a_sequence_export_has_one_row_and_image_per_frame() {
    let city = City::new(CityConfig {
        seed: 9,
        style: Style::Grid,
        size: 1500.0,
        origin: None,
    })
    .unwrap();
    let drive = city
        .drive(DriveConfig {
            frames: 6,
            mount_yaw_deg: 30.0,
            ..DriveConfig::default()
        })
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let n = export::sequence(
        &city,
        &drive,
        dir.path(),
        &SequenceOptions {
            size: (64, 32),
            ..SequenceOptions::default()
        },
    )
    .unwrap();
    assert_eq!(n, 6);
    let csv = std::fs::read_to_string(dir.path().join("sequence.csv")).unwrap();
    let mut lines = csv.lines();
    assert_eq!(lines.next(), Some(SEQUENCE_HEADER));
    for (row, f) in lines.zip(&drive.frames) {
        let v: Vec<&str> = row.split(',').collect();
        assert_eq!(v.len(), 7);
        let img = image::open(dir.path().join(v[1])).unwrap();
        assert_eq!(img.width(), 64);
        let p = city
            .frame()
            .to_enu(LatLon::new(v[2].parse().unwrap(), v[3].parse().unwrap()).unwrap());
        assert!(p.distance(f.truth.position) < 0.01);
        let heading: f64 = v[4].parse().unwrap();
        let want = (f.compass.to_degrees() + 30.0).rem_euclid(360.0);
        assert!(rewag_geo::heading::diff_deg(heading, want).abs() < 0.01);
    }
}
