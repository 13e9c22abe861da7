//! KITTI raw drives (`DESIGN.md` §7): oxts poses, timestamps, images and
//! the rectified camera's intrinsics.
//!
//! `<date>/<date>_drive_<NNNN>_sync/oxts/data/<10 digits>.txt` holds 30
//! values: lat, lon, alt, roll, pitch, yaw (rad, 0 = east, counter-
//! clockwise), then velocities, accelerations, rates and status fields;
//! `oxts/timestamps.txt` has `YYYY-MM-DD HH:MM:SS.nnnnnnnnn`; images are in
//! `image_02/data/`; `<date>/calib_cam_to_cam.txt` has `P_rect_02`.

use crate::error::{lines, number, read_text, DataError};
use rewag_geo::heading::azimuth_from_math_angle;
use rewag_geo::{Enu, LatLon, LocalFrame, VehicleMotion};
use std::path::{Path, PathBuf};

/// The 30 oxts fields, in order.
pub const OXTS_FIELDS: [&str; 30] = [
    "lat",
    "lon",
    "alt",
    "roll",
    "pitch",
    "yaw",
    "vn",
    "ve",
    "vf",
    "vl",
    "vu",
    "ax",
    "ay",
    "az",
    "af",
    "al",
    "au",
    "wx",
    "wy",
    "wz",
    "wf",
    "wl",
    "wu",
    "pos_accuracy",
    "vel_accuracy",
    "navstat",
    "numsats",
    "posmode",
    "velmode",
    "orimode",
];

/// One oxts record.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Oxts {
    pub position: LatLon,
    pub alt: f64,
    /// Yaw as KITTI gives it: radians, 0 = east, counter-clockwise.
    pub yaw: f64,
    pub values: [f64; 30],
}

impl Oxts {
    /// Vehicle heading as an azimuth (radians clockwise from north).
    pub fn heading(&self) -> f64 {
        azimuth_from_math_angle(self.yaw)
    }
}

/// Parses one oxts file's text.
pub fn parse_oxts(text: &str, path: &Path) -> Result<Oxts, DataError> {
    let (n, line) = lines(text)
        .next()
        .ok_or_else(|| DataError::file(path, "empty oxts file"))?;
    let tokens: Vec<&str> = line.split_whitespace().collect();
    if tokens.len() != 30 {
        return Err(DataError::line(
            path,
            n,
            format!("an oxts line has 30 values, this one has {}", tokens.len()),
        ));
    }
    let mut values = [0.0; 30];
    for (k, t) in tokens.iter().enumerate() {
        values[k] = number(path, n, OXTS_FIELDS[k], t)?;
    }
    let position = LatLon::new(values[0], values[1])
        .map_err(|e| DataError::field(path, n, "lat/lon", e.to_string()))?;
    Ok(Oxts {
        position,
        alt: values[2],
        yaw: values[5],
        values,
    })
}

/// `YYYY-MM-DD HH:MM:SS.nnnnnnnnn` → seconds since midnight (the date is
/// checked for form; drives do not cross midnight in KITTI raw).
pub fn parse_timestamp(text: &str, path: &Path, line: usize) -> Result<f64, DataError> {
    let bad = |why: &str| DataError::field(path, line, "timestamp", format!("{text:?}: {why}"));
    let (date, time) = text
        .trim()
        .split_once(' ')
        .ok_or_else(|| bad("expected YYYY-MM-DD HH:MM:SS.nnnnnnnnn"))?;
    let d: Vec<&str> = date.split('-').collect();
    if d.len() != 3
        || d.iter()
            .any(|p| p.is_empty() || !p.bytes().all(|b| b.is_ascii_digit()))
    {
        return Err(bad("date is not YYYY-MM-DD"));
    }
    let t: Vec<&str> = time.split(':').collect();
    if t.len() != 3 {
        return Err(bad("time is not HH:MM:SS.n"));
    }
    let h: f64 = t[0].parse().map_err(|_| bad("hour"))?;
    let m: f64 = t[1].parse().map_err(|_| bad("minute"))?;
    let s: f64 = t[2].parse().map_err(|_| bad("second"))?;
    if !(0.0..24.0).contains(&h) || !(0.0..60.0).contains(&m) || !(0.0..61.0).contains(&s) {
        return Err(bad("out of range"));
    }
    Ok(h * 3600.0 + m * 60.0 + s)
}

/// One frame of a KITTI drive, in the ENU frame of the first one.
#[derive(Debug, Clone, PartialEq)]
pub struct KittiFrame {
    pub index: usize,
    pub time: f64,
    pub oxts: Oxts,
    pub position: Enu,
    /// Vehicle azimuth, radians.
    pub heading: f64,
    /// Displacement since the previous frame (zero first), metres: the
    /// difference of the GPS/INS positions.
    pub odometry: Enu,
    /// The motion since the previous frame in the vehicle's axes, from the
    /// oxts velocities (`vf`, `vl`, `wu`) alone, as wheel or visual
    /// odometry would give it: see [`vehicle_motion`].
    pub vehicle_odometry: VehicleMotion,
    pub image: PathBuf,
}

/// A `…_drive_NNNN_sync` folder.
#[derive(Debug, Clone)]
pub struct KittiDrive {
    pub frame: LocalFrame,
    pub frames: Vec<KittiFrame>,
}

/// Reads a drive folder (`<date>_drive_NNNN_sync`).
pub fn read_drive(drive: &Path) -> Result<KittiDrive, DataError> {
    let oxts_dir = drive.join("oxts").join("data");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&oxts_dir)
        .map_err(DataError::io(&oxts_dir))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|x| x == "txt"))
        .collect();
    files.sort();
    if files.is_empty() {
        return Err(DataError::file(&oxts_dir, "no oxts files"));
    }
    let ts_path = drive.join("oxts").join("timestamps.txt");
    let ts_text = read_text(&ts_path)?;
    let times: Vec<f64> = lines(&ts_text)
        .map(|(n, l)| parse_timestamp(l, &ts_path, n))
        .collect::<Result<_, _>>()?;
    if times.len() != files.len() {
        return Err(DataError::file(
            &ts_path,
            format!("{} timestamps for {} oxts files", times.len(), files.len()),
        ));
    }
    let mut frames = Vec::with_capacity(files.len());
    let mut origin = None;
    for (i, f) in files.iter().enumerate() {
        let oxts = parse_oxts(&read_text(f)?, f)?;
        let frame = *origin.get_or_insert_with(|| LocalFrame::new(oxts.position));
        let position = frame.to_enu(oxts.position);
        let odometry = frames.last().map_or(Enu::new(0.0, 0.0), |p: &KittiFrame| {
            Enu::new(position.x - p.position.x, position.y - p.position.y)
        });
        let stem = f
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let vehicle_odometry = frames
            .last()
            .map_or(VehicleMotion::default(), |p: &KittiFrame| {
                vehicle_motion(&p.oxts, &oxts, times[i] - p.time)
            });
        frames.push(KittiFrame {
            index: i,
            time: times[i],
            oxts,
            position,
            heading: oxts.heading(),
            odometry,
            vehicle_odometry,
            image: drive
                .join("image_02")
                .join("data")
                .join(format!("{stem}.png")),
        });
    }
    Ok(KittiDrive {
        frame: origin.expect("at least one frame"),
        frames,
    })
}

/// The relative pose between two oxts records `dt` seconds apart from
/// their velocities: forward (`vf`), leftward (`vl`) and yaw rate (`wu`,
/// counter-clockwise) averaged over the interval, the arc's chord turned by
/// half the yaw into the first record's axes.
pub fn vehicle_motion(from: &Oxts, to: &Oxts, dt: f64) -> VehicleMotion {
    let mean = |k: usize| 0.5 * (from.values[k] + to.values[k]) * dt;
    let (f, l, yaw) = (mean(8), mean(9), mean(22));
    let (s, c) = (0.5 * yaw).sin_cos();
    VehicleMotion {
        forward: f * c - l * s,
        left: f * s + l * c,
        yaw,
    }
}

/// Focal length and principal point (pixels) of a rectified camera from
/// `calib_cam_to_cam.txt` (`P_rect_0N: 12 values`).
pub fn read_intrinsics(calib: &Path, camera: u8) -> Result<(f64, f64), DataError> {
    let text = read_text(calib)?;
    let key = format!("P_rect_{camera:02}:");
    for (n, l) in lines(&text) {
        if let Some(rest) = l.strip_prefix(&key) {
            let v: Vec<&str> = rest.split_whitespace().collect();
            if v.len() != 12 {
                return Err(DataError::line(
                    calib,
                    n,
                    format!("{key} has {} values, not 12", v.len()),
                ));
            }
            return Ok((number(calib, n, &key, v[0])?, number(calib, n, &key, v[2])?));
        }
    }
    Err(DataError::file(calib, format!("no {key} line")))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn velocities_on_an_arc_give_its_chord() {
        // 10 m/s turning left at 0.2 rad/s for 1 s: an arc of radius 50 m
        // through 0.2 rad, whose chord is 2·50·sin 0.1 = 9.9833 m at 0.1 rad
        // left of the first heading: (9.9335, 0.99667) m.
        let mut o = parse_oxts(&format!("42.0 -71.0{}", " 0".repeat(28)), Path::new("x")).unwrap();
        o.values[8] = 10.0;
        o.values[22] = 0.2;
        let m = vehicle_motion(&o, &o, 1.0);
        assert!((m.forward - 9.9335).abs() < 0.02, "{m:?}");
        assert!((m.left - 0.99667).abs() < 0.002, "{m:?}");
        assert!((m.yaw - 0.2).abs() < 1e-12);
    }

    #[test]
    fn oxts_and_timestamps() {
        let mut vals = vec!["0"; 30];
        vals[0] = "49.011";
        vals[1] = "8.42";
        vals[5] = "1.5707963267948966";
        let o = parse_oxts(&vals.join(" "), Path::new("0000000000.txt")).unwrap();
        assert!(o.heading().abs() < 1e-12, "yaw π/2 (north) is azimuth 0");
        let e = parse_oxts(&vals[..29].join(" "), Path::new("0000000001.txt"))
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("0000000001.txt:1") && e.contains("30 values"),
            "{e}"
        );
        vals[7] = "fast";
        let e = parse_oxts(&vals.join(" "), Path::new("x.txt"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("`ve`") && e.contains("fast"), "{e}");
        let t = parse_timestamp("2011-09-30 12:40:03.123456789", Path::new("t"), 1).unwrap();
        assert!((t - (12.0 * 3600.0 + 40.0 * 60.0 + 3.123456789)).abs() < 1e-9);
        assert!(parse_timestamp("2011-09-30T12:40:03", Path::new("t"), 4)
            .unwrap_err()
            .to_string()
            .contains("t:4"));
    }
}
