//! A synthetic drive as the localizer sees it: the city's route with the
//! paper's noise, each frame rendered at the model's view size.

use rewag_geo::Odometry;
use rewag_localize::{Compass, FrameInput};
use rewag_net::Model;
use rewag_world::{Camera, City, Condition, Drive, DriveConfig, WorldError};

/// The simulated compass noise of a synthetic drive when none is given
/// (1% of a turn, the paper's), degrees.
pub const DEFAULT_COMPASS_DEG: f64 = 3.6;

/// How a synthetic drive is driven and filmed.
#[derive(Debug, Clone, PartialEq)]
pub struct DriveSpec {
    /// Route, odometry and compass noise.
    pub seed: u64,
    pub frames: usize,
    /// Metres between frames.
    pub spacing: f64,
    /// Horizontal field of view, degrees.
    pub fov: f64,
    pub condition: Condition,
    /// Camera yaw relative to the vehicle, degrees (known to the localizer).
    pub mount_yaw: f64,
    /// Odometry noise, a fraction of the displacement.
    pub odometry_sigma: f64,
    /// Simulated compass noise, degrees.
    pub compass_sigma: f64,
    /// Odometry in the vehicle's axes (forward, left, yaw) instead of east
    /// and north; `None`: the form the compass treatment needs (east/north
    /// presumes a heading, so only with a trusted compass).
    pub vehicle_odometry: Option<bool>,
}

impl DriveSpec {
    /// A drive 30 m between frames with the paper's noise (2% odometry,
    /// 3.6° compass).
    pub fn synthetic(
        seed: u64,
        frames: usize,
        fov: f64,
        condition: Condition,
        mount_yaw: f64,
    ) -> Self {
        Self {
            seed,
            frames,
            spacing: 30.0,
            fov,
            condition,
            mount_yaw,
            odometry_sigma: 0.02,
            compass_sigma: DEFAULT_COMPASS_DEG,
            vehicle_odometry: None,
        }
    }

    /// The route through `city`.
    pub fn drive(&self, city: &City) -> Result<Drive, WorldError> {
        city.drive(DriveConfig {
            seed: self.seed,
            frames: self.frames,
            spacing: self.spacing,
            odometry_sigma: self.odometry_sigma,
            compass_sigma_deg: self.compass_sigma,
            mount_yaw_deg: self.mount_yaw,
            ..DriveConfig::default()
        })
    }

    /// The camera frame of drive frame `k` as `model` sees it, with the
    /// odometry in the form `compass` needs and no heading without one.
    pub fn frame(
        &self,
        city: &City,
        drive: &Drive,
        k: usize,
        model: &Model,
        compass: Compass,
    ) -> FrameInput {
        let f = &drive.frames[k];
        let [h, w] = model.config.ground_size;
        let cam = Camera::street(
            f.truth.position,
            f.camera_heading,
            self.fov,
            w as u32,
            h as u32,
        );
        let odometry = if self.vehicle_odometry.unwrap_or(compass.per_particle()) {
            Odometry::Vehicle(f.vehicle_odometry)
        } else {
            Odometry::Enu(f.odometry)
        };
        FrameInput {
            image: rewag_net::preprocess::ground_view(
                city.view(&cam, self.condition),
                self.fov,
                &model.config,
            ),
            time: f.time,
            odometry,
            heading: (compass != Compass::Absent).then(|| f.compass + self.mount_yaw.to_radians()),
            truth: Some(f.truth.position),
        }
    }
}
