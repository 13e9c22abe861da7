//! Our geodesy against PROJ's, from vectors computed once by
//! `tools/fixtures/geodesy.py` (72 points, −70° … 70° latitude, ≤ 20 km).

use rewag_geo::mercator::{metres_per_pixel, to_world_pixel};
use rewag_geo::{LatLon, LocalFrame};
use serde_json::Value;

fn points() -> Vec<Value> {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/geodesy.json");
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let v: Value = serde_json::from_str(&text).expect("fixture is JSON");
    v["points"].as_array().expect("points").clone()
}

fn pair(v: &Value) -> (f64, f64) {
    (v[0].as_f64().unwrap(), v[1].as_f64().unwrap())
}

#[test]
fn enu_matches_proj_to_a_millimetre_and_round_trips() {
    let pts = points();
    assert!(pts.len() >= 20);
    let (mut lo, mut hi) = (90.0f64, -90.0f64);
    for p in &pts {
        let (lat0, lon0) = pair(&p["origin"]);
        let (lat, lon) = pair(&p["point"]);
        lo = lo.min(lat0);
        hi = hi.max(lat0);
        let frame = LocalFrame::new(LatLon::new(lat0, lon0).unwrap());
        let q = LatLon::new(lat, lon).unwrap();
        let [e, n, u] = frame.to_enu3(q, 0.0);
        let want = &p["enu"];
        let err = [e, n, u]
            .iter()
            .enumerate()
            .map(|(k, v)| (v - want[k].as_f64().unwrap()).abs())
            .fold(0.0, f64::max);
        assert!(
            err <= 1e-3,
            "ENU off by {err} m at {lat0},{lon0} → {lat},{lon}"
        );

        // Round trip through the horizontal plane, measured on the ground.
        let back = frame.to_latlon(frame.to_enu(q));
        let d = frame.to_enu(back).distance(frame.to_enu(q));
        let dlat_m = (back.lat - lat).abs() * 111_000.0;
        let dlon_m = (back.lon - lon).abs() * 111_000.0 * lat.to_radians().cos();
        assert!(
            d <= 1e-3 && dlat_m <= 1e-3 && dlon_m <= 1e-3,
            "round trip {back:?} vs {q:?}"
        );
    }
    assert!(lo <= -69.9 && hi >= 69.9, "fixture spans {lo}..{hi}");
}

#[test]
fn web_mercator_matches_proj() {
    for p in points() {
        let (lat, lon) = pair(&p["point"]);
        let zoom = p["zoom"].as_u64().unwrap() as u32;
        let px = to_world_pixel(LatLon::new(lat, lon).unwrap(), zoom).unwrap();
        let (wx, wy) = pair(&p["world_pixel"]);
        // 1e-6 px at zoom 22 is 0.04 mm.
        assert!(
            (px.x - wx).abs() < 1e-6 && (px.y - wy).abs() < 1e-6,
            "{lat},{lon} z{zoom}"
        );
        let mpp = metres_per_pixel(lat, zoom, 1).unwrap();
        let want = p["metres_per_pixel"].as_f64().unwrap();
        assert!(((mpp - want) / want).abs() <= 1e-6, "{mpp} vs {want}");
    }
}

#[test]
fn vigor_resolutions_are_zoom_20() {
    // VIGOR's published per-city metres per pixel (DESIGN.md §2) and the
    // latitude of each city's data, rounded to 0.01°.
    for (city, lat, published) in [
        ("Chicago", 41.82, 0.111262),
        ("NewYork", 40.66, 0.113248),
        ("SanFrancisco", 37.69, 0.118141),
        ("Seattle", 47.52, 0.100817),
    ] {
        let mpp = metres_per_pixel(lat, 20, 1).unwrap();
        let four = |v: f64| format!("{:.4e}", v);
        assert_eq!(four(mpp), four(published), "{city}: {mpp} vs {published}");
        // And VIGOR's 640-px tiles are not scale-2 images.
        assert_ne!(four(metres_per_pixel(lat, 20, 2).unwrap()), four(published));
    }
}
