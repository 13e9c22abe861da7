//! Heading bins: which of a tile's turns a pose is scored against, and the
//! pose as that turned tile sees it. An extension of `DESIGN.md` §3's
//! north-up tiles (`NetConfig::heading_bins`; docs/experiments/heading-bins.md).

/// Which of `bins` evenly spaced headings (the first north) is nearest
/// `heading` (radians): 0 when there are none (north-up tiles).
pub fn heading_bin(heading: f64, bins: usize) -> usize {
    nearest(bins, heading).0
}

/// The turn of `bins` nearest `heading` and the heading left over,
/// ψ − up, within half a bin of 0 (no wrapping needed: ψ less a whole
/// number of bins); (0, ψ) when the tiles are north-up.
fn nearest(bins: usize, heading: f64) -> (usize, f64) {
    if bins == 0 {
        return (0, heading);
    }
    let width = std::f64::consts::TAU / bins as f64;
    let k = (heading / width).round();
    (
        (k as i64).rem_euclid(bins as i64) as usize,
        heading - k * width,
    )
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
    let (x, y) = turned(up.sin_cos(), dx, dy);
    (rewag_geo::heading::diff_rad(heading, up) as f32, x, y)
}

/// δ (east, north) in the axes of a turn whose up has sine and cosine
/// `axes`: (right, up).
fn turned((s, c): (f64, f64), dx: f64, dy: f64) -> (f32, f32) {
    ((dx * c - dy * s) as f32, (dx * s + dy * c) as f32)
}

/// The pose as the turn of `bins` (0: north-up) nearest its heading sees
/// it; [`crate::NetConfig::tile_pose`] for a model's own bins.
pub fn tile_pose(bins: usize, heading: f64, dx: f64, dy: f64) -> TilePose {
    near_pose(bins, heading, dx, dy, |b| bin_up(b, bins).sin_cos())
}

/// A pose as the two turns either side of its heading see it, each with
/// its weight in a linear interpolation over heading
/// ([`crate::NetConfig::turn_blend`]). The nearest turn ([`tile_pose`])
/// weighs 1 − w. The next turn on the heading's side weighs w = |ψ − the
/// nearest up| / the bin width, which is at most ½. A pose's score then
/// changes continuously as its heading crosses the edge of a bin. North-up
/// tiles: the pose as given, twice, weighing 1 and 0.
pub fn bracketing_poses(bins: usize, heading: f64, dx: f64, dy: f64) -> [(TilePose, f32); 2] {
    bracketing_with(bins, heading, dx, dy, |b| bin_up(b, bins).sin_cos())
}

/// A tile's turns with the axes of each computed once, for finding many
/// poses' turns: [`tile_pose`] and [`bracketing_poses`] without a sine and
/// cosine per pose and turn, which were a tenth of a frame without a
/// compass (docs/performance.md).
#[derive(Debug, Clone, PartialEq)]
pub struct Turns {
    bins: usize,
    /// (sin up, cos up) of each turn.
    axes: Vec<(f64, f64)>,
}

impl Turns {
    /// The turns of `bins` heading bins (0: north-up, one turn).
    pub fn new(bins: usize) -> Self {
        Self {
            bins,
            axes: (0..bins.max(1))
                .map(|b| bin_up(b, bins).sin_cos())
                .collect(),
        }
    }

    /// [`tile_pose`].
    pub fn nearest(&self, heading: f64, dx: f64, dy: f64) -> TilePose {
        near_pose(self.bins, heading, dx, dy, |b| self.axes[b])
    }

    /// [`bracketing_poses`].
    pub fn bracketing(&self, heading: f64, dx: f64, dy: f64) -> [(TilePose, f32); 2] {
        bracketing_with(self.bins, heading, dx, dy, |b| self.axes[b])
    }
}

/// [`tile_pose`], the turn's axes from `axes`.
fn near_pose(
    bins: usize,
    heading: f64,
    dx: f64,
    dy: f64,
    axes: impl Fn(usize) -> (f64, f64),
) -> TilePose {
    let (bin, left) = nearest(bins, heading);
    pose_in(bins, bin, left, dx, dy, &axes)
}

/// The pose in turn `bin`, its heading `left` over.
fn pose_in(
    bins: usize,
    bin: usize,
    left: f64,
    dx: f64,
    dy: f64,
    axes: impl Fn(usize) -> (f64, f64),
) -> TilePose {
    let (dx, dy) = if bins == 0 {
        (dx as f32, dy as f32)
    } else {
        turned(axes(bin), dx, dy)
    };
    TilePose {
        bin,
        up: bin_up(bin, bins),
        heading: left as f32,
        dx,
        dy,
    }
}

/// [`bracketing_poses`], the turns' axes from `axes`.
fn bracketing_with(
    bins: usize,
    heading: f64,
    dx: f64,
    dy: f64,
    axes: impl Fn(usize) -> (f64, f64),
) -> [(TilePose, f32); 2] {
    let (bin, left) = nearest(bins, heading);
    let near = pose_in(bins, bin, left, dx, dy, &axes);
    if bins == 0 {
        return [(near, 1.0), (near, 0.0)];
    }
    let width = std::f64::consts::TAU / bins as f64;
    // The next turn on the heading's side, and the heading left over in it.
    let (next, rest) = if left >= 0.0 {
        ((bin + 1) % bins, left - width)
    } else {
        ((bin + bins - 1) % bins, left + width)
    };
    let w = (left.abs() / width).min(0.5) as f32;
    [
        (near, 1.0 - w),
        (pose_in(bins, next, rest, dx, dy, &axes), w),
    ]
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
    use super::{bracketing_poses, heading_bin, in_turn, tile_pose, Turns};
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

    #[test]
    fn a_table_of_turns_finds_the_turns_the_rotation_does() {
        // Against in_turn's rotation and wrapped difference, computed
        // anew for each pose, at headings all round and past a full turn.
        for bins in [4, 16] {
            let turns = Turns::new(bins);
            for k in 0..200 {
                let psi = k as f64 * 0.0913 - 3.0;
                let (dx, dy) = (0.3 - 0.004 * k as f64, -0.2 + 0.003 * k as f64);
                for (t, w) in turns.bracketing(psi, dx, dy) {
                    let (h, x, y) = in_turn(t.up, psi, dx, dy);
                    assert!(
                        (t.heading - h).abs() < 1e-6
                            && (t.dx - x).abs() < 1e-6
                            && (t.dy - y).abs() < 1e-6,
                        "{bins} bins, ψ {psi}, weight {w}: {t:?} against {:?}",
                        (h, x, y)
                    );
                }
                assert_eq!(
                    turns.nearest(psi, dx, dy),
                    turns.bracketing(psi, dx, dy)[0].0
                );
                assert_eq!(
                    turns.bracketing(psi, dx, dy),
                    bracketing_poses(bins, psi, dx, dy)
                );
            }
        }
    }
}
