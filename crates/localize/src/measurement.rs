//! The measurement model that joins the network and the database to the
//! filter: particle → (tile, in-tile offset) → similarity → log-likelihood.

use rayon::prelude::*;
use rewag_db::Database;
use rewag_filter::{MeasurementModel, Particles, SimilarityLikelihood, SimilarityModel};
use rewag_net::shortcut::{similarities, FrameScorer, Headings, ParticlePoses, TileCache};
use rewag_net::turn::tile_pose;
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
    pub tiles: Vec<Option<u32>>,
    pub offsets: Vec<[f32; 2]>,
    pub similarities: Vec<f32>,
    /// Per-particle headings as the shortcut takes them.
    pub headings: Vec<f32>,
    pub cache: TileCache,
}

impl MeasurementModel for TileMeasurement<'_> {
    fn log_likelihoods(&mut self, particles: &Particles, out: &mut [f64]) {
        let start = Instant::now();
        let n = particles.len();
        let b = &mut *self.buffers;
        b.tiles.resize(n, None);
        b.offsets.resize(n, [0.0; 2]);
        b.similarities.resize(n, 0.0);
        let grid = self.db.grid();
        // With heading bins each tile has one descriptor per turn: a
        // particle is scored against the turn nearest its heading, told the
        // rest of its heading and its offset in that turn's axes.
        let turns = self.db.meta().turns;
        let bins = if turns > 1 { turns } else { 0 };
        let shared = self.heading;
        let own = particles.heading.as_deref();
        if shared.is_none() && own.is_none() {
            panic!("no shared heading and no particle headings");
        }
        b.headings.resize(n, 0.0);
        b.tiles
            .par_iter_mut()
            .zip(b.offsets.par_iter_mut())
            .zip(b.headings.par_iter_mut())
            .enumerate()
            .for_each(
                |(i, ((t, o), h))| match grid.locate(particles.position(i)) {
                    Some(loc) => {
                        let psi = shared.unwrap_or_else(|| own.expect("checked")[i]);
                        let pose = tile_pose(bins, psi, loc.offset.dx, loc.offset.dy);
                        *t = grid.index(loc.tile).map(|k| (k * turns + pose.bin) as u32);
                        *o = [pose.dx, pose.dy];
                        *h = pose.heading;
                    }
                    None => *t = None,
                },
            );
        let db = self.db;
        let tiles = move |r: u32| db.row(r as usize);
        let headings = match shared {
            // One heading, one turn and one leftover for every particle.
            Some(psi) => Headings::Shared(tile_pose(bins, psi, 0.0, 0.0).heading),
            None => Headings::PerParticle(&b.headings),
        };
        similarities(
            self.scorer,
            &tiles,
            &ParticlePoses {
                tiles: &b.tiles,
                offsets: &b.offsets,
                headings,
            },
            &mut b.cache,
            &mut b.similarities,
        );
        // A particle in a tile without imagery: its similarity (to blank
        // pixels) means nothing, so it takes no part in the frame's best
        // score and gets the likelihood of no information (below).
        let blank = !db.meta().blank.is_empty();
        let no_imagery = |t: &Option<u32>| t.is_some_and(|k| !db.has_imagery(k as usize / turns));
        if blank {
            for (s, t) in b.similarities.iter_mut().zip(&b.tiles) {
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
                    .zip(&b.tiles)
                    .filter(|(_, t)| t.is_some() && !no_imagery(t))
                    .map(|(l, _)| *l),
            );
            for (l, t) in out.iter_mut().zip(&b.tiles) {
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
