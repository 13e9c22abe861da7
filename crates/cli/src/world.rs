//! `rewag world`: build a synthetic city and write what it looks like.

use anyhow::{Context, Result};
use clap::Args;
use image::{Rgb, RgbImage};
use rewag_geo::TileGrid;
use rewag_world::export::{self, save_png, SequenceOptions, VigorOptions};
use rewag_world::{Camera, City, CityConfig, Condition, DriveConfig, Style};
use std::fmt::Write as _;
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct WorldArgs {
    /// City seed: the same seed gives the same city, byte for byte.
    #[arg(long, default_value_t = 7)]
    seed: u64,
    /// Layout: grid (Chicago-like) or organic (Boston-like, with a river).
    #[arg(long, default_value = "grid")]
    style: Style,
    /// Side of the square city in kilometres (0.2 … 20).
    #[arg(long, default_value_t = 4.0)]
    size_km: f64,
    /// Folder to write into.
    #[arg(long)]
    out: PathBuf,
    /// Lighting of the street views: sunny, overcast or dusk.
    #[arg(long, default_value = "sunny")]
    condition: Condition,
    /// Frames of the drive (one every --spacing metres).
    #[arg(long, default_value_t = 120)]
    frames: usize,
    /// Metres between drive frames.
    #[arg(long, default_value_t = 30.0, value_parser = crate::args::positive)]
    spacing: f64,
    /// Camera mount yaw relative to the vehicle, degrees (paper's Boston car: 30).
    #[arg(long, default_value_t = 0.0, allow_hyphen_values = true, value_parser = crate::args::finite)]
    mount_yaw: f64,
    /// Poses along the drive at which to write a tile, 90° and 72° views and a panorama.
    #[arg(long, default_value_t = 4)]
    samples: usize,
    /// Also export the drive in VIGOR's layout (panoramas at every frame) to OUT/vigor.
    #[arg(long)]
    vigor: bool,
    /// Panorama size of the VIGOR export, "W,H" (VIGOR's own: 2048,1024).
    #[arg(long, default_value = "1024,512", value_parser = parse_size)]
    vigor_size: (u32, u32),
    /// Also export the drive as an image sequence + CSV to OUT/sequence.
    #[arg(long)]
    sequence: bool,
    /// Write the sequence's odometry in the vehicle's axes (odom_forward,
    /// odom_left, odom_yaw) instead of east and north.
    #[arg(long, requires = "sequence")]
    vehicle_odometry: bool,
}

fn parse_size(s: &str) -> Result<(u32, u32), String> {
    let (w, h) = s
        .split_once(',')
        .ok_or_else(|| format!("expected W,H, got {s:?}"))?;
    let p = |v: &str| v.trim().parse::<u32>().map_err(|e| format!("{v:?}: {e}"));
    Ok((p(w)?, p(h)?))
}

pub fn run(a: WorldArgs) -> Result<()> {
    let city = City::new(CityConfig {
        seed: a.seed,
        style: a.style,
        size: a.size_km * 1000.0,
        origin: None,
    })?;
    let grid = TileGrid::new(*city.area(), TileGrid::DEFAULT_TILE_SIDE)?;
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let o = city.frame().origin();
    eprintln!(
        "city: seed {}, {:?}, {} km square at {:.5}, {:.5}; {} × {} tiles of 60 m",
        a.seed,
        a.style,
        a.size_km,
        o.lat,
        o.lon,
        grid.cols(),
        grid.rows()
    );

    let px = 1024;
    eprintln!("[1/4] overview ({px} px)");
    let overview = city.overview(px, Condition::Sunny);
    save_png(&a.out.join("overview.png"), &overview)?;

    eprintln!("[2/4] drive ({} frames every {} m)", a.frames, a.spacing);
    let drive = city.drive(DriveConfig {
        seed: a.seed,
        frames: a.frames,
        spacing: a.spacing,
        mount_yaw_deg: a.mount_yaw,
        ..DriveConfig::default()
    })?;
    let mut track = overview.clone();
    let scale = f64::from(px) / city.config().size;
    let half = city.config().size / 2.0;
    for f in &drive.frames {
        let (cx, cy) = (
            (f.truth.position.x + half) * scale,
            (half - f.truth.position.y) * scale,
        );
        for dy in -2i64..=2 {
            for dx in -2i64..=2 {
                let (x, y) = (cx as i64 + dx, cy as i64 + dy);
                if x >= 0 && y >= 0 && (x as u32) < px && (y as u32) < px {
                    track.put_pixel(x as u32, y as u32, Rgb([230, 30, 30]));
                }
            }
        }
    }
    save_png(&a.out.join("drive.png"), &track)?;
    let mut csv = String::from(
        "frame,time,east,north,lat,lon,heading,camera_heading,odom_east,odom_north,compass\n",
    );
    for f in &drive.frames {
        let ll = city.frame().to_latlon(f.truth.position);
        writeln!(
            csv,
            "{},{:.3},{:.3},{:.3},{:.8},{:.8},{:.3},{:.3},{:.4},{:.4},{:.3}",
            f.index,
            f.time,
            f.truth.position.x,
            f.truth.position.y,
            ll.lat,
            ll.lon,
            f.truth.heading.to_degrees(),
            f.camera_heading.to_degrees(),
            f.odometry.x,
            f.odometry.y,
            f.compass.to_degrees()
        )?;
    }
    export::write_atomic(&a.out.join("drive.csv"), csv.as_bytes())?;

    eprintln!(
        "[3/4] {} sample poses: tile, 90° and 72° views, panorama",
        a.samples
    );
    let dir = a.out.join("samples");
    for s in 0..a.samples.min(drive.frames.len()) {
        let f = drive.frames[s * drive.frames.len() / a.samples.max(1)];
        let p = f.truth.position;
        let loc = grid.locate(p).context("drive left the city")?;
        let mut tile: RgbImage = city.tile(&grid, loc.tile, 256, Condition::Sunny);
        // Mark the camera on its tile.
        let (cx, cy) = ((loc.offset.dx + 0.5) * 256.0, (0.5 - loc.offset.dy) * 256.0);
        for d in -3i64..=3 {
            for (x, y) in [(cx as i64 + d, cy as i64), (cx as i64, cy as i64 + d)] {
                if (0..256).contains(&x) && (0..256).contains(&y) {
                    tile.put_pixel(x as u32, y as u32, Rgb([255, 0, 255]));
                }
            }
        }
        save_png(&dir.join(format!("{s:02}_tile.png")), &tile)?;
        for fov in [90.0, 72.0] {
            let cam = Camera::street(p, f.camera_heading, fov, 320, 160);
            save_png(
                &dir.join(format!("{s:02}_view{fov:.0}.png")),
                &city.view(&cam, a.condition),
            )?;
        }
        save_png(
            &dir.join(format!("{s:02}_pano.png")),
            &city.panorama(p, 1024, 512, a.condition),
        )?;
    }

    eprintln!("[4/4] exports");
    if a.vigor {
        let opts = VigorOptions {
            city_name: format!("Synth{}", a.seed),
            panorama_size: a.vigor_size,
            condition: a.condition,
            ..VigorOptions::default()
        };
        let s = export::vigor(&city, &drive, &a.out.join("vigor"), &opts)?;
        eprintln!(
            "      VIGOR layout: {} panoramas, {} tiles at {:.6} m/px in {}",
            s.panoramas,
            s.tiles,
            s.metres_per_pixel,
            s.root.display()
        );
    }
    if a.sequence {
        let n = export::sequence(
            &city,
            &drive,
            &a.out.join("sequence"),
            &SequenceOptions {
                condition: a.condition,
                vehicle_odometry: a.vehicle_odometry,
                ..SequenceOptions::default()
            },
        )?;
        eprintln!(
            "      image sequence: {n} frames in {}",
            a.out.join("sequence").display()
        );
    }
    println!("wrote {}", a.out.display());
    Ok(())
}
