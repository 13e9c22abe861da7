//! A 15 km × 15 km city renders any tile or view with bounded memory: the
//! city keeps only its street lines, and renders generate what they need.
//! (Alone in its own test binary so that the peak RSS is its own.)

use rewag_geo::{Enu, TileGrid};
use rewag_world::{Camera, City, CityConfig, Condition, Style};

fn peak_rss_mb() -> f64 {
    let status = std::fs::read_to_string("/proc/self/status").expect("/proc/self/status (Linux)");
    let kb: f64 = status
        .lines()
        .find(|l| l.starts_with("VmHWM:"))
        .and_then(|l| l.split_whitespace().nth(1))
        .and_then(|v| v.parse().ok())
        .expect("VmHWM");
    kb / 1024.0
}

#[test]
fn a_fifteen_km_city_renders_in_under_500_mb() {
    for style in [Style::Grid, Style::Organic] {
        let c = City::new(CityConfig {
            seed: 21,
            style,
            size: 15_000.0,
            origin: None,
        })
        .unwrap();
        let grid = TileGrid::new(*c.area(), 60.0).unwrap();
        assert!(grid.len() >= 62_000);
        for (i, tile) in [0, grid.len() / 3, grid.len() / 2, grid.len() - 1]
            .into_iter()
            .enumerate()
        {
            let t = grid.tile(tile).unwrap();
            let img = c.tile(&grid, t, 256, Condition::Sunny);
            assert_eq!(img.width(), 256);
            let p = grid.centre(t);
            let view = c.view(
                &Camera::street(p, i as f64, 90.0, 320, 160),
                Condition::Sunny,
            );
            assert_eq!(view.height(), 160);
        }
        let pano = c.panorama(Enu::new(3000.0, -2000.0), 1024, 512, Condition::Sunny);
        assert_eq!(pano.width(), 1024);
    }
    let peak = peak_rss_mb();
    eprintln!("peak RSS {peak:.0} MB");
    assert!(peak < 500.0, "peak RSS {peak:.0} MB");
}
