use crate::Particles;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;
use rewag_geo::{heading::wrap_rad, Enu};
use serde::{Deserialize, Serialize};

/// Odometry motion model (`DESIGN.md` §4): x ← x + Δ + ‖Δ‖·σ_m·ε.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionModel {
    /// Position noise as a fraction of the displacement (paper: 2%).
    pub displacement_sigma: f64,
    /// A floor on the position noise per step, metres, so that a stopped
    /// vehicle's cloud still diffuses a little (0 = the paper's model).
    pub min_sigma: f64,
    /// Heading noise per step, radians, for particles that carry a heading.
    pub heading_sigma: f64,
}

impl Default for MotionModel {
    fn default() -> Self {
        Self {
            displacement_sigma: 0.02,
            min_sigma: 0.0,
            // 1% of a full turn, the paper's simulated heading noise.
            heading_sigma: 0.01 * std::f64::consts::TAU,
        }
    }
}

/// Particles per independently seeded block: the random stream of a block
/// depends only on the seed, the step and the block's index, so the result
/// is the same for any number of threads.
pub(crate) const BLOCK: usize = 8192;

/// A block's own random generator.
pub(crate) fn block_rng(seed: u64, step: u64, block: usize) -> Pcg64Mcg {
    let mix = seed
        .wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(step.wrapping_mul(0xD1B5_4A32_D192_ED03))
        .wrapping_add((block as u64).wrapping_mul(0x94D0_49BB_1331_11EB));
    Pcg64Mcg::seed_from_u64(mix)
}

impl MotionModel {
    /// Moves every particle by `delta` (ENU metres) and rotates the particle
    /// headings, if any, by `heading_change` (radians), adding noise.
    pub fn apply(&self, p: &mut Particles, delta: Enu, heading_change: f64, seed: u64, step: u64) {
        let sigma = (delta.x.hypot(delta.y) * self.displacement_sigma).max(self.min_sigma);
        let hs = self.heading_sigma;
        let move_block = |b: usize, xs: &mut [f64], ys: &mut [f64], hs_opt: Option<&mut [f64]>| {
            let mut rng = block_rng(seed, step, b);
            for (x, y) in xs.iter_mut().zip(ys.iter_mut()) {
                let ex: f64 = StandardNormal.sample(&mut rng);
                let ey: f64 = StandardNormal.sample(&mut rng);
                *x += delta.x + sigma * ex;
                *y += delta.y + sigma * ey;
            }
            if let Some(h) = hs_opt {
                for v in h.iter_mut() {
                    let e: f64 = StandardNormal.sample(&mut rng);
                    *v = wrap_rad(*v + heading_change + hs * e);
                }
            }
        };
        let xs = p.x.par_chunks_mut(BLOCK);
        let ys = p.y.par_chunks_mut(BLOCK);
        match p.heading.as_mut() {
            Some(h) => xs
                .zip(ys)
                .zip(h.par_chunks_mut(BLOCK))
                .enumerate()
                .for_each(|(b, ((x, y), h))| move_block(b, x, y, Some(h))),
            None => xs
                .zip(ys)
                .enumerate()
                .for_each(|(b, (x, y))| move_block(b, x, y, None)),
        }
    }
}
