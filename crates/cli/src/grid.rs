use anyhow::{bail, Context, Result};
use clap::Args;
use rewag_geo::{Enu, LatLon, SearchArea, TileGrid, Tiling};
use rewag_world::export::write_atomic;
use serde_json::json;
use std::path::PathBuf;

/// How the search area is given on the command line.
#[derive(Args, Debug)]
pub struct AreaArgs {
    /// Centre of the area and origin of its ENU frame, "LAT,LON" in degrees.
    #[arg(
        long,
        value_name = "LAT,LON",
        allow_hyphen_values = true,
        conflicts_with = "bbox"
    )]
    origin: Option<String>,
    /// Area size east × north in metres, "WIDTH,HEIGHT" (with --origin).
    #[arg(long, value_name = "W,H", default_value = "4000,4000")]
    extent: String,
    /// Or a bounding box "SOUTH,WEST,NORTH,EAST" in degrees.
    #[arg(long, value_name = "S,W,N,E", allow_hyphen_values = true)]
    bbox: Option<String>,
    /// Tile side in metres (default: the one the model was trained on, or
    /// the paper's 60 m).
    #[arg(long, value_name = "METRES")]
    tile_side: Option<f64>,
    /// Distance between tile centres in metres (default: the model's, or
    /// the tile side, no overlap). Half the side makes neighbouring tiles
    /// overlap by half, so every point is within a quarter tile of its
    /// tile's centre, at four times the tiles.
    #[arg(long, value_name = "METRES")]
    tile_stride: Option<f64>,
}

pub fn numbers<const N: usize>(flag: &str, text: &str) -> Result<[f64; N]> {
    let parts: Vec<&str> = text.split(',').map(str::trim).collect();
    if parts.len() != N {
        bail!("--{flag} wants {N} comma-separated numbers, got {text:?}");
    }
    let mut out = [0.0; N];
    for (k, p) in parts.iter().enumerate() {
        out[k] = p
            .parse()
            .with_context(|| format!("--{flag}: value {} ({p:?}) is not a number", k + 1))?;
    }
    Ok(out)
}

pub fn latlon(flag: &str, text: &str) -> Result<LatLon> {
    let [lat, lon] = numbers::<2>(flag, text)?;
    LatLon::new(lat, lon).with_context(|| format!("--{flag} {text}"))
}

impl AreaArgs {
    /// The tiles asked for, for a model trained on `trained` tiles (`None`:
    /// a model file that does not say, or no model): [`Tiling::asked`].
    pub fn tiling(&self, trained: Option<Tiling>) -> Result<Tiling> {
        Tiling::asked(self.tile_side, self.tile_stride, trained)
            .context("--tile-side / --tile-stride")
    }

    /// Whether an area was given at all.
    pub fn given(&self) -> bool {
        self.origin.is_some() || self.bbox.is_some()
    }

    /// The grid over the area given, of tiles for a model trained on
    /// `trained` ([`Self::tiling`]).
    pub fn grid(&self, trained: Option<Tiling>) -> Result<TileGrid> {
        let area = match (&self.origin, &self.bbox) {
            (_, Some(b)) => {
                let [s, w, n, e] = numbers::<4>("bbox", b)?;
                SearchArea::from_bbox(s, w, n, e).context("--bbox")?
            }
            (Some(o), None) => {
                let [w, h] = numbers::<2>("extent", &self.extent)?;
                SearchArea::around(latlon("origin", o)?, w, h).context("--extent")?
            }
            (None, None) => {
                bail!("give the search area with --origin LAT,LON [--extent W,H] or --bbox S,W,N,E")
            }
        };
        Ok(TileGrid::with_tiling(area, self.tiling(trained)?)?)
    }
}

#[derive(Args, Debug)]
pub struct GridArgs {
    #[command(flatten)]
    area: AreaArgs,
    /// Write every tile as a GeoJSON polygon with its column, row and index.
    #[arg(long, value_name = "FILE")]
    geojson: Option<PathBuf>,
}

pub fn run(args: GridArgs) -> Result<()> {
    let grid = args.area.grid(None)?;
    let (sw, ne) = grid.bounds();
    let f = grid.frame();
    let corner = |p: Enu| f.to_latlon(p);
    println!("origin      {:.7}, {:.7}", f.origin().lat, f.origin().lon);
    println!("tile side   {} m", grid.tile_side());
    if grid.stride() != grid.tile_side() {
        println!("stride      {} m (tiles overlap)", grid.stride());
    }
    println!(
        "tiles       {} × {} = {}",
        grid.cols(),
        grid.rows(),
        grid.len()
    );
    println!(
        "extent      {:.1} m × {:.1} m ({:.2} km²)",
        ne.x - sw.x,
        ne.y - sw.y,
        (ne.x - sw.x) * (ne.y - sw.y) / 1e6
    );
    let (a, b) = (corner(Enu::new(sw.x, ne.y)), corner(Enu::new(ne.x, sw.y)));
    println!("north-west  {:.7}, {:.7}", a.lat, a.lon);
    println!("south-east  {:.7}, {:.7}", b.lat, b.lon);
    if let Some(path) = args.geojson {
        let t = grid.tile_side() / 2.0;
        let features: Vec<_> = grid
            .tiles()
            .map(|tile| {
                let c = grid.centre(tile);
                let ring: Vec<_> = [(-t, t), (t, t), (t, -t), (-t, -t), (-t, t)]
                    .iter()
                    .map(|(dx, dy)| {
                        let p = corner(Enu::new(c.x + dx, c.y + dy));
                        [p.lon, p.lat]
                    })
                    .collect();
                json!({
                    "type": "Feature",
                    "properties": {"col": tile.col, "row": tile.row, "index": grid.index(tile)},
                    "geometry": {"type": "Polygon", "coordinates": [ring]},
                })
            })
            .collect();
        let doc = json!({"type": "FeatureCollection", "features": features});
        write_atomic(&path, serde_json::to_string(&doc)?.as_bytes())?;
        println!("wrote       {}", path.display());
    }
    Ok(())
}

#[derive(Args, Debug)]
pub struct LocateArgs {
    #[command(flatten)]
    area: AreaArgs,
    /// The point to locate, "LAT,LON".
    #[arg(long, value_name = "LAT,LON", allow_hyphen_values = true)]
    point: String,
}

pub fn locate(args: LocateArgs) -> Result<()> {
    let grid = args.area.grid(None)?;
    let p = latlon("point", &args.point)?;
    let enu = grid.frame().to_enu(p);
    println!("enu         {:.3} m east, {:.3} m north", enu.x, enu.y);
    match grid.locate(enu) {
        Some(loc) => {
            let c = grid.centre_latlon(loc.tile);
            println!(
                "tile        col {}, row {} (index {})",
                loc.tile.col,
                loc.tile.row,
                grid.index(loc.tile).unwrap_or(0)
            );
            println!(
                "offset      dx {:+.4}, dy {:+.4} (tile sides)",
                loc.offset.dx, loc.offset.dy
            );
            println!("tile centre {:.7}, {:.7}", c.lat, c.lon);
            Ok(())
        }
        None => bail!(
            "{}, {} is outside the grid ({} × {} tiles)",
            p.lat,
            p.lon,
            grid.cols(),
            grid.rows()
        ),
    }
}
