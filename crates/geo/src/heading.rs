//! Headings: azimuths clockwise from north.
//!
//! Degrees at interfaces, radians inside (`DESIGN.md` §2). The camera's
//! heading is the vehicle's plus the camera's mount yaw (positive to the
//! right, i.e. clockwise; the paper's Boston camera is at +30°).

use std::f64::consts::TAU;

/// Wraps an angle in degrees into [0, 360).
pub fn wrap_deg(deg: f64) -> f64 {
    let w = deg.rem_euclid(360.0);
    // rem_euclid can round up to exactly 360 for tiny negative inputs.
    if w >= 360.0 {
        0.0
    } else {
        w
    }
}

/// Wraps an angle in radians into [0, 2π).
pub fn wrap_rad(rad: f64) -> f64 {
    let w = rad.rem_euclid(TAU);
    if w >= TAU {
        0.0
    } else {
        w
    }
}

/// Signed smallest difference `a − b` in degrees, in [−180, 180).
pub fn diff_deg(a: f64, b: f64) -> f64 {
    wrap_deg(a - b + 180.0) - 180.0
}

/// Signed smallest difference `a − b` in radians, in [−π, π).
pub fn diff_rad(a: f64, b: f64) -> f64 {
    wrap_rad(a - b + std::f64::consts::PI) - std::f64::consts::PI
}

/// A displacement given in the axes of an image turned so that the heading
/// `up` (radians) faces its top — `right` along its rows, `ahead` up its
/// columns — as (east, north). The turned right is (cos θ, −sin θ) and the
/// turned up (sin θ, cos θ).
pub fn from_turned(up: f64, right: f64, ahead: f64) -> (f64, f64) {
    let (s, c) = up.sin_cos();
    (right * c + ahead * s, -right * s + ahead * c)
}

/// Camera heading (degrees) from vehicle heading and mount yaw.
pub fn camera_heading_deg(vehicle_deg: f64, mount_yaw_deg: f64) -> f64 {
    wrap_deg(vehicle_deg + mount_yaw_deg)
}

/// Azimuth (clockwise from north) of a mathematical angle (counter-clockwise
/// from east), both in radians: KITTI's yaw, `atan2(dy, dx)`.
pub fn azimuth_from_math_angle(theta: f64) -> f64 {
    wrap_rad(std::f64::consts::FRAC_PI_2 - theta)
}

/// Unit vector (east, north) of an azimuth in radians.
pub fn direction(azimuth: f64) -> (f64, f64) {
    let (s, c) = azimuth.sin_cos();
    (s, c)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    #[test]
    fn wraps_and_differences() {
        assert_eq!(wrap_deg(-30.0), 330.0);
        assert_eq!(wrap_deg(720.0), 0.0);
        assert_eq!(wrap_deg(-1e-20), 0.0);
        assert_eq!(diff_deg(10.0, 350.0), 20.0);
        assert_eq!(diff_deg(350.0, 10.0), -20.0);
        assert!((diff_rad(0.1, TAU - 0.1) - 0.2).abs() < 1e-12);
        assert_eq!(camera_heading_deg(340.0, 30.0), 10.0);
    }

    #[test]
    fn math_angle_to_azimuth() {
        // East (θ = 0) is azimuth 90°, north (θ = π/2) is 0°, west is 270°.
        assert!((azimuth_from_math_angle(0.0) - FRAC_PI_2).abs() < 1e-12);
        assert!(azimuth_from_math_angle(FRAC_PI_2).abs() < 1e-12);
        assert!((azimuth_from_math_angle(PI) - 1.5 * PI).abs() < 1e-12);
        let (e, n) = direction(FRAC_PI_2);
        assert!((e - 1.0).abs() < 1e-12 && n.abs() < 1e-12);
    }
}
