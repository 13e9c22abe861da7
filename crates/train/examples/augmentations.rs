//! One sunny training view, six of its photometric augmentations, and the
//! same view rendered overcast and at dusk (lighting never used in the
//! sunny-only protocol's training), side by side in one PNG: what a person
//! looks at to judge whether the augmentation covers the test light.
//!
//!   cargo run --release -p rewag-train --example augmentations -- OUT.png [RECIPE.toml] [SEED]
//!
//! Each augmentation is the recipe's (default the shipped
//! `configs/synthetic-bins16-120m.toml`), drawn at 256 × 128 whatever the
//! recipe's view size: the view rendered under a sun drawn from
//! `[pairs.sun]` when it has one, then Fancy PCA and `[photometric]`, at
//! the sunny view's FOV so that the nine line up.

use image::{Rgb, RgbImage};
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use rewag_geo::Enu;
use rewag_train::config::TrainConfig;
use rewag_train::pairs::road_position;
use rewag_train::sampling::augmented;
use rewag_world::{Camera, City, CityConfig, Condition, Style};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let usage = "usage: augmentations OUT.png [RECIPE.toml] [SEED]";
    let out = args.next().ok_or(usage)?;
    let recipe = args
        .next()
        .unwrap_or_else(|| "configs/synthetic-bins16-120m.toml".into());
    let seed: u64 = args.next().map_or(Ok(3), |s| s.parse())?;
    let text = std::fs::read_to_string(&recipe).map_err(|e| format!("{recipe}: {e}"))?;
    let cfg: TrainConfig = toml::from_str(&text).map_err(|e| format!("{recipe}: {e}"))?;
    let city = City::new(CityConfig {
        seed: 303,
        style: Style::Organic,
        size: 2000.0,
        origin: None,
    })?;
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let p: Enu = road_position(&city, &mut rng);
    let cam = Camera::street(p, 1.0, 90.0, 256, 128);
    let sunny = city.view(&cam, Condition::Sunny);
    let mut row: Vec<RgbImage> = vec![sunny.clone()];
    for k in 0..6 {
        let mut r = Pcg64Mcg::seed_from_u64(seed * 100 + k);
        let v = cfg.pairs.ground_view(&city, &cam, Condition::Sunny, &mut r);
        row.push(augmented(&cfg, v, &mut r));
    }
    row.push(city.view(&cam, Condition::Overcast));
    row.push(city.view(&cam, Condition::Dusk));
    // Three rows of three with white gutters: sunny and two augmented,
    // three augmented, the last augmented beside overcast and dusk.
    let (w, h, g) = (256u32, 128u32, 4u32);
    let mut sheet = RgbImage::from_pixel(3 * w + 4 * g, 3 * h + 4 * g, Rgb([255, 255, 255]));
    for (slot, view) in row.iter().enumerate() {
        let (cx, cy) = (slot as u32 % 3, slot as u32 / 3);
        image::imageops::replace(
            &mut sheet,
            view,
            i64::from(g + cx * (w + g)),
            i64::from(g + cy * (h + g)),
        );
    }
    rewag_world::export::save_png(std::path::Path::new(&out), &sheet)?;
    println!(
        "{out}: top left sunny; then six augmentations of {recipe} (sun {:?}, Fancy PCA {}, {:?}); bottom middle overcast, bottom right dusk",
        cfg.pairs.sun, cfg.fancy_pca, cfg.photometric
    );
    Ok(())
}
