//! The measurement model that joins the network and the database to the
//! filter: particle → (tile, in-tile offset) → similarity → log-likelihood.

use rayon::prelude::*;
use rewag_db::Database;
use rewag_filter::{MeasurementModel, Particles, SimilarityLikelihood, SimilarityModel};
use rewag_geo::TileGrid;
use rewag_net::shortcut::{
    similarities, similarities_again, FrameScorer, Headings, ParticlePoses, TileCache,
};
use rewag_net::turn::{TilePose, Turns};
use std::time::{Duration, Instant};

/// One frame's measurement: the frame's scorer, the camera heading (shared
/// by all particles, or each particle's own), and reusable buffers.
pub struct TileMeasurement<'a> {
    pub db: &'a Database,
    pub scorer: &'a FrameScorer,
    /// Camera heading shared by every particle, radians clockwise from
    /// north; `None`: each particle's own (`Particles::heading`).
    pub heading: Option<f64>,
    /// A compass reading believed only so far, (heading, σ) in radians: a
    /// von Mises term on each particle's own heading.
    pub compass: Option<(f64, f64)>,
    /// Score each particle in the two turns either side of its heading,
    /// weighed (`NetConfig::turn_blend`); without heading bins, ignored.
    pub blend_turns: bool,
    pub model: SimilarityModel,
    pub buffers: &'a mut Buffers,
    /// Time spent here (tile lookup and shortcut), for the latency split.
    pub shortcut: Duration,
}

impl<'a> TileMeasurement<'a> {
    pub fn new(
        db: &'a Database,
        scorer: &'a FrameScorer,
        heading: Option<f64>,
        model: SimilarityModel,
        buffers: &'a mut Buffers,
    ) -> Self {
        Self {
            db,
            scorer,
            heading,
            compass: None,
            blend_turns: false,
            model,
            buffers,
            shortcut: Duration::ZERO,
        }
    }
}

/// What a measurement reuses from frame to frame: the per-particle
/// buffers and the shortcut's tile-coefficient memo.
#[derive(Debug, Default, Clone)]
pub struct Buffers {
    /// Each particle in the turn nearest its heading, then (when turns are
    /// blended) in the next turn on its heading's side.
    pub turns: [TurnPoses; 2],
    /// Each particle's score: the nearest turn's, or the turns' weighed sum.
    pub similarities: Vec<f32>,
    pub cache: TileCache,
}

/// The particles as one of the turns they are scored in sees them
/// (`rewag_net::turn::bracketing_poses`).
#[derive(Debug, Default, Clone)]
pub struct TurnPoses {
    /// The row of each particle's tile in this turn; `None` outside.
    pub tiles: Vec<Option<u32>>,
    /// Its offset in the turn's axes.
    pub offsets: Vec<[f32; 2]>,
    /// Its heading left over in the turn, as the shortcut takes it.
    pub headings: Vec<f32>,
    /// The turn's weight.
    pub weights: Vec<f32>,
    pub similarities: Vec<f32>,
}

impl TurnPoses {
    fn resize(&mut self, n: usize) {
        self.tiles.resize(n, None);
        self.offsets.resize(n, [0.0; 2]);
        self.headings.resize(n, 0.0);
        self.weights.resize(n, 0.0);
        self.similarities.resize(n, 0.0);
    }

    /// Particle i in a turn: its tile's row, offset, leftover heading and
    /// the turn's weight, as one borrow of the four slots.
    fn set(
        slot: (&mut Option<u32>, &mut [f32; 2], &mut f32, &mut f32),
        row: Option<u32>,
        pose: TilePose,
        weight: f32,
    ) {
        let (t, o, h, w) = slot;
        *t = row;
        *o = [pose.dx, pose.dy];
        *h = pose.heading;
        *w = weight;
    }
}

/// The particles in the turns they are scored in: `turns[0]` the nearest
/// to each one's heading and, when `blend`, `turns[1]` the next
/// (`Turns::bracketing`), each particle located once. `axes`: the turns of
/// the database's `turns_per_tile`.
fn fill_turns(
    turns: &mut [TurnPoses; 2],
    grid: &TileGrid,
    turns_per_tile: usize,
    axes: &Turns,
    particles: &Particles,
    heading: Option<f64>,
    blend: bool,
) {
    let n = particles.len();
    let own = particles.heading.as_deref();
    assert!(
        heading.is_some() || own.is_some(),
        "no shared heading and no particle headings"
    );
    turns.iter_mut().for_each(|t| t.resize(n));
    let [near, next] = turns;
    near.tiles
        .par_iter_mut()
        .zip(near.offsets.par_iter_mut())
        .zip(near.headings.par_iter_mut())
        .zip(near.weights.par_iter_mut())
        .zip(next.tiles.par_iter_mut())
        .zip(next.offsets.par_iter_mut())
        .zip(next.headings.par_iter_mut())
        .zip(next.weights.par_iter_mut())
        .enumerate()
        .for_each(|(i, (((((((t0, o0), h0), w0), t1), o1), h1), w1))| {
            let Some(loc) = grid.locate(particles.position(i)) else {
                (*t0, *t1) = (None, None);
                return;
            };
            let psi = heading.unwrap_or_else(|| own.expect("checked")[i]);
            let (dx, dy) = (loc.offset.dx, loc.offset.dy);
            let row = |bin: usize| {
                grid.index(loc.tile)
                    .map(|k| (k * turns_per_tile + bin) as u32)
            };
            if blend {
                let [(a, wa), (b, wb)] = axes.bracketing(psi, dx, dy);
                TurnPoses::set((t0, o0, h0, w0), row(a.bin), a, wa);
                TurnPoses::set((t1, o1, h1, w1), row(b.bin), b, wb);
            } else {
                let a = axes.nearest(psi, dx, dy);
                TurnPoses::set((t0, o0, h0, w0), row(a.bin), a, 1.0);
            }
        });
}

/// The heading bins of a database of `turns` rows per tile: 0 (north-up)
/// for one.
fn heading_bins(turns: usize) -> usize {
    if turns > 1 {
        turns
    } else {
        0
    }
}

impl MeasurementModel for TileMeasurement<'_> {
    fn log_likelihoods(&mut self, particles: &Particles, out: &mut [f64]) {
        let start = Instant::now();
        let n = particles.len();
        let b = &mut *self.buffers;
        let grid = self.db.grid();
        // With heading bins each tile has one descriptor per turn: a
        // particle is scored against the turn nearest its heading, told the
        // rest of its heading and its offset in that turn's axes; blending,
        // against the next turn too, and the two scores weighed.
        let turns = self.db.meta().turns;
        let scored = if self.blend_turns && turns > 1 { 2 } else { 1 };
        let db = self.db;
        let tiles = move |r: u32| db.row(r as usize);
        let axes = Turns::new(heading_bins(turns));
        fill_turns(
            &mut b.turns,
            grid,
            turns,
            &axes,
            particles,
            self.heading,
            scored == 2,
        );
        // A shared heading: one pair of turns and leftovers for every particle.
        let shared = self.heading.map(|psi| axes.bracketing(psi, 0.0, 0.0));
        for which in 0..scored {
            let poses = &mut b.turns[which];
            let headings = match shared {
                Some(pair) => Headings::Shared(pair[which].0.heading),
                None => Headings::PerParticle(&poses.headings),
            };
            // The second turn reuses the rows the first computed.
            let score = if which == 0 {
                similarities
            } else {
                similarities_again
            };
            score(
                self.scorer,
                &tiles,
                &ParticlePoses {
                    tiles: &poses.tiles,
                    offsets: &poses.offsets,
                    headings,
                },
                &mut b.cache,
                &mut poses.similarities,
            );
        }
        b.similarities.resize(n, 0.0);
        let [near, next] = &b.turns;
        if scored == 1 {
            b.similarities.copy_from_slice(&near.similarities);
        } else {
            b.similarities
                .par_iter_mut()
                .enumerate()
                .for_each(|(i, s)| {
                    *s = near.weights[i] * near.similarities[i]
                        + next.weights[i] * next.similarities[i];
                });
        }
        // A particle in a tile without imagery: its similarity (to blank
        // pixels) means nothing, so it takes no part in the frame's best
        // score and gets the likelihood of no information (below).
        let blank = !db.meta().blank.is_empty();
        let no_imagery = |t: &Option<u32>| t.is_some_and(|k| !db.has_imagery(k as usize / turns));
        if blank {
            for (s, t) in b.similarities.iter_mut().zip(&b.turns[0].tiles) {
                if no_imagery(t) {
                    *s = f32::NAN;
                }
            }
        }
        self.shortcut += start.elapsed();
        SimilarityLikelihood::new(self.model, &b.similarities).log_likelihoods(particles, out);
        if blank {
            let flat = no_information(
                out.iter()
                    .zip(&b.turns[0].tiles)
                    .filter(|(_, t)| t.is_some() && !no_imagery(t))
                    .map(|(l, _)| *l),
            );
            for (l, t) in out.iter_mut().zip(&b.turns[0].tiles) {
                if no_imagery(t) {
                    *l = flat;
                }
            }
        }
        if let (Some((compass, sigma)), Some(own)) = (self.compass, &particles.heading) {
            let k = 1.0 / (sigma * sigma);
            out.par_iter_mut()
                .zip(own.par_iter())
                .for_each(|(l, &h)| *l += k * ((h - compass).cos() - 1.0));
        }
    }
}

/// The log-likelihood of a place the map says nothing about: p(z | x) is
/// then p(z), the mean of the likelihoods where the map does say something
/// (log-mean-exp of `logs`); 0 when there are none.
pub fn no_information(logs: impl Iterator<Item = f64>) -> f64 {
    let logs: Vec<f64> = logs.filter(|l| l.is_finite()).collect();
    let Some(m) = logs.iter().copied().reduce(f64::max) else {
        return 0.0;
    };
    m + (logs.iter().map(|l| (l - m).exp()).sum::<f64>() / logs.len() as f64).ln()
}

#[cfg(test)]
mod tests {
    use super::no_information;

    #[test]
    fn no_information_is_the_mean_likelihood() {
        // ln((e⁰ + e⁻² + e⁻⁴) / 3) = ln(1.15365 / 3) = ln(0.38455) = −0.95568.
        let l = no_information([0.0, -2.0, -4.0].into_iter());
        assert!((l - -0.955_68).abs() < 1e-5, "{l}");
        assert_eq!(no_information(std::iter::empty()), 0.0);
        assert_eq!(
            no_information([-1e300, f64::NEG_INFINITY].into_iter()),
            -1e300
        );
    }
}
