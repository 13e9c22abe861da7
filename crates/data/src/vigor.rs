//! VIGOR (Zhu et al., CVPR 2021) as published, and SliceMatch's corrected
//! labels (`DESIGN.md` §7).
//!
//! Layout: `<City>/panorama/<id>,<lat>,<lon>,.jpg`,
//! `<City>/satellite/satellite_<lat>_<lon>.png` (640×640, zoom 20, named by
//! centre), `splits/<City>/{satellite_list.txt, same_area_balanced_train.txt,
//! same_area_balanced_test.txt, pano_label_balanced.txt}`; corrected labels
//! in `splits__corrected/<City>/<name>__corrected.txt` with CRLF endings.
//! A label line: panorama, then four (tile, dRow, dCol): the positive, then
//! three semi-positives. Delta = tile centre − panorama in 640-px pixels:
//! the panorama sits at row 320 + dRow, column 320 − dCol of the tile.

use crate::error::{lines, number, read_text, DataError};
use rewag_geo::{mercator, Enu, LatLon};
use std::path::{Path, PathBuf};

/// The four VIGOR cities and their published metres per pixel.
pub const CITIES: [(&str, f64); 4] = [
    ("Chicago", 0.111262),
    ("NewYork", 0.113248),
    ("SanFrancisco", 0.118141),
    ("Seattle", 0.100817),
];

/// Metres per pixel of a city's satellite tiles: VIGOR's published value
/// for its four cities, else zoom 20 at the given latitude.
pub fn metres_per_pixel(city: &str, lat: f64) -> f64 {
    CITIES
        .iter()
        .find(|(c, _)| *c == city)
        .map(|(_, m)| *m)
        .unwrap_or_else(|| mercator::metres_per_pixel(lat, 20, 1).unwrap_or(f64::NAN))
}

/// Which evaluation protocol.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protocol {
    /// Train and test in the same cities (balanced splits).
    SameArea,
    /// Train on NewYork and Seattle, test on SanFrancisco and Chicago.
    CrossArea,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Part {
    Train,
    Test,
}

/// One tile of a label and where the panorama lies relative to it.
#[derive(Debug, Clone, PartialEq)]
pub struct TileLabel {
    pub tile: String,
    pub centre: LatLon,
    /// (dRow, dCol) as written.
    pub delta: (f64, f64),
    /// Panorama minus tile centre in metres, (east, north).
    pub offset: Enu,
}

/// A panorama with its positive and three semi-positive tiles.
#[derive(Debug, Clone, PartialEq)]
pub struct Sample {
    pub city: String,
    pub panorama: String,
    pub id: String,
    pub position: LatLon,
    pub positive: TileLabel,
    pub semi_positives: [TileLabel; 3],
}

/// `<id>,<lat>,<lon>,.jpg` → (id, position). Ids may contain `-` and `_`.
pub fn parse_panorama_name(name: &str) -> Result<(String, LatLon), String> {
    let stem = name
        .strip_suffix(",.jpg")
        .ok_or_else(|| format!("panorama name {name:?} does not end in \",.jpg\""))?;
    let mut parts = stem.rsplitn(3, ',');
    let (lon, lat, id) = (parts.next(), parts.next(), parts.next());
    let (Some(lon), Some(lat), Some(id)) = (lon, lat, id) else {
        return Err(format!(
            "panorama name {name:?} is not <id>,<lat>,<lon>,.jpg"
        ));
    };
    let p = |v: &str, what: &str| {
        v.parse::<f64>()
            .map_err(|_| format!("panorama name {name:?}: {what} {v:?} is not a number"))
    };
    let ll = LatLon::new(p(lat, "latitude")?, p(lon, "longitude")?)
        .map_err(|e| format!("panorama name {name:?}: {e}"))?;
    if id.is_empty() {
        return Err(format!("panorama name {name:?} has an empty id"));
    }
    Ok((id.to_string(), ll))
}

/// `satellite_<lat>_<lon>.png` → centre.
pub fn parse_satellite_name(name: &str) -> Result<LatLon, String> {
    let body = name
        .strip_prefix("satellite_")
        .and_then(|s| s.strip_suffix(".png"))
        .ok_or_else(|| format!("satellite name {name:?} is not satellite_<lat>_<lon>.png"))?;
    // Latitude and longitude may both be negative: split at the '_' that
    // separates two numbers.
    let (lat, lon) = body.split_once('_').ok_or_else(|| {
        format!("satellite name {name:?} has no '_' between latitude and longitude")
    })?;
    let p = |v: &str, what: &str| {
        v.parse::<f64>()
            .map_err(|_| format!("satellite name {name:?}: {what} {v:?} is not a number"))
    };
    LatLon::new(p(lat, "latitude")?, p(lon, "longitude")?)
        .map_err(|e| format!("satellite name {name:?}: {e}"))
}

/// Parses one 13-token label line of `city`; `mpp` converts deltas to metres.
pub fn parse_label(
    city: &str,
    line: &str,
    mpp: f64,
    path: &Path,
    lineno: usize,
) -> Result<Sample, DataError> {
    let tokens: Vec<&str> = line.split_whitespace().collect();
    if tokens.len() != 13 {
        return Err(DataError::line(
            path,
            lineno,
            format!(
                "a label line has 13 tokens (panorama, then 4 × tile dRow dCol), this one has {}",
                tokens.len()
            ),
        ));
    }
    let (id, position) = parse_panorama_name(tokens[0])
        .map_err(|why| DataError::field(path, lineno, "panorama", why))?;
    let mut labels = Vec::with_capacity(4);
    for k in 0..4 {
        let t = &tokens[1 + 3 * k..4 + 3 * k];
        let field = |what: &str| format!("tile {} {what}", k + 1);
        let centre = parse_satellite_name(t[0])
            .map_err(|why| DataError::field(path, lineno, field("name"), why))?;
        let d_row = number(path, lineno, &field("dRow"), t[1])?;
        let d_col = number(path, lineno, &field("dCol"), t[2])?;
        labels.push(TileLabel {
            tile: t[0].to_string(),
            centre,
            delta: (d_row, d_col),
            offset: Enu::new(-d_col * mpp, -d_row * mpp),
        });
    }
    let semi: [TileLabel; 3] = [labels[1].clone(), labels[2].clone(), labels[3].clone()];
    Ok(Sample {
        city: city.to_string(),
        panorama: tokens[0].to_string(),
        id,
        position,
        positive: labels.swap_remove(0),
        semi_positives: semi,
    })
}

/// A VIGOR dataset folder.
#[derive(Debug, Clone)]
pub struct Vigor {
    pub root: PathBuf,
    /// Use SliceMatch's corrected labels (`splits__corrected`).
    pub corrected: bool,
}

impl Vigor {
    pub fn new(root: impl Into<PathBuf>, corrected: bool) -> Self {
        Self {
            root: root.into(),
            corrected,
        }
    }

    fn split_file(&self, city: &str, name: &str) -> PathBuf {
        if self.corrected {
            self.root
                .join("splits__corrected")
                .join(city)
                .join(format!("{name}__corrected.txt"))
        } else {
            self.root
                .join("splits")
                .join(city)
                .join(format!("{name}.txt"))
        }
    }

    /// The satellite tiles listed for a city, with their centres.
    pub fn satellite_list(&self, city: &str) -> Result<Vec<(String, LatLon)>, DataError> {
        let path = self
            .root
            .join("splits")
            .join(city)
            .join("satellite_list.txt");
        let text = read_text(&path)?;
        lines(&text)
            .map(|(n, l)| {
                let name = l.trim();
                parse_satellite_name(name)
                    .map(|c| (name.to_string(), c))
                    .map_err(|why| DataError::field(&path, n, "satellite", why))
            })
            .collect()
    }

    /// Label lines of one split file of one city.
    pub fn labels(&self, city: &str, file: &str) -> Result<Vec<Sample>, DataError> {
        let path = self.split_file(city, file);
        let text = read_text(&path)?;
        let mut out = Vec::new();
        for (n, l) in lines(&text) {
            let lat = l
                .split(',')
                .nth(1)
                .and_then(|v| v.parse::<f64>().ok())
                .unwrap_or(0.0);
            out.push(parse_label(city, l, metres_per_pixel(city, lat), &path, n)?);
        }
        Ok(out)
    }

    /// The samples of a protocol and part, over the given cities (for the
    /// cross-area protocol the city lists are fixed by VIGOR).
    pub fn samples(
        &self,
        protocol: Protocol,
        part: Part,
        cities: &[&str],
    ) -> Result<Vec<Sample>, DataError> {
        let (cities, file): (Vec<&str>, &str) = match (protocol, part) {
            (Protocol::SameArea, Part::Train) => (cities.to_vec(), "same_area_balanced_train"),
            (Protocol::SameArea, Part::Test) => (cities.to_vec(), "same_area_balanced_test"),
            (Protocol::CrossArea, Part::Train) => {
                (vec!["NewYork", "Seattle"], "pano_label_balanced")
            }
            (Protocol::CrossArea, Part::Test) => {
                (vec!["SanFrancisco", "Chicago"], "pano_label_balanced")
            }
        };
        let mut out = Vec::new();
        for c in cities {
            out.extend(self.labels(c, file)?);
        }
        Ok(out)
    }

    pub fn panorama_path(&self, s: &Sample) -> PathBuf {
        self.root.join(&s.city).join("panorama").join(&s.panorama)
    }

    pub fn satellite_path(&self, city: &str, tile: &str) -> PathBuf {
        self.root.join(city).join("satellite").join(tile)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_with_dashes_underscores_and_negative_coordinates() {
        let (id, p) = parse_panorama_name("-aB_c-9_x,41.88,-87.63,.jpg").unwrap();
        assert_eq!(id, "-aB_c-9_x");
        assert_eq!((p.lat, p.lon), (41.88, -87.63));
        let c = parse_satellite_name("satellite_-33.8688_151.2093.png").unwrap();
        assert_eq!((c.lat, c.lon), (-33.8688, 151.2093));
        let c = parse_satellite_name("satellite_-33.8688_-70.5.png").unwrap();
        assert_eq!((c.lat, c.lon), (-33.8688, -70.5));
        assert!(parse_panorama_name("abc,41.0,-87.0.jpg").is_err());
        assert!(parse_panorama_name("abc,north,-87.0,.jpg")
            .unwrap_err()
            .contains("latitude"));
        assert!(parse_satellite_name("satellite_41.0.png").is_err());
        assert!(parse_satellite_name("satellite_95.0_1.0.png")
            .unwrap_err()
            .contains("latitude"));
    }

    #[test]
    fn label_deltas_become_metres() {
        let line = "p_1-x,41.88,-87.63,.jpg satellite_41.88_-87.63.png 10.0 -20.0 satellite_41.881_-87.63.png 1 2 satellite_41.88_-87.631.png 3 4 satellite_41.881_-87.631.png 5 6";
        let s = parse_label("Chicago", line, 0.1, Path::new("x.txt"), 7).unwrap();
        // Row 320 + 10 (south of centre), column 320 + 20 (east of centre).
        assert!(
            (s.positive.offset.x - 2.0).abs() < 1e-12 && (s.positive.offset.y + 1.0).abs() < 1e-12
        );
        assert_eq!(s.semi_positives[2].delta, (5.0, 6.0));
        let err = parse_label(
            "Chicago",
            &line.replace(" 1 2 ", " 1 two "),
            0.1,
            Path::new("x.txt"),
            7,
        )
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("x.txt:7") && err.contains("tile 2 dCol") && err.contains("two"),
            "{err}"
        );
        let err = parse_label("Chicago", "a b c", 0.1, Path::new("x.txt"), 3)
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("x.txt:3") && err.contains("13 tokens"),
            "{err}"
        );
    }
}
