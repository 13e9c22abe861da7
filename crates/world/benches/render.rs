//! Render timings: a 60 m tile at 128×128 px and a 90° street view at
//! 128×64 px (targets on 2 cores: ≤ 2 ms and ≤ 5 ms), over poses along a
//! drive in a 4 km grid city. `reference/fill` writes the same number of
//! pixels with a constant colour: the floor the renderers are compared to.

use criterion::{criterion_group, criterion_main, Criterion};
use rewag_geo::TileGrid;
use rewag_world::{
    Camera, City, CityConfig, Condition, DriveConfig, GroundRenderer, OverheadRenderer,
    OverheadView, Style,
};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("render");
    for style in [Style::Grid, Style::Organic] {
        let city = City::new(CityConfig {
            seed: 7,
            style,
            size: 4000.0,
            origin: None,
        })
        .unwrap();
        let grid = TileGrid::new(*city.area(), 60.0).unwrap();
        let drive = city
            .drive(DriveConfig {
                frames: 40,
                ..DriveConfig::default()
            })
            .unwrap();
        let light = Condition::Sunny.lighting();
        let name = format!("{style:?}").to_lowercase();
        let mut over = OverheadRenderer::default();
        let mut k = 0;
        g.bench_function(format!("{name}/tile-60m-128px"), |b| {
            b.iter(|| {
                k = (k + 1) % drive.frames.len();
                let tile = grid.locate(drive.frames[k].truth.position).unwrap().tile;
                let view = OverheadView {
                    centre: grid.centre(tile),
                    metres_per_pixel: 60.0 / 128.0,
                    width: 128,
                    height: 128,
                };
                black_box(over.render(city.plan(), &view, &light))
            })
        });
        let mut ground = GroundRenderer::default();
        g.bench_function(format!("{name}/view-90deg-128x64"), |b| {
            b.iter(|| {
                k = (k + 1) % drive.frames.len();
                let f = drive.frames[k];
                let cam = Camera::street(f.truth.position, f.camera_heading, 90.0, 128, 64);
                black_box(ground.view(city.plan(), &cam, &light))
            })
        });
    }
    g.bench_function("reference/fill-128x128", |b| {
        b.iter(|| black_box(image::RgbImage::from_pixel(128, 128, image::Rgb([9, 9, 9]))))
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
