//! A generic image sequence: a folder of images plus a CSV, the form the
//! paper's Boston set takes (see the README for the format).
//!
//! Columns by header name: `timestamp`, `image`, `lat`, `lon` required;
//! `heading` (camera heading, degrees clockwise from north) optional and
//! may be empty; odometry, optional, either as `odom_east`, `odom_north`
//! (metres on the map since the previous row) or as `odom_forward`,
//! `odom_left`, `odom_yaw` (metres in the vehicle's axes at the previous
//! row, and the heading change in degrees, a left turn positive: the
//! relative pose wheel encoders and visual odometry give).

use crate::error::{lines, number, read_text, DataError};
use rewag_geo::{Enu, LatLon, Odometry, VehicleMotion};
use std::path::{Path, PathBuf};

#[derive(Debug, Clone, PartialEq)]
pub struct SequenceRow {
    pub line: usize,
    pub timestamp: f64,
    /// Image path, resolved against the CSV's folder.
    pub image: PathBuf,
    pub position: LatLon,
    pub heading_deg: Option<f64>,
    pub odometry: Option<Odometry>,
}

/// Reads `sequence.csv` (or any CSV of that form) and checks that every
/// image it lists exists, so that a missing one is found before the first
/// frame, not when its frame comes.
pub fn read(csv: &Path) -> Result<Vec<SequenceRow>, DataError> {
    let text = read_text(csv)?;
    let rows = parse(&text, csv)?;
    if let Some(r) = rows.iter().find(|r| !r.image.is_file()) {
        return Err(DataError::field(
            csv,
            r.line,
            "image",
            format!("{} does not exist", r.image.display()),
        ));
    }
    Ok(rows)
}

/// Parses the CSV text; `path` names it in errors and anchors image paths.
///
/// A UTF-8 byte-order mark (a spreadsheet's export) is skipped; a header
/// with no rows is an error (a drive of no frames localizes nothing).
pub fn parse(text: &str, path: &Path) -> Result<Vec<SequenceRow>, DataError> {
    let text = text.strip_prefix('\u{feff}').unwrap_or(text);
    let mut rows = lines(text);
    let (hline, header) = rows
        .next()
        .ok_or_else(|| DataError::file(path, "empty file: expected a header line"))?;
    let names: Vec<&str> = header.split(',').map(str::trim).collect();
    let col = |name: &str| names.iter().position(|n| *n == name);
    let need = |name: &str| {
        col(name).ok_or_else(|| {
            DataError::line(
                path,
                hline,
                format!(
                    "the header has no `{name}` column (found: {})",
                    names.join(", ")
                ),
            )
        })
    };
    let (ct, ci, clat, clon) = (
        need("timestamp")?,
        need("image")?,
        need("lat")?,
        need("lon")?,
    );
    let (ch, ce, cn) = (col("heading"), col("odom_east"), col("odom_north"));
    let (cf, cl, cy) = (col("odom_forward"), col("odom_left"), col("odom_yaw"));
    if ce.is_some() != cn.is_some() {
        return Err(DataError::line(
            path,
            hline,
            "odom_east and odom_north come together",
        ));
    }
    if !(cf.is_some() == cl.is_some() && cl.is_some() == cy.is_some()) {
        return Err(DataError::line(
            path,
            hline,
            "odom_forward, odom_left and odom_yaw come together",
        ));
    }
    if ce.is_some() && cf.is_some() {
        return Err(DataError::line(
            path,
            hline,
            "give the odometry once: odom_east/odom_north or odom_forward/odom_left/odom_yaw",
        ));
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    let mut out = Vec::new();
    for (n, l) in rows {
        let v: Vec<&str> = l.split(',').map(str::trim).collect();
        if v.len() != names.len() {
            return Err(DataError::line(
                path,
                n,
                format!("{} fields, the header has {}", v.len(), names.len()),
            ));
        }
        let opt = |c: Option<usize>, name: &str| -> Result<Option<f64>, DataError> {
            match c {
                Some(c) if !v[c].is_empty() => number(path, n, name, v[c]).map(Some),
                _ => Ok(None),
            }
        };
        let lat = number(path, n, "lat", v[clat])?;
        let lon = number(path, n, "lon", v[clon])?;
        let position = LatLon::new(lat, lon)
            .map_err(|e| DataError::field(path, n, "lat/lon", e.to_string()))?;
        if v[ci].is_empty() {
            return Err(DataError::field(path, n, "image", "empty"));
        }
        let enu = match (opt(ce, "odom_east")?, opt(cn, "odom_north")?) {
            (Some(e), Some(nn)) => Some(Odometry::Enu(Enu::new(e, nn))),
            (None, None) => None,
            _ => {
                return Err(DataError::field(
                    path,
                    n,
                    "odom_east/odom_north",
                    "give both or neither",
                ))
            }
        };
        let vehicle = match (
            opt(cf, "odom_forward")?,
            opt(cl, "odom_left")?,
            opt(cy, "odom_yaw")?,
        ) {
            (Some(forward), Some(left), Some(yaw)) => Some(Odometry::Vehicle(VehicleMotion {
                forward,
                left,
                yaw: yaw.to_radians(),
            })),
            (None, None, None) => None,
            _ => {
                return Err(DataError::field(
                    path,
                    n,
                    "odom_forward/odom_left/odom_yaw",
                    "give all three or none",
                ))
            }
        };
        let odometry = enu.or(vehicle);
        out.push(SequenceRow {
            line: n,
            timestamp: number(path, n, "timestamp", v[ct])?,
            image: dir.join(v[ci]),
            position,
            heading_deg: opt(ch, "heading")?,
            odometry,
        });
    }
    if out.is_empty() {
        return Err(DataError::line(
            path,
            hline,
            "no frames: the header is followed by no rows",
        ));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn optional_columns_crlf_and_errors() {
        let p = Path::new("/data/run/sequence.csv");
        let rows = parse("timestamp,image,lat,lon,heading\r\n0.5,a.png,42.36,-71.06,\r\n1.5,b.png,42.37,-71.06,90\r\n", p).unwrap();
        assert_eq!(rows.len(), 2);
        assert_eq!(rows[0].heading_deg, None);
        assert_eq!(rows[1].heading_deg, Some(90.0));
        assert_eq!(rows[1].image, Path::new("/data/run/b.png"));
        let e = parse("timestamp,image,lat,lon\n0,a.png,42.36,west\n", p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("sequence.csv:2") && e.contains("`lon`") && e.contains("west"),
            "{e}"
        );
        let e = parse("time,image,lat,lon\n", p).unwrap_err().to_string();
        assert!(e.contains(":1") && e.contains("timestamp"), "{e}");
        let e = parse("timestamp,image,lat,lon\n0,a.png,42.36\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains(":2") && e.contains("3 fields"), "{e}");
        let e = parse("timestamp,image,lat,lon\n0,a.png,142.36,1\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("lat/lon"), "{e}");
        assert!(parse("", p).is_err());
    }

    #[test]
    fn vehicle_frame_odometry_in_degrees() {
        let p = Path::new("/data/run/sequence.csv");
        let rows = parse(
            "timestamp,image,lat,lon,heading,odom_forward,odom_left,odom_yaw\n\
             0,a.png,42.36,-71.06,,0,0,0\n\
             1,b.png,42.37,-71.06,,9.5,-0.25,90\n\
             2,c.png,42.37,-71.06,,,,\n",
            p,
        )
        .unwrap();
        match rows[1].odometry {
            Some(Odometry::Vehicle(m)) => {
                assert_eq!((m.forward, m.left), (9.5, -0.25));
                assert!((m.yaw - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
            }
            o => panic!("{o:?}"),
        }
        assert_eq!(rows[2].odometry, None);
        let e = parse(
            "timestamp,image,lat,lon,odom_forward,odom_left,odom_yaw\n0,a.png,42.36,-71.06,1,,3\n",
            p,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains(":2") && e.contains("all three"), "{e}");
        let e = parse("timestamp,image,lat,lon,odom_forward,odom_yaw\n", p)
            .unwrap_err()
            .to_string();
        assert!(e.contains("come together"), "{e}");
        let e = parse(
            "timestamp,image,lat,lon,odom_east,odom_north,odom_forward,odom_left,odom_yaw\n",
            p,
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("once"), "{e}");
    }

    #[test]
    fn a_byte_order_mark_is_skipped_and_no_rows_is_an_error() {
        let p = Path::new("/data/run/sequence.csv");
        let rows = parse("\u{feff}timestamp,image,lat,lon\n0,a.png,42.36,-71.06\n", p).unwrap();
        assert_eq!(rows.len(), 1);
        let e = parse("timestamp,image,lat,lon\n", p)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("sequence.csv:1") && e.contains("no frames"),
            "{e}"
        );
    }

    #[test]
    fn a_missing_image_is_found_before_any_frame() {
        let dir = tempfile::tempdir().unwrap();
        let csv = dir.path().join("sequence.csv");
        std::fs::write(dir.path().join("a.png"), b"").unwrap();
        std::fs::write(
            &csv,
            "timestamp,image,lat,lon\n0,a.png,42.36,-71.06\n1,b.png,42.37,-71.06\n",
        )
        .unwrap();
        let e = read(&csv).unwrap_err().to_string();
        assert!(e.contains("sequence.csv:3") && e.contains("b.png"), "{e}");
        std::fs::write(dir.path().join("b.png"), b"").unwrap();
        assert_eq!(read(&csv).unwrap().len(), 2);
    }
}
