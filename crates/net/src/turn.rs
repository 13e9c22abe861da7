//! Heading bins: which of a tile's turns a pose is scored against, and the
//! pose as that turned tile sees it. An extension of `DESIGN.md` §3's
//! north-up tiles (`NetConfig::heading_bins`; docs/experiments/heading-bins.md).

/// Which of `bins` evenly spaced headings (the first north) is nearest
/// `heading` (radians): 0 when there are none (north-up tiles).
pub fn heading_bin(heading: f64, bins: usize) -> usize {
    if bins == 0 {
        return 0;
    }
    let width = std::f64::consts::TAU / bins as f64;
    ((heading / width).round().rem_euclid(bins as f64) as usize) % bins
}

/// The heading (radians) of bin `bin` of `bins` (0 when there are none).
pub fn bin_up(bin: usize, bins: usize) -> f64 {
    if bins == 0 {
        0.0
    } else {
        bin as f64 * std::f64::consts::TAU / bins as f64
    }
}

/// A pose (heading ψ, offset δ east/north) in the axes of a tile turned so
/// that `up` faces its top: ψ − up in [−π, π) and δ in (right, up). The
/// turned tile's right is (cos θ, −sin θ) in (east, north), its up
/// (sin θ, cos θ).
pub fn in_turn(up: f64, heading: f64, dx: f64, dy: f64) -> (f32, f32, f32) {
    let (s, c) = up.sin_cos();
    (
        rewag_geo::heading::diff_rad(heading, up) as f32,
        (dx * c - dy * s) as f32,
        (dx * s + dy * c) as f32,
    )
}

/// The pose (heading ψ, offset δ east/north) as the turn of `bins` (0:
/// north-up) nearest its heading sees it; [`crate::NetConfig::tile_pose`]
/// for a model's own bins.
pub fn tile_pose(bins: usize, heading: f64, dx: f64, dy: f64) -> TilePose {
    let bin = heading_bin(heading, bins);
    let up = bin_up(bin, bins);
    let (heading, dx, dy) = if bins == 0 {
        (heading as f32, dx as f32, dy as f32)
    } else {
        in_turn(up, heading, dx, dy)
    };
    TilePose {
        bin,
        up,
        heading,
        dx,
        dy,
    }
}

/// A pose as the two turns either side of its heading see it, each with
/// its weight in a linear interpolation over heading
/// ([`crate::NetConfig::turn_blend`]). The nearest turn ([`tile_pose`])
/// weighs 1 − w. The next turn on the heading's side weighs w = |ψ − the
/// nearest up| / the bin width, which is at most ½. A pose's score then
/// changes continuously as its heading crosses the edge of a bin. North-up
/// tiles: the pose as given, twice, weighing 1 and 0.
pub fn bracketing_poses(bins: usize, heading: f64, dx: f64, dy: f64) -> [(TilePose, f32); 2] {
    let near = tile_pose(bins, heading, dx, dy);
    if bins == 0 {
        return [(near, 1.0), (near, 0.0)];
    }
    let width = std::f64::consts::TAU / bins as f64;
    let bin = (near.bin + if near.heading >= 0.0 { 1 } else { bins - 1 }) % bins;
    let up = bin_up(bin, bins);
    let (h, x, y) = in_turn(up, heading, dx, dy);
    let w = (f64::from(near.heading).abs() / width).min(0.5) as f32;
    let next = TilePose {
        bin,
        up,
        heading: h,
        dx: x,
        dy: y,
    };
    [(near, 1.0 - w), (next, w)]
}

/// A pose as a turned tile sees it ([`tile_pose`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TilePose {
    /// Which of the tile's turns: 0 when the tiles are north-up.
    pub bin: usize,
    /// The heading that faces up in that turn, radians clockwise from north.
    pub up: f64,
    /// The heading left over (ψ − up), radians.
    pub heading: f32,
    /// The in-tile offset in the turned tile's axes (right, up).
    pub dx: f32,
    pub dy: f32,
}

#[cfg(test)]
mod tests {
    use super::{bracketing_poses, heading_bin, tile_pose};
    use std::f64::consts::{FRAC_PI_2, PI, TAU};

    #[test]
    fn a_pose_is_scored_in_the_nearest_turn_in_its_axes() {
        let width = TAU / 16.0;
        // Nearest bin, either side, wrapping past north.
        assert_eq!(heading_bin(0.4 * width, 16), 0);
        assert_eq!(heading_bin(0.6 * width, 16), 1);
        assert_eq!(heading_bin(TAU - 0.4 * width, 16), 0);
        assert_eq!(heading_bin(-0.4 * width, 16), 0);
        assert_eq!(heading_bin(PI, 16), 8);
        // Facing east (bin 4 faces up): an offset to the east is up in
        // the turned tile, one to the north is to its left.
        let t = tile_pose(16, FRAC_PI_2 + 0.1, 0.2, 0.0);
        assert_eq!(t.bin, 4);
        assert!((t.up - FRAC_PI_2).abs() < 1e-12);
        assert!((f64::from(t.heading) - 0.1).abs() < 1e-6);
        assert!(t.dx.abs() < 1e-6 && (t.dy - 0.2).abs() < 1e-6, "{t:?}");
        let t = tile_pose(16, FRAC_PI_2, 0.0, 0.3);
        assert!((t.dx + 0.3).abs() < 1e-6 && t.dy.abs() < 1e-6, "{t:?}");
        // The leftover heading stays within half a bin.
        for k in 0..100 {
            let psi = k as f64 * 0.0731 * TAU;
            let t = tile_pose(16, psi, 0.0, 0.0);
            assert!(
                f64::from(t.heading).abs() <= width / 2.0 + 1e-6,
                "{psi}: {t:?}"
            );
        }
        // North-up tiles: the pose as given.
        let plain = tile_pose(0, 2.0, 0.1, -0.2);
        assert_eq!(
            (plain.bin, plain.heading, plain.dx, plain.dy),
            (0, 2.0, 0.1, -0.2)
        );
    }

    #[test]
    fn a_blended_pose_weighs_the_two_turns_either_side_of_its_heading() {
        let width = TAU / 16.0;
        // A quarter of a bin past bin 3: bin 3 weighs ¾, bin 4 ¼.
        let psi = 3.25 * width;
        let [(a, wa), (b, wb)] = bracketing_poses(16, psi, 0.1, 0.2);
        assert_eq!((a.bin, b.bin), (3, 4));
        assert!((wa - 0.75).abs() < 1e-6 && (wb - 0.25).abs() < 1e-6);
        // Each turn told the heading left over in its own axes, and the
        // offset too, as tile_pose would tell it.
        assert!((f64::from(b.heading) + 0.75 * width).abs() < 1e-6, "{b:?}");
        let direct = tile_pose(16, psi + 0.5 * width, 0.1, 0.2);
        assert_eq!(direct.bin, 4);
        assert!((b.dx - direct.dx).abs() < 1e-6 && (b.dy - direct.dy).abs() < 1e-6);
        // Short of bin 0 the next turn is bin 15, across north.
        let [(a, _), (b, w)] = bracketing_poses(16, -0.1 * width, 0.0, 0.0);
        assert_eq!((a.bin, b.bin), (0, 15));
        assert!((w - 0.1).abs() < 1e-6);
        // Continuous across a bin's edge: just either side of it, the two
        // turns weigh a half each.
        for edge in [3.5 * width - 1e-9, 3.5 * width + 1e-9] {
            let [(a, wa), (b, wb)] = bracketing_poses(16, edge, 0.0, 0.0);
            let mut bins = [a.bin, b.bin];
            bins.sort_unstable();
            assert_eq!(bins, [3, 4]);
            assert!((wa - 0.5).abs() < 1e-6 && (wb - 0.5).abs() < 1e-6);
        }
        // On a bin's up, the nearest turn alone.
        let [(a, wa), (_, wb)] = bracketing_poses(16, 5.0 * width, 0.0, 0.0);
        assert_eq!(a.bin, 5);
        assert!((wa - 1.0).abs() < 1e-6 && wb.abs() < 1e-6);
        // North-up tiles: one pose, weighing all.
        let [(a, wa), (b, wb)] = bracketing_poses(0, 2.0, 0.1, -0.2);
        assert_eq!((a, wa, wb), (b, 1.0, 0.0));
    }
}
