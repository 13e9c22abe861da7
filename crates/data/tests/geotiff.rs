//! The real GeoTIFFs in ../shared/data/geotiff, read as GDAL reads them
//! (reference: tools/fixtures/geotiff.py, GDAL 3.10.3 through rasterio).

use rewag_data::geotiff::GeoTiff;
use rewag_data::projection::Crs;
use serde_json::Value;
use std::path::PathBuf;

fn shared(name: &str) -> PathBuf {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/data/geotiff")
        .join(name);
    assert!(
        p.exists(),
        "missing shared data {} (the shared/ folder must sit beside the workspace)",
        p.display()
    );
    p
}

fn gdal() -> Value {
    let p = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/geotiff_gdal.json"
    );
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

#[test]
fn georeferencing_matches_gdal() {
    let g = gdal();
    for (name, f) in g["files"].as_object().unwrap() {
        let t = GeoTiff::open(&shared(name)).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!(
            (t.width as u64, t.height as u64),
            (f["width"].as_u64().unwrap(), f["height"].as_u64().unwrap()),
            "{name}"
        );
        assert_eq!(
            u64::from(t.crs.epsg()),
            f["epsg"].as_u64().unwrap(),
            "{name}"
        );
        let ((x0, y0), (x1, y1)) = t.corners();
        let want = |k: &str, i: usize| f[k][i].as_f64().unwrap();
        for (got, exp) in [
            (x0, want("upper_left", 0)),
            (y0, want("upper_left", 1)),
            (x1, want("lower_right", 0)),
            (y1, want("lower_right", 1)),
        ] {
            assert!(
                (got - exp).abs() <= 0.01,
                "{name}: corner {got} vs GDAL {exp}"
            );
        }
    }
    // cogeo.tif's corners in degrees, as GDAL prints them (README).
    let t = GeoTiff::open(&shared("cogeo.tif")).unwrap();
    assert_eq!(t.crs, Crs::WebMercator);
    let ((x0, y0), _) = t.corners();
    let ul = t.crs.inverse(x0, y0);
    let dms = |d: f64, m: f64, s: f64| d + m / 60.0 + s / 3600.0;
    assert!(
        (ul.lon - dms(128.0, 39.0, 19.42)).abs() < 1e-5
            && (ul.lat - dms(37.0, 40.0, 14.80)).abs() < 1e-5,
        "{ul:?}"
    );
}

#[test]
fn cogeo_pixels_match_gdals_decode() {
    let t = GeoTiff::open(&shared("cogeo.tif")).unwrap();
    let reference = image::open(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/cogeo_gdal.png"
    ))
    .unwrap()
    .to_rgb8();
    assert_eq!(
        (reference.width() as usize, reference.height() as usize),
        (t.width, t.height)
    );
    let mut worst = 0u8;
    let (mut off, mut within) = (0usize, 0usize);
    for (x, y, p) in reference.enumerate_pixels() {
        let ours = t.rgb(x as usize, y as usize);
        for (o, g) in ours.iter().zip(p.0) {
            let d = o.abs_diff(g);
            worst = worst.max(d);
            off += usize::from(d > 0);
            within += usize::from(d <= 2);
        }
    }
    let total = t.width * t.height * 3;
    eprintln!("cogeo.tif: max |ours − GDAL| = {worst} levels, {off} of {total} samples differ, {within} within ±2");
    // GDAL decodes with IJG libjpeg 9 (DCT-scaled chroma upsampling);
    // `rewag_data::jpeg` does the same in floating point.
    assert_eq!(
        within,
        total,
        "{} samples beyond ±2 of GDAL",
        total - within
    );
}

#[test]
fn a_damaged_tiff_is_a_clear_error() {
    let err = GeoTiff::open(&shared("corrupt.tif"))
        .expect_err("corrupt.tif must not decode")
        .to_string();
    assert!(err.contains("corrupt.tif"), "{err}");
    // Not a TIFF at all.
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("x.tif");
    std::fs::write(&p, b"II*\0garbage").unwrap();
    assert!(GeoTiff::open(&p).is_err());
}

/// How much of a grid the raster covers (#22): a grid inside it is covered
/// tile by tile, one around its corner partly, one far away not at all.
#[test]
fn coverage_counts_the_tiles_inside_the_raster() {
    use rewag_data::sources::{coverage, GeoTiffSource};
    use rewag_geo::{Enu, LocalFrame, SearchArea, TileGrid};
    let tiff = GeoTiff::open(&shared("cogeo.tif")).unwrap();
    let ((x0, y0), (x1, y1)) = tiff.corners();
    let centre = tiff.crs.inverse((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let corner = tiff.crs.inverse(x0, y0);
    let source = GeoTiffSource { tiff };
    let grid = |origin: rewag_geo::LatLon| {
        let frame = LocalFrame::new(origin);
        let area = SearchArea::in_frame(frame, Enu::new(-150.0, -150.0), 300.0, 300.0).unwrap();
        TileGrid::new(area, 60.0).unwrap()
    };
    let inside = coverage(&source, &grid(centre));
    assert_eq!(
        (inside.full, inside.partial, inside.none),
        (25, 0, 0),
        "{inside:?}"
    );
    // Around the top-left corner, the raster holds the south-east quarter.
    let at_corner = coverage(&source, &grid(corner));
    assert_eq!(at_corner.full + at_corner.partial + at_corner.none, 25);
    assert!(at_corner.full >= 4 && at_corner.none >= 9, "{at_corner:?}");
    assert!(at_corner.partial > 0, "{at_corner:?}");
    let far = coverage(
        &source,
        &grid(rewag_geo::LatLon {
            lat: 10.0,
            lon: 10.0,
        }),
    );
    assert_eq!((far.full, far.partial, far.none), (0, 0, 25), "{far:?}");
}

/// Turned tiles of a real raster: turn 0 is the north-up tile, a quarter
/// turn its pixels rotated (east at the top), as the synthetic city's.
#[test]
fn turned_tiles_of_a_geotiff_are_its_tile_turned() {
    use rewag_data::sources::{GeoTiffSource, SatelliteSource};
    use rewag_geo::{Enu, LocalFrame, SearchArea, TileGrid};
    let tiff = GeoTiff::open(&shared("cogeo.tif")).unwrap();
    let ((x0, y0), (x1, y1)) = tiff.corners();
    let centre = tiff.crs.inverse((x0 + x1) / 2.0, (y0 + y1) / 2.0);
    let mut source = GeoTiffSource { tiff };
    let frame = LocalFrame::new(centre);
    let area = SearchArea::in_frame(frame, Enu::new(-90.0, -90.0), 180.0, 180.0).unwrap();
    let grid = TileGrid::new(area, 60.0).unwrap();
    let tile = grid.tile(4).unwrap();
    let plain = source.tile(&grid, tile, 32).unwrap();
    let quarter = std::f64::consts::FRAC_PI_2;
    let turns = source
        .turned_tiles(&grid, tile, 32, &[0.0, quarter])
        .unwrap();
    let close = |a: &image::Rgb<u8>, b: &image::Rgb<u8>| {
        a.0.iter().zip(b.0).all(|(x, y)| x.abs_diff(y) <= 2)
    };
    // The plain tile samples a bilinear quad between its corners, the
    // turned one each pixel's own point: equal to rounding.
    let agree = |img: &image::RgbImage, map: &dyn Fn(u32, u32) -> (u32, u32)| {
        let mut n = 0;
        for r in 0..32 {
            for c in 0..32 {
                let (pc, pr) = map(c, r);
                n += usize::from(close(img.get_pixel(c, r), plain.get_pixel(pc, pr)));
            }
        }
        n
    };
    assert!(
        agree(&turns[0], &|c, r| (c, r)) > 1000,
        "turn 0 is the tile"
    );
    assert!(
        agree(&turns[1], &|c, r| (31 - r, c)) > 1000,
        "east faces up"
    );
    assert!(
        agree(&turns[1], &|c, r| (c, r)) < 900,
        "a quarter turn changed it"
    );
}
