//! Where satellite imagery comes from, as the command line names it: the
//! synthetic city, a VIGOR tile folder, an XYZ tree or a GeoTIFF.

use crate::grid::AreaArgs;
use anyhow::{bail, Context, Result};
use clap::Args;
pub use rewag_data::sources::CitySource;
use rewag_data::sources::{GeoTiffSource, SatelliteSource, VigorTiles, XyzTiles};
use rewag_geo::{TileGrid, Tiling};
use rewag_world::{City, CityConfig, Style};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct CityArgs {
    /// Synthetic city seed.
    #[arg(long, value_name = "SEED")]
    pub city: Option<u64>,
    /// Layout of the synthetic city: grid or organic.
    #[arg(long, default_value = "grid")]
    pub style: Style,
    /// Side of the synthetic city, kilometres.
    #[arg(long, default_value_t = 3.0)]
    pub size_km: f64,
}

impl CityArgs {
    pub fn build(&self) -> Result<Option<City>> {
        self.city
            .map(|seed| {
                City::new(CityConfig {
                    seed,
                    style: self.style,
                    size: self.size_km * 1000.0,
                    origin: None,
                })
                .context("building the synthetic city")
            })
            .transpose()
    }
}

#[derive(Args, Debug)]
pub struct SourceArgs {
    #[command(flatten)]
    pub city: CityArgs,
    /// A VIGOR city's satellite folder (satellite_<lat>_<lon>.png tiles).
    #[arg(long, value_name = "DIR")]
    pub vigor: Option<PathBuf>,
    /// An XYZ tile tree DIR/z/x/y.png.
    #[arg(long, value_name = "DIR")]
    pub xyz: Option<PathBuf>,
    /// Zoom level of the XYZ tree to read.
    #[arg(long, default_value_t = 19)]
    pub zoom: u32,
    /// A GeoTIFF orthophoto (EPSG:3857, EPSG:4326 or UTM).
    #[arg(long, value_name = "FILE")]
    pub geotiff: Option<PathBuf>,
    #[command(flatten)]
    pub area: AreaArgs,
}

impl SourceArgs {
    /// The tile grid for a model trained on `trained` tiles: the whole
    /// synthetic city, or the area given.
    pub fn grid(&self, city: Option<&City>, trained: Option<Tiling>) -> Result<TileGrid> {
        match city {
            Some(c) if !self.area.given() => Ok(TileGrid::with_tiling(
                *c.area(),
                self.area.tiling(trained)?,
            )?),
            Some(_) => bail!(
                "a synthetic city's database covers the whole city: leave out --origin/--bbox"
            ),
            None => self.area.grid(trained),
        }
    }

    /// The one source given (a synthetic city must be built by the caller,
    /// since the source borrows it).
    pub fn open<'a>(&self, city: Option<&'a City>) -> Result<Box<dyn SatelliteSource + 'a>> {
        let given = [
            city.is_some(),
            self.vigor.is_some(),
            self.xyz.is_some(),
            self.geotiff.is_some(),
        ]
        .into_iter()
        .filter(|&g| g)
        .count();
        if given != 1 {
            bail!("give exactly one satellite source: --city SEED, --vigor DIR, --xyz DIR or --geotiff FILE");
        }
        Ok(if let Some(city) = city {
            Box::new(CitySource { city })
        } else if let Some(d) = &self.vigor {
            Box::new(VigorTiles::open(d)?)
        } else if let Some(d) = &self.xyz {
            Box::new(XyzTiles::open(d, self.zoom)?)
        } else {
            let f = self.geotiff.as_ref().expect("counted above");
            Box::new(GeoTiffSource {
                tiff: rewag_data::geotiff::GeoTiff::open(f)?,
            })
        })
    }
}
