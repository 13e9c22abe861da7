//! Odometry: how the vehicle moved between two frames, either as a
//! displacement on the map or in the vehicle's own axes.
//!
//! The vehicle-frame form is a relative pose (SE(2)): the current position
//! expressed in the vehicle's axes at the previous frame (`forward`, `left`)
//! and the change of heading (`yaw`, counter-clockwise positive, as in ROS
//! REP-103 and KITTI's oxts: a left turn is positive). Headings elsewhere
//! are azimuths clockwise from north (`DESIGN.md` §2), so a yaw of +θ
//! *lowers* the azimuth by θ.

use crate::heading::wrap_rad;
use crate::Enu;
use serde::{Deserialize, Serialize};

/// The motion since the previous frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Odometry {
    /// Displacement on the map, ENU metres (a heading was already applied).
    Enu(Enu),
    /// Motion in the vehicle's axes (wheel encoders, visual odometry).
    Vehicle(VehicleMotion),
}

impl Default for Odometry {
    fn default() -> Self {
        Self::Enu(Enu::new(0.0, 0.0))
    }
}

/// A relative pose in the vehicle's axes at the previous frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct VehicleMotion {
    /// Metres ahead of the previous pose.
    pub forward: f64,
    /// Metres to its left.
    pub left: f64,
    /// Heading change, radians, counter-clockwise (left turn) positive.
    pub yaw: f64,
}

impl VehicleMotion {
    /// The displacement on the map for a vehicle whose azimuth at the
    /// previous frame was `heading` (radians clockwise from north).
    pub fn displacement(&self, heading: f64) -> Enu {
        let (s, c) = heading.sin_cos();
        // Forward is (sin ψ, cos ψ) east/north; left is forward turned 90°
        // counter-clockwise, (−cos ψ, sin ψ).
        Enu::new(
            self.forward * s - self.left * c,
            self.forward * c + self.left * s,
        )
    }

    /// The azimuth after the motion, from the azimuth before it.
    pub fn heading_after(&self, heading: f64) -> f64 {
        wrap_rad(heading - self.yaw)
    }

    /// The relative pose that takes pose (`from`, `from_heading`) to
    /// (`to`, `to_heading`): the exact inverse of [`Self::displacement`]
    /// and [`Self::heading_after`].
    pub fn between(from: Enu, from_heading: f64, to: Enu, to_heading: f64) -> Self {
        let (s, c) = from_heading.sin_cos();
        let (dx, dy) = (to.x - from.x, to.y - from.y);
        Self {
            forward: dx * s + dy * c,
            left: -dx * c + dy * s,
            yaw: -crate::heading::diff_rad(to_heading, from_heading),
        }
    }

    pub fn is_finite(&self) -> bool {
        self.forward.is_finite() && self.left.is_finite() && self.yaw.is_finite()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn forward_and_left_on_the_map() {
        // Facing east, forward is east and left is north.
        let m = VehicleMotion {
            forward: 10.0,
            left: 2.0,
            yaw: 0.0,
        };
        let d = m.displacement(FRAC_PI_2);
        assert!(
            (d.x - 10.0).abs() < 1e-12 && (d.y - 2.0).abs() < 1e-12,
            "{d:?}"
        );
        // Facing north, left is west.
        let d = m.displacement(0.0);
        assert!(
            (d.x + 2.0).abs() < 1e-12 && (d.y - 10.0).abs() < 1e-12,
            "{d:?}"
        );
        // A left turn from east faces north.
        let turn = VehicleMotion {
            yaw: FRAC_PI_2,
            ..m
        };
        assert!(turn.heading_after(FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn between_inverts_the_motion() {
        let (from, h0) = (Enu::new(5.0, -3.0), 2.3);
        let (to, h1) = (Enu::new(-20.0, 14.0), 0.4);
        let m = VehicleMotion::between(from, h0, to, h1);
        let d = m.displacement(h0);
        assert!((from.x + d.x - to.x).abs() < 1e-9 && (from.y + d.y - to.y).abs() < 1e-9);
        assert!(crate::heading::diff_rad(m.heading_after(h0), h1).abs() < 1e-12);
    }
}
