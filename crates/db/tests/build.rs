//! The database: what it holds equals the model run on the source's tiles;
//! an interrupted build resumes into the same bytes; other models and
//! damaged files are refused with errors, not panics.

use burn::tensor::Device;
use image::RgbImage;
use rewag_data::sources::SatelliteSource;
use rewag_data::DataError;
use rewag_db::{build, BuildOptions, Database, DbError};
use rewag_geo::{Enu, SearchArea, TileGrid, TileId, Tiling};
use rewag_net::{preprocess, Model, NetConfig};
use rewag_world::{City, CityConfig, Condition, Style};

struct CityTiles<'a> {
    city: &'a City,
    /// Fail once this many tiles have been served (a build cut short).
    fail_after: Option<usize>,
    served: usize,
}

impl<'a> CityTiles<'a> {
    fn whole(city: &'a City) -> Self {
        Self {
            city,
            fail_after: None,
            served: 0,
        }
    }

    fn cut_after(city: &'a City, tiles: usize) -> Self {
        Self {
            fail_after: Some(tiles),
            ..Self::whole(city)
        }
    }
}

/// Builds (or finishes) `path` from the whole source: how many tiles the
/// build found finished, and how many it had to render.
fn finish(path: &std::path::Path, model: &Model, city: &City, grid: TileGrid) -> (usize, usize) {
    let mut resumed = None;
    let mut source = CityTiles::whole(city);
    build(path, model, &mut source, grid, OPTIONS, |p| {
        resumed.get_or_insert(p.resumed);
    })
    .unwrap();
    (resumed.unwrap(), source.served)
}

impl SatelliteSource for CityTiles<'_> {
    fn describe(&self) -> String {
        format!("test city {}", self.city.config().seed)
    }
    fn tile(&mut self, grid: &TileGrid, tile: TileId, px: u32) -> Result<RgbImage, DataError> {
        if self.fail_after.is_some_and(|n| self.served >= n) {
            return Err(DataError::file(
                std::path::Path::new("tiles"),
                "interrupted".to_string(),
            ));
        }
        self.served += 1;
        Ok(self.city.tile(grid, tile, px, Condition::Sunny))
    }
}

fn setup() -> (City, TileGrid, Model) {
    let city = City::new(CityConfig {
        seed: 5,
        style: Style::Grid,
        size: 900.0,
        origin: None,
    })
    .unwrap();
    let area = SearchArea::in_frame(*city.frame(), Enu::new(-300.0, -240.0), 600.0, 420.0).unwrap();
    let grid = TileGrid::new(area, 60.0).unwrap();
    let model = Model::new(NetConfig::tiny(), &Device::flex(), 9).unwrap();
    (city, grid, model)
}

const OPTIONS: BuildOptions = BuildOptions {
    tile_px: 32,
    batch: 16,
};

#[test]
fn descriptors_are_the_models_on_the_sources_tiles() {
    let (city, grid, model) = setup();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db.safetensors");
    let mut seen = Vec::new();
    let mut source = CityTiles::whole(&city);
    let db = build(&path, &model, &mut source, grid, OPTIONS, |p| {
        seen.push(p.done)
    })
    .unwrap();
    assert_eq!(db.len(), 70);
    assert_eq!(db.meta().dim, model.config.descriptor_dim());
    assert_eq!(db.meta().model_hash, model.hash());
    assert_eq!(db.meta().grid, grid);
    assert_eq!(seen.first(), Some(&0));
    assert_eq!(seen.last(), Some(&70));
    assert!(seen.windows(2).all(|w| w[0] < w[1]));
    db.check_model(&model).unwrap();

    // Reopened from disk, tile by tile equal to the model on that tile.
    let db = Database::open(&path).unwrap();
    for index in [0usize, 17, 69] {
        let tile = grid.tile(index).unwrap();
        let img = city.tile(&grid, tile, 32, Condition::Sunny);
        let d = model.satellite(preprocess::batch(
            &[&img],
            model.config.sat_size,
            model.config.normalization,
            &model.device,
        ));
        let want = d.into_data();
        let want = want.as_slice::<f32>().unwrap();
        let got = db.descriptor(index).unwrap();
        let worst = want
            .iter()
            .zip(got)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst < 1e-5, "tile {index}: differs by {worst}");
        let norm: f32 = got.iter().map(|v| v * v).sum::<f32>().sqrt();
        assert!((norm - 1.0).abs() < 1e-4, "descriptors are unit vectors");
    }
    assert!(db.descriptor(70).is_none());

    // Another model is refused, naming both hashes.
    let other = Model::new(NetConfig::tiny(), &Device::flex(), 10).unwrap();
    match db.check_model(&other) {
        Err(DbError::OtherModel {
            built_by, model, ..
        }) => {
            assert_eq!(built_by, db.meta().model_hash);
            assert_eq!(model, other.hash());
        }
        other => panic!("expected OtherModel, got {:?}", other.err()),
    }
}

#[test]
fn tiles_of_a_side_the_model_was_not_trained_on_are_refused() {
    let (city, grid, mut model) = setup();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db.safetensors");
    let mut source = CityTiles::whole(&city);
    model.tiling = Some(Tiling::new(120.0, 60.0).unwrap());
    let err = build(&path, &model, &mut source, grid, OPTIONS, |_| {})
        .err()
        .unwrap();
    assert!(
        matches!(err, DbError::OtherTileSide { tile_side, trained, .. } if tile_side == 60.0 && trained == 120.0),
        "{err}"
    );
    assert!(
        !path.exists() && source.served == 0,
        "refused before any tile"
    );
    // On its own side it builds, and opening checks the side again.
    let wide = TileGrid::with_tiling(*grid.area(), model.tiling.unwrap()).unwrap();
    let db = build(&path, &model, &mut source, wide, OPTIONS, |_| {}).unwrap();
    assert!(db.check_model(&model).is_ok());
    model.tiling = Some(Tiling::new(90.0, 60.0).unwrap());
    assert!(matches!(
        db.check_model(&model),
        Err(DbError::OtherTileSide { trained, .. }) if trained == 90.0
    ));
}

#[test]
fn an_interrupted_build_resumes_to_the_same_bytes() {
    let (city, grid, model) = setup();
    let dir = tempfile::tempdir().unwrap();
    let whole = dir.path().join("whole.safetensors");
    let mut source = CityTiles::whole(&city);
    build(&whole, &model, &mut source, grid, OPTIONS, |_| {}).unwrap();

    let cut = dir.path().join("cut.safetensors");
    let mut failing = CityTiles::cut_after(&city, 40);
    let err = build(&cut, &model, &mut failing, grid, OPTIONS, |_| {})
        .err()
        .unwrap();
    assert!(err.to_string().contains("interrupted"), "{err}");
    assert!(!cut.exists());
    // Two whole batches of 16 were kept; the third is redone.
    let (resumed, served) = finish(&cut, &model, &city, grid);
    assert_eq!(resumed, 32);
    assert_eq!(served, 70 - 32);
    assert!(std::fs::read(&whole).unwrap() == std::fs::read(&cut).unwrap());
    assert!(
        !dir.path().join("cut.safetensors.partial").exists(),
        "the partial folder is removed"
    );

    // A partial build of another model is not silently mixed in.
    let other = Model::new(NetConfig::tiny(), &Device::flex(), 11).unwrap();
    let mut failing = CityTiles::cut_after(&city, 20);
    let third = dir.path().join("third.safetensors");
    assert!(build(&third, &model, &mut failing, grid, OPTIONS, |_| {}).is_err());
    let mut source = CityTiles::whole(&city);
    match build(&third, &other, &mut source, grid, OPTIONS, |_| {}) {
        Err(DbError::OtherPartial { found, .. }) => assert!(found.contains(&model.hash())),
        r => panic!("expected OtherPartial, got {:?}", r.err()),
    }
}

#[test]
fn damaged_files_are_errors() {
    let dir = tempfile::tempdir().unwrap();
    let missing = Database::open(&dir.path().join("nope.safetensors"))
        .err()
        .unwrap();
    assert!(
        missing.to_string().contains("nope.safetensors"),
        "{missing}"
    );

    let (city, grid, model) = setup();
    let path = dir.path().join("db.safetensors");
    let mut source = CityTiles::whole(&city);
    build(&path, &model, &mut source, grid, OPTIONS, |_| {}).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    for (name, damaged) in [
        ("short", bytes[..4].to_vec()),
        ("truncated", bytes[..bytes.len() - 100].to_vec()),
        ("huge header", {
            let mut b = bytes.clone();
            b[..8].copy_from_slice(&u64::MAX.to_le_bytes());
            b
        }),
        ("not json", {
            let mut b = bytes.clone();
            b[8] = b'#';
            b
        }),
        // Issue #22: random bytes over part of the descriptor block were
        // accepted, as were non-finite descriptors.
        ("random descriptor bytes", {
            let mut b = bytes.clone();
            let n = b.len();
            let mut x = 0x9e37_79b9_7f4a_7c15u64;
            for v in &mut b[n - 4000..n - 3000] {
                x ^= x << 13;
                x ^= x >> 7;
                x ^= x << 17;
                *v = x as u8;
            }
            b
        }),
        ("a NaN descriptor", {
            let mut b = bytes.clone();
            let n = b.len();
            b[n - 8..n - 4].copy_from_slice(&f32::NAN.to_le_bytes());
            b
        }),
    ] {
        let p = dir.path().join(format!("{name}.safetensors"));
        std::fs::write(&p, damaged).unwrap();
        let e = Database::open(&p)
            .err()
            .unwrap_or_else(|| panic!("{name} opened"));
        assert!(
            e.to_string().contains(&p.display().to_string()),
            "{name}: {e}"
        );
    }
    // A finished batch damaged while the build was interrupted is computed
    // again, not assembled into the database.
    let (cut, whole) = (dir.path().join("cut.safetensors"), path.clone());
    let mut failing = CityTiles::cut_after(&city, 40);
    assert!(build(&cut, &model, &mut failing, grid, OPTIONS, |_| {}).is_err());
    let partial = dir.path().join("cut.safetensors.partial");
    let first = partial.join("batch-0000000.f32");
    let len = std::fs::metadata(&first).unwrap().len() as usize;
    std::fs::write(&first, vec![0x41u8; len]).unwrap(); // random-looking, right size
    let second = partial.join("batch-0000001.f32");
    let half = std::fs::read(&second).unwrap()[..len / 2].to_vec();
    std::fs::write(&second, half).unwrap(); // truncated
    let (resumed, _) = finish(&cut, &model, &city, grid);
    assert_eq!(resumed, 0, "the damaged batches were trusted");
    assert!(std::fs::read(&whole).unwrap() == std::fs::read(&cut).unwrap());

    // Two sound batches swapped (each whole, of the right size, with unit
    // descriptors): their checksums name their places, so both are redone.
    std::fs::remove_file(&cut).unwrap();
    let mut failing = CityTiles::cut_after(&city, 40);
    assert!(build(&cut, &model, &mut failing, grid, OPTIONS, |_| {}).is_err());
    let (a, b) = (
        std::fs::read(&first).unwrap(),
        std::fs::read(&second).unwrap(),
    );
    std::fs::write(&first, b).unwrap();
    std::fs::write(&second, a).unwrap();
    let (resumed, _) = finish(&cut, &model, &city, grid);
    assert_eq!(resumed, 0, "swapped batches were trusted");
    assert!(std::fs::read(&whole).unwrap() == std::fs::read(&cut).unwrap());

    // A model file is not a database.
    let m = dir.path().join("model.safetensors");
    model.save(&m).unwrap();
    let e = Database::open(&m).err().unwrap();
    assert!(e.to_string().contains("rewag.db"), "{e}");
}

/// Two builds of one output at once: the second is refused while the first
/// holds the partial folder's lock, and nothing of the first is touched.
#[test]
fn a_second_build_of_the_same_output_is_refused_while_one_runs() {
    let (city, grid, model) = setup();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db.safetensors");
    let mut failing = CityTiles::cut_after(&city, 20);
    assert!(build(&path, &model, &mut failing, grid, OPTIONS, |_| {}).is_err());
    let lock_path = dir.path().join("db.safetensors.partial/lock");
    let held = std::fs::File::open(&lock_path).unwrap();
    held.lock().unwrap();
    let mut source = CityTiles::whole(&city);
    match build(&path, &model, &mut source, grid, OPTIONS, |_| {}) {
        Err(DbError::Busy { lock, .. }) => assert!(lock.ends_with("lock"), "{lock}"),
        r => panic!("expected Busy, got {:?}", r.err()),
    }
    assert_eq!(source.served, 0, "the refused build rendered tiles");
    assert!(!path.exists());
    held.unlock().unwrap();
    let (resumed, _) = finish(&path, &model, &city, grid);
    assert_eq!(resumed, 16, "the first build's batch was kept");
}

/// A source whose imagery misses the westmost column of tiles.
struct WestBlank<'a>(CityTiles<'a>);

impl SatelliteSource for WestBlank<'_> {
    fn describe(&self) -> String {
        self.0.describe()
    }
    fn tile(&mut self, grid: &TileGrid, tile: TileId, px: u32) -> Result<RgbImage, DataError> {
        if tile.col == 0 {
            return Ok(RgbImage::new(px, px));
        }
        self.0.tile(grid, tile, px)
    }
    fn coverage(&self, _grid: &TileGrid, tile: TileId) -> Option<f64> {
        Some(if tile.col == 0 { 0.2 } else { 1.0 })
    }
}

/// Tiles the imagery does not cover are recorded in the database (#22), and
/// a source that covers everything leaves the file as it was.
#[test]
fn tiles_without_imagery_are_recorded() {
    let (city, grid, model) = setup();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db.safetensors");
    let mut source = WestBlank(CityTiles::whole(&city));
    build(&path, &model, &mut source, grid, OPTIONS, |_| {}).unwrap();
    let db = Database::open(&path).unwrap();
    assert_eq!(db.meta().blank.len(), grid.rows() as usize);
    for (i, t) in grid.tiles().enumerate() {
        assert_eq!(db.has_imagery(i), t.col != 0, "tile {t:?}");
    }
    let whole = dir.path().join("whole.safetensors");
    let db = build(
        &whole,
        &model,
        &mut CityTiles::whole(&city),
        grid,
        OPTIONS,
        |_| {},
    )
    .unwrap();
    assert!(db.meta().blank.is_empty() && (0..db.len()).all(|i| db.has_imagery(i)));
    let text = String::from_utf8_lossy(&std::fs::read(&whole).unwrap()[..2000]).to_string();
    assert!(
        !text.contains("blank"),
        "a fully covered database names blank tiles"
    );
}

/// A model with heading bins: each tile is described once per turn (the
/// source's turned tiles), a turned build resumes as a plain one does, and
/// a source that cannot turn its imagery is refused by name.
#[test]
fn a_heading_bins_model_stores_each_tile_in_every_turn() {
    let (city, grid, _) = setup();
    let model = Model::new(
        NetConfig {
            heading_bins: 4,
            ..NetConfig::tiny()
        },
        &Device::flex(),
        9,
    )
    .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("db.safetensors");
    let mut source = rewag_data::sources::CitySource { city: &city };
    let db = build(&path, &model, &mut source, grid, OPTIONS, |_| {}).unwrap();
    assert_eq!(db.meta().turns, 4);
    assert_eq!(db.meta().rows(), 280);
    let db = Database::open(&path).unwrap();
    let ups = [0.0, 1.0, 2.0, 3.0].map(|k| k * std::f64::consts::FRAC_PI_2);
    for index in [0usize, 33, 69] {
        let centre = grid.centre(grid.tile(index).unwrap());
        let turns = city.squares_turned(centre, 60.0, 32, &ups, Condition::Sunny);
        for (k, img) in turns.iter().enumerate() {
            let want = model.tile_descriptors(&[img]);
            let got = db.row(index * 4 + k).unwrap();
            let worst = want
                .iter()
                .zip(got)
                .map(|(a, b)| (a - b).abs())
                .fold(0.0f32, f32::max);
            assert!(worst < 1e-5, "tile {index} turn {k}: differs by {worst}");
        }
        assert_eq!(db.descriptor(index), db.row(index * 4), "turn 0 first");
        // A quarter turn is another image, so another descriptor.
        assert_ne!(db.row(index * 4), db.row(index * 4 + 1));
    }
    assert!(db.row(280).is_none());

    // The test source has no turned imagery: refused, naming why.
    let other = dir.path().join("other.safetensors");
    let err = build(
        &other,
        &model,
        &mut CityTiles::whole(&city),
        grid,
        OPTIONS,
        |_| {},
    )
    .err()
    .expect("a source that cannot turn is refused");
    assert!(err.to_string().contains("cannot be turned"), "{err}");
}

/// A damaged descriptor is named by its tile (and, with heading bins, its
/// turn), not by its row: "tile 1599" of a 100-tile database misled.
#[test]
fn an_unsound_descriptor_names_its_tile_and_turn() {
    let unit = [1.0f32, 0.0];
    let mut values: Vec<f32> = unit.repeat(5);
    values[7] = 3.0; // row 3: length √10
    let one = rewag_db::unsound_descriptor(&values, 2, 1, 0).unwrap();
    assert!(
        one.starts_with("tile 3: descriptor of length 3.1623"),
        "{one}"
    );
    let turned = rewag_db::unsound_descriptor(&values, 2, 2, 0).unwrap();
    assert!(turned.starts_with("tile 1, turn 1:"), "{turned}");
    // A chunk that starts at row 4 (tile 2, turn 0) counts from there.
    values[9] = f32::NAN;
    let later = rewag_db::unsound_descriptor(&values[8..], 2, 2, 4).unwrap();
    assert!(
        later.starts_with("tile 2, turn 0: descriptor holds NaN"),
        "{later}"
    );
    assert_eq!(rewag_db::unsound_descriptor(&unit.repeat(3), 2, 4, 0), None);
}
