//! Cities no model trained on, with the grid of all their tiles: where
//! retrieval is measured (by default a 2 km organic city) and σ calibrated
//! (the validation city).

use anyhow::{Context, Result};
use rand::SeedableRng;
use rewag_geo::{Enu, TileGrid, Tiling};
use rewag_net::Model;
use rewag_train::eval::Recall;
use rewag_world::{City, CityConfig, Condition, Style};

pub struct HeldOutCity {
    pub city: City,
    pub grid: TileGrid,
}

impl HeldOutCity {
    /// The city's tiles as `tiling` lays them.
    pub fn new(seed: u64, style: Style, size: f64, tiling: Tiling) -> Result<Self> {
        let city = City::new(CityConfig {
            seed,
            style,
            size,
            origin: None,
        })?;
        let grid = TileGrid::with_tiling(*city.area(), tiling)?;
        Ok(Self { city, grid })
    }

    /// `model`'s descriptors of every tile.
    pub fn tiles(&self, model: &Model) -> Vec<f32> {
        let px = model.config.tile_px();
        rewag_train::eval::tile_descriptors(model, &self.city, &self.grid, px, 64)
    }

    /// Retrieval of `queries` road views at the model's view size, at
    /// (FOV, condition, offsets: the pose-aware offset grid's side, see
    /// `rewag_train::eval`), drawn from `seed`.
    pub fn recall(
        &self,
        model: &Model,
        tiles: &[f32],
        queries: usize,
        (fov, condition, offsets): (f64, Condition, usize),
        seed: u64,
    ) -> Recall {
        let [h, w] = model.config.ground_size;
        rewag_train::eval::recall(
            model,
            &self.city,
            &self.grid,
            tiles,
            queries,
            fov,
            [w as u32, h as u32],
            condition,
            offsets,
            &mut rand_pcg::Pcg64Mcg::seed_from_u64(seed),
        )
    }

    /// As [`recall`](Self::recall), of views at the given poses (position,
    /// camera heading): e.g. [`drive_poses`](Self::drive_poses).
    pub fn recall_at(
        &self,
        model: &Model,
        tiles: &[f32],
        poses: &[(Enu, f64)],
        (fov, condition, offsets): (f64, Condition, usize),
    ) -> Recall {
        let [h, w] = model.config.ground_size;
        rewag_train::eval::recall_at(
            model,
            &self.city,
            &self.grid,
            tiles,
            poses.iter().copied(),
            fov,
            [w as u32, h as u32],
            condition,
            offsets,
        )
    }

    /// The first `views` frame poses (position, camera heading) of drives
    /// through the city as `rewag eval` drives them (200 frames 30 m apart,
    /// the camera looking ahead; drive seeds 1000, 1001, …): views that
    /// look along their road, as a localizer's frames do, where
    /// [`recall`](Self::recall)'s look any way.
    pub fn drive_poses(&self, views: usize) -> Result<Vec<(Enu, f64)>> {
        let mut poses = Vec::with_capacity(views);
        for seed in 1000u64.. {
            if poses.len() >= views {
                break;
            }
            let spec = crate::DriveSpec::synthetic(seed, 200, 90.0, Condition::Sunny, 0.0);
            let drive = spec.drive(&self.city)?;
            poses.extend(
                drive
                    .frames
                    .iter()
                    .map(|f| (f.truth.position, f.camera_heading))
                    .take(views - poses.len()),
            );
        }
        Ok(poses)
    }
}

/// A model's measurement noise in similarity units: the RMS gap between
/// the best tile's score and the true tile's at the true pose, over
/// `views` road views of the validation city (organic, seed 202, 2 km; no
/// test city) at `fov` and `condition`, on tiles as `tiling` lays them
/// (the model's, [`tiling_for`]) — the tiles of the database the σ will be
/// used with.
pub fn measurement_noise(
    model: &Model,
    (fov, condition): (f64, Condition),
    tiling: Tiling,
    views: usize,
) -> Result<f64> {
    let val = HeldOutCity::new(202, Style::Organic, 2000.0, tiling)?;
    let tiles = val.tiles(model);
    Ok(val
        .recall(
            model,
            &tiles,
            views,
            (fov, condition, rewag_train::eval::ISSUE_OFFSETS),
            202,
        )
        .gap)
}

/// The tiles `model` is measured and localizes on: its own side (the one it
/// was trained on; `side` only for a model file that does not say),
/// centred every `stride` metres or as it was trained ([`Tiling::asked`]).
pub fn tiling_for(model: &Model, side: Option<f64>, stride: Option<f64>) -> Result<Tiling> {
    Tiling::asked(side, stride, model.tiling).context("the tile side / tile stride")
}
