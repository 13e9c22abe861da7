//! The pose input of the ground branch: what it is told of the particle
//! it scores, u, in which the branch is affine (`DESIGN.md` §3; the
//! exact shortcut, [`crate::shortcut`], needs it).

use serde::{Deserialize, Serialize};

/// What the ground branch is told about the particle's pose.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum PoseEncoding {
    /// ReWAG: u = (cos ψ, sin ψ, δx, δy).
    #[default]
    Full,
    /// ReWAG with the offset in the camera's frame: u = (cos ψ, sin ψ,
    /// δ ahead, δ right). The head is affine in u (the shortcut needs it),
    /// and what an offset means for a view — how much of the tile lies ahead
    /// of the camera, how much to its side — is δ rotated by ψ, a product of
    /// heading and offset terms that an affine head cannot form from
    /// (cos ψ, sin ψ, δx, δy). Rotated first, it is linear in u. Trained
    /// with best-offset negatives it is ignored all the same (README, pose
    /// ablation): an experiment, not the shipped encoding.
    CameraFrame,
    /// Ablation "without position": u = (cos ψ, sin ψ).
    HeadingOnly,
    /// WAG: no pose input.
    None,
}

impl PoseEncoding {
    pub fn dim(self) -> usize {
        match self {
            Self::Full | Self::CameraFrame => 4,
            Self::HeadingOnly => 2,
            Self::None => 0,
        }
    }

    /// Whether u carries the in-tile offset (and so a tile's score varies
    /// with where in it the particle sits).
    pub fn uses_offset(self) -> bool {
        matches!(self, Self::Full | Self::CameraFrame)
    }

    /// The sign each component of u takes when the view and the tile are
    /// mirrored left to right ([`crate::NetConfig::mirror_signs`]).
    pub fn mirror_signs(self) -> [f32; 4] {
        match self {
            Self::Full => [1.0, -1.0, -1.0, 1.0],
            // (cos ψ, sin ψ, along, across): the camera's right (across) flips.
            Self::CameraFrame => [1.0, -1.0, 1.0, -1.0],
            Self::HeadingOnly => [1.0, -1.0, 1.0, 1.0],
            Self::None => [1.0; 4],
        }
    }

    /// u for a camera heading ψ (radians, clockwise from north) and a
    /// normalized in-tile offset δ (east, north).
    #[inline]
    pub fn encode(self, heading: f32, dx: f32, dy: f32) -> [f32; 4] {
        let (s, c) = heading.sin_cos();
        self.encode_rotated(c, s, dx, dy)
    }

    /// [`Self::encode`] from cos ψ and sin ψ already computed (a frame's
    /// particles share one heading).
    #[inline]
    pub fn encode_rotated(self, c: f32, s: f32, dx: f32, dy: f32) -> [f32; 4] {
        match self {
            Self::Full => [c, s, dx, dy],
            // ψ is clockwise from north, so the camera looks along (sin ψ,
            // cos ψ) in (east, north) and its right is (cos ψ, −sin ψ).
            Self::CameraFrame => [c, s, dx * s + dy * c, dx * c - dy * s],
            Self::HeadingOnly => [c, s, 0.0, 0.0],
            Self::None => [0.0; 4],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::PoseEncoding;
    use std::f32::consts::FRAC_PI_2;

    fn close(a: [f32; 4], b: [f32; 4]) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-6)
    }

    #[test]
    fn camera_frame_offsets_are_ahead_and_right_of_the_camera() {
        let enc = PoseEncoding::CameraFrame;
        // Facing north, ahead is north (δy) and right is east (δx).
        assert!(close(enc.encode(0.0, 0.3, 0.1), [1.0, 0.0, 0.1, 0.3]));
        // Facing east, ahead is east and right is south.
        assert!(close(
            enc.encode(FRAC_PI_2, 0.3, 0.1),
            [0.0, 1.0, 0.3, -0.1]
        ));
        // Facing south-west, a point to the south-west is straight ahead.
        let sw = 5.0 * std::f32::consts::FRAC_PI_4;
        let [_, _, ahead, right] = enc.encode(sw, -0.2, -0.2);
        assert!((ahead - 0.2 * 2f32.sqrt()).abs() < 1e-6 && right.abs() < 1e-6);
        // The world-frame encoding leaves the offset as given.
        assert!(close(
            PoseEncoding::Full.encode(FRAC_PI_2, 0.3, 0.1),
            [0.0, 1.0, 0.3, 0.1]
        ));
    }
}
