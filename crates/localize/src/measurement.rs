//! The measurement model that joins the network and the database to the
//! filter: particle → (tile, in-tile offset) → similarity → log-likelihood.

use rayon::prelude::*;
use rewag_db::Database;
use rewag_filter::{MeasurementModel, Particles, SimilarityLikelihood, SimilarityModel};
use rewag_net::shortcut::{similarities, FrameScorer, Headings, ParticlePoses, TileCache};
use std::time::{Duration, Instant};

/// One frame's measurement: the frame's scorer, the camera heading shared
/// by all particles, and reusable buffers.
pub struct TileMeasurement<'a> {
    pub db: &'a Database,
    pub scorer: &'a FrameScorer,
    /// Camera heading, radians clockwise from north.
    pub heading: f64,
    pub model: SimilarityModel,
    pub buffers: &'a mut Buffers,
    /// Time spent here (tile lookup and shortcut), for the latency split.
    pub shortcut: Duration,
}

impl<'a> TileMeasurement<'a> {
    pub fn new(
        db: &'a Database,
        scorer: &'a FrameScorer,
        heading: f64,
        model: SimilarityModel,
        buffers: &'a mut Buffers,
    ) -> Self {
        Self {
            db,
            scorer,
            heading,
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
        b.tiles
            .par_iter_mut()
            .zip(b.offsets.par_iter_mut())
            .enumerate()
            .for_each(|(i, (t, o))| match grid.locate(particles.position(i)) {
                Some(loc) => {
                    *t = grid.index(loc.tile).map(|k| k as u32);
                    *o = [loc.offset.dx as f32, loc.offset.dy as f32];
                }
                None => *t = None,
            });
        let db = self.db;
        let tiles = move |t: u32| db.descriptor(t as usize);
        similarities(
            self.scorer,
            &tiles,
            &ParticlePoses {
                tiles: &b.tiles,
                offsets: &b.offsets,
                headings: Headings::Shared(self.heading as f32),
            },
            &mut b.cache,
            &mut b.similarities,
        );
        self.shortcut += start.elapsed();
        SimilarityLikelihood::new(self.model, &b.similarities).log_likelihoods(particles, out);
    }
}
