//! Exporters to the real datasets' on-disk formats (`DESIGN.md` §7), so the
//! real loaders can be exercised end to end on synthetic data.
//!
//! * [`vigor()`] writes `<City>/panorama/<id>,<lat>,<lon>,.jpg`,
//!   `<City>/satellite/satellite_<lat>_<lon>.png`, `splits/<City>/…` with
//!   13-token label lines (LF) and `splits__corrected/<City>/…__corrected.txt`
//!   (CRLF). Satellite tiles are 640 px at zoom-20 resolution, centred on a
//!   grid of half their side, so every panorama lies in four tiles: the one
//!   whose centre is nearest (positive) and three semi-positives.
//! * [`sequence()`] writes a folder of images plus `sequence.csv` (timestamp, image,
//!   lat, lon, heading, odometry), the form of the paper's Boston set.

use crate::{City, Condition, Drive, WorldError};
use image::{ImageEncoder, RgbImage};
use rewag_geo::mercator::metres_per_pixel;
use rewag_geo::{Enu, LatLon};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> WorldError + '_ {
    move |source| WorldError::Io {
        path: path.display().to_string(),
        source,
    }
}

/// Writes a file through a temporary name, renamed into place when complete.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WorldError> {
    let dir = path.parent().unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let tmp = dir.join(format!(
        ".{}.part",
        path.file_name()
            .map(|n| n.to_string_lossy())
            .unwrap_or_default()
    ));
    std::fs::write(&tmp, bytes).map_err(io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(io(path))
}

/// PNG bytes of an image (deterministic).
pub fn png(img: &RgbImage) -> Result<Vec<u8>, image::ImageError> {
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new(&mut out).write_image(
        img.as_raw(),
        img.width(),
        img.height(),
        image::ExtendedColorType::Rgb8,
    )?;
    Ok(out)
}

fn jpeg(img: &RgbImage) -> Result<Vec<u8>, image::ImageError> {
    let mut out = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, 92).encode_image(img)?;
    Ok(out)
}

pub fn save_png(path: &Path, img: &RgbImage) -> Result<(), WorldError> {
    let bytes = png(img).map_err(|source| WorldError::Image {
        path: path.display().to_string(),
        source,
    })?;
    write_atomic(path, &bytes)
}

/// Options of a VIGOR-layout export.
#[derive(Debug, Clone)]
pub struct VigorOptions {
    /// The city folder's name (VIGOR's are Chicago, NewYork, SanFrancisco, Seattle).
    pub city_name: String,
    pub panorama_size: (u32, u32),
    pub tile_px: u32,
    pub condition: Condition,
    /// Every n-th panorama goes to the test split.
    pub test_every: usize,
}

impl Default for VigorOptions {
    fn default() -> Self {
        Self {
            city_name: "Synthetic".into(),
            panorama_size: (2048, 1024),
            tile_px: 640,
            condition: Condition::Sunny,
            test_every: 5,
        }
    }
}

/// What an export wrote.
#[derive(Debug, Clone, PartialEq)]
pub struct VigorSummary {
    pub root: PathBuf,
    pub panoramas: usize,
    pub tiles: usize,
    /// Metres per pixel of the satellite tiles.
    pub metres_per_pixel: f64,
}

/// A coordinate as written into VIGOR-style names; reading it back gives
/// the position the image was actually rendered at.
fn fmt_deg(v: f64) -> String {
    format!("{v:.8}")
}

fn rounded(p: LatLon) -> LatLon {
    let r = |v: f64| fmt_deg(v).parse::<f64>().expect("formatted float parses");
    LatLon {
        lat: r(p.lat),
        lon: r(p.lon),
    }
}

/// Exports panoramas at the drive's poses and the satellite tiles around
/// them in VIGOR's layout under `root`.
pub fn vigor(
    city: &City,
    drive: &Drive,
    root: &Path,
    opts: &VigorOptions,
) -> Result<VigorSummary, WorldError> {
    let frame = city.frame();
    let mpp = metres_per_pixel(frame.origin().lat, 20, 1)?;
    let side = f64::from(opts.tile_px) * mpp;
    let step = side / 2.0;
    let dir = root.join(&opts.city_name);
    let name = &opts.city_name;

    // Tile centres: a lattice of half a tile side, every node within half a
    // side (in both axes) of some panorama.
    let positions: Vec<Enu> = drive
        .frames
        .iter()
        .map(|f| frame.to_enu(rounded(frame.to_latlon(f.truth.position))))
        .collect();
    let mut nodes: Vec<(i64, i64)> = Vec::new();
    for p in &positions {
        let (i, j) = ((p.x / step).floor() as i64, (p.y / step).floor() as i64);
        for di in 0..2 {
            for dj in 0..2 {
                nodes.push((i + di, j + dj));
            }
        }
    }
    nodes.sort_unstable();
    nodes.dedup();
    let tiles: Vec<(String, Enu)> = nodes
        .iter()
        .map(|&(i, j)| {
            let ll = rounded(frame.to_latlon(Enu::new(i as f64 * step, j as f64 * step)));
            (
                format!("satellite_{}_{}.png", fmt_deg(ll.lat), fmt_deg(ll.lon)),
                frame.to_enu(ll),
            )
        })
        .collect();
    let light = opts.condition.lighting();
    let mut over = crate::OverheadRenderer::default();
    for (file, centre) in &tiles {
        let view = crate::OverheadView {
            centre: *centre,
            metres_per_pixel: mpp,
            width: opts.tile_px,
            height: opts.tile_px,
        };
        save_png(
            &dir.join("satellite").join(file),
            &over.render(city.plan(), &view, &light),
        )?;
    }

    let mut labels = Vec::new();
    let mut ground = crate::GroundRenderer::default();
    for (f, p) in drive.frames.iter().zip(&positions) {
        let ll = rounded(frame.to_latlon(*p));
        let file = format!(
            "synth_{}-{:06},{},{},.jpg",
            city.config().seed,
            f.index,
            fmt_deg(ll.lat),
            fmt_deg(ll.lon)
        );
        let img = ground.panorama(
            city.plan(),
            *p,
            2.0,
            opts.panorama_size.0,
            opts.panorama_size.1,
            &light,
        );
        let bytes = jpeg(&img).map_err(|source| WorldError::Image {
            path: file.clone(),
            source,
        })?;
        write_atomic(&dir.join("panorama").join(&file), &bytes)?;

        // The four tiles containing the panorama, nearest centre first.
        let (i, j) = ((p.x / step).floor() as i64, (p.y / step).floor() as i64);
        let mut four: Vec<usize> = (0..2)
            .flat_map(|di| (0..2).map(move |dj| (i + di, j + dj)))
            .map(|n| {
                nodes
                    .binary_search(&n)
                    .expect("tile exists for every panorama")
            })
            .collect();
        four.sort_by(|&a, &b| {
            tiles[a]
                .1
                .distance(*p)
                .total_cmp(&tiles[b].1.distance(*p))
                .then(a.cmp(&b))
        });
        let mut line = file.clone();
        for &t in &four {
            let c = tiles[t].1;
            // Centre − panorama in pixels: north as dRow, east as dCol.
            let (d_row, d_col) = ((c.y - p.y) / mpp, (c.x - p.x) / mpp);
            write!(line, " {} {:.6} {:.6}", tiles[t].0, d_row, d_col).expect("string write");
        }
        labels.push((f.index, line));
    }

    let join = |lines: &mut dyn Iterator<Item = &String>, end: &str| {
        lines.fold(String::new(), |mut s, l| {
            s.push_str(l);
            s.push_str(end);
            s
        })
    };
    let splits = root.join("splits").join(name);
    let corrected = root.join("splits__corrected").join(name);
    let sat_list = join(&mut tiles.iter().map(|t| &t.0), "\n");
    write_atomic(&splits.join("satellite_list.txt"), sat_list.as_bytes())?;
    let test_every = opts.test_every.max(2);
    let (test, train): (Vec<_>, Vec<_>) = labels.iter().partition(|(i, _)| i % test_every == 0);
    for (split, rows) in [("train", &train), ("test", &test)] {
        write_atomic(
            &splits.join(format!("same_area_balanced_{split}.txt")),
            join(&mut rows.iter().map(|r| &r.1), "\n").as_bytes(),
        )?;
        write_atomic(
            &corrected.join(format!("same_area_balanced_{split}__corrected.txt")),
            join(&mut rows.iter().map(|r| &r.1), "\r\n").as_bytes(),
        )?;
    }
    write_atomic(
        &splits.join("pano_label_balanced.txt"),
        join(&mut labels.iter().map(|r| &r.1), "\n").as_bytes(),
    )?;
    write_atomic(
        &corrected.join("pano_label_balanced__corrected.txt"),
        join(&mut labels.iter().map(|r| &r.1), "\r\n").as_bytes(),
    )?;
    Ok(VigorSummary {
        root: root.to_path_buf(),
        panoramas: labels.len(),
        tiles: tiles.len(),
        metres_per_pixel: mpp,
    })
}

/// Options of an image-sequence export.
#[derive(Debug, Clone)]
pub struct SequenceOptions {
    pub fov_deg: f64,
    pub size: (u32, u32),
    pub condition: Condition,
    /// Write the odometry in the vehicle's axes (`odom_forward`,
    /// `odom_left`, `odom_yaw`) instead of east and north.
    pub vehicle_odometry: bool,
}

impl Default for SequenceOptions {
    fn default() -> Self {
        Self {
            fov_deg: 72.0,
            size: (320, 160),
            condition: Condition::Sunny,
            vehicle_odometry: false,
        }
    }
}

/// The CSV header of a sequence; heading is the compass camera heading in
/// degrees, odometry the displacement since the previous row in metres east
/// and north.
pub const SEQUENCE_HEADER: &str = "timestamp,image,lat,lon,heading,odom_east,odom_north";

/// The header with odometry in the vehicle's axes: metres forward and to
/// the left in the previous frame's axes, and the yaw change in degrees,
/// a left turn positive.
pub const SEQUENCE_HEADER_VEHICLE: &str =
    "timestamp,image,lat,lon,heading,odom_forward,odom_left,odom_yaw";

/// Exports the drive as `images/NNNNNN.png` plus `sequence.csv` under `root`.
pub fn sequence(
    city: &City,
    drive: &Drive,
    root: &Path,
    opts: &SequenceOptions,
) -> Result<usize, WorldError> {
    let light = opts.condition.lighting();
    let mount = drive.config.mount_yaw_deg.to_radians();
    let mut ground = crate::GroundRenderer::default();
    let mut csv = String::from(if opts.vehicle_odometry {
        SEQUENCE_HEADER_VEHICLE
    } else {
        SEQUENCE_HEADER
    });
    csv.push('\n');
    for f in &drive.frames {
        let cam = crate::Camera::street(
            f.truth.position,
            f.camera_heading,
            opts.fov_deg,
            opts.size.0,
            opts.size.1,
        );
        let img = ground.view(city.plan(), &cam, &light);
        let name = format!("images/{:06}.png", f.index);
        save_png(&root.join(&name), &img)?;
        let ll = city.frame().to_latlon(f.truth.position);
        let heading = rewag_geo::heading::wrap_deg((f.compass + mount).to_degrees());
        write!(
            csv,
            "{:.3},{name},{:.9},{:.9},{heading:.3},",
            f.time, ll.lat, ll.lon
        )
        .expect("string write");
        let v = &f.vehicle_odometry;
        if opts.vehicle_odometry {
            writeln!(
                csv,
                "{:.4},{:.4},{:.4}",
                v.forward,
                v.left,
                v.yaw.to_degrees()
            )
        } else {
            writeln!(csv, "{:.4},{:.4}", f.odometry.x, f.odometry.y)
        }
        .expect("string write");
    }
    write_atomic(&root.join("sequence.csv"), csv.as_bytes())?;
    Ok(drive.frames.len())
}
