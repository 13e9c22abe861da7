//! `rewag build-db`: tile descriptors of a search area for one model.

use crate::source::SourceArgs;
use anyhow::{bail, Context, Result};
use burn::tensor::Device;
use clap::Args;
use rewag_db::{build, BuildOptions, Database, Progress};
use rewag_geo::TileGrid;
use rewag_net::Model;
use std::path::{Path, PathBuf};
use std::time::Instant;

#[derive(Args, Debug)]
pub struct BuildDbArgs {
    /// The model file (e.g. models/synthetic-bins16-120m.safetensors).
    #[arg(long)]
    model: PathBuf,
    /// The database file to write (safetensors).
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    source: SourceArgs,
    /// Tile resolution, pixels (default: the model's satellite input).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=8192))]
    tile_px: Option<u32>,
    /// Tiles per batch (and per resumable piece), at least 1.
    #[arg(long, default_value_t = 64, value_parser = crate::args::count)]
    batch: usize,
}

pub fn load_model(path: &Path) -> Result<Model> {
    Model::load(path, None, &Device::flex())
        .with_context(|| format!("loading the model {}", path.display()))
}

/// Prints build progress to stderr, about every 5%.
pub fn progress_printer(what: &str) -> impl FnMut(Progress) + '_ {
    let start = Instant::now();
    let mut last = usize::MAX;
    move |p: Progress| {
        let pct = (100 * p.done).checked_div(p.total).unwrap_or(100);
        if p.done == p.resumed && p.resumed > 0 && last == usize::MAX {
            eprintln!(
                "{what}: resuming an interrupted build, {} of {} tiles done",
                p.resumed, p.total
            );
        }
        if last == usize::MAX || pct / 5 != last / 5 || p.done == p.total {
            let rate = (p.done - p.resumed) as f64 / start.elapsed().as_secs_f64().max(1e-9);
            // No rate yet on the first line: no ETA rather than a huge one.
            let eta = if p.done > p.resumed {
                format!("ETA {:.0} s", (p.total - p.done) as f64 / rate)
            } else {
                "ETA –".to_string()
            };
            eprintln!(
                "{what}: {:>6}/{} tiles ({pct:>3}%)  {rate:.0} tiles/s  {eta}",
                p.done, p.total
            );
            last = pct;
        }
    }
}

/// Builds the database of `grid` from `source` with `model`.
pub fn build_db(
    out: &Path,
    model: &Model,
    source: &mut dyn rewag_data::sources::SatelliteSource,
    grid: TileGrid,
    tile_px: Option<u32>,
    batch: usize,
) -> Result<Database> {
    let tile_px = tile_px.unwrap_or(model.config.tile_px());
    build(
        out,
        model,
        source,
        grid,
        BuildOptions { tile_px, batch },
        progress_printer("build-db"),
    )
    .with_context(|| format!("building {}", out.display()))
}

/// Refuses a source that covers no tile of the area (every tile would be
/// blank, and blank tiles give identical descriptors that match nothing);
/// warns with the counts when some tiles are blank or partly so.
fn check_coverage(c: &rewag_data::sources::Coverage, source: &str) -> Result<()> {
    let known = c.full + c.partial + c.none;
    if known > 0 && c.full + c.partial == 0 {
        bail!(
            "{source} covers none of the {known} tiles of the area: check the area \
             (--origin with --extent, or --bbox) against the raster's extent"
        );
    }
    if c.partial + c.none > 0 {
        eprintln!(
            "warning: {} of {known} tiles lie outside the imagery ({} partly, {} wholly): \
             those covered less than half are recorded as without imagery, and `localize` \
             learns nothing from a particle there",
            c.partial + c.none,
            c.partial,
            c.none
        );
    }
    Ok(())
}

pub fn run(a: BuildDbArgs) -> Result<()> {
    crate::args::writable_file(&a.out)?;
    let model = load_model(&a.model)?;
    let city = a.source.city.build()?;
    let grid = a.source.grid(city.as_ref(), model.tiling)?;
    let mut source = a.source.open(city.as_ref())?;
    eprintln!(
        "build-db: {} × {} tiles of {} m every {} m from {}",
        grid.cols(),
        grid.rows(),
        grid.tile_side(),
        grid.stride(),
        source.describe()
    );
    check_coverage(
        &rewag_data::sources::coverage(source.as_ref(), &grid),
        &source.describe(),
    )?;
    let db = build_db(&a.out, &model, source.as_mut(), grid, a.tile_px, a.batch)?;
    println!(
        "wrote {}: {} tiles × {} floats, model {}",
        a.out.display(),
        db.len(),
        db.meta().dim,
        db.meta().model_hash
    );
    Ok(())
}
