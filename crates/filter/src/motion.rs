use crate::Particles;
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rand_pcg::Pcg64Mcg;
use rayon::prelude::*;
use rewag_geo::{heading::wrap_rad, Enu, VehicleMotion};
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
    /// Further heading noise as a fraction of the odometry's yaw change
    /// (a turn measured by wheels or visual odometry is less sure than a
    /// straight).
    pub yaw_sigma: f64,
}

impl Default for MotionModel {
    fn default() -> Self {
        Self {
            displacement_sigma: 0.02,
            min_sigma: 0.0,
            // 1% of a full turn, the paper's simulated heading noise.
            heading_sigma: 0.01 * std::f64::consts::TAU,
            yaw_sigma: 0.05,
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
        Self::for_blocks(p, move_block);
    }

    /// Moves every particle by the vehicle-frame `motion`, each in its own
    /// heading's axes, and turns it by the motion's yaw; the position noise
    /// is as in [`Self::apply`], the heading noise `heading_sigma` plus
    /// `yaw_sigma`·|yaw|. A particle's heading is the camera's, so the
    /// vehicle's is that minus `mount_yaw` (radians). Particles without
    /// headings cannot be moved so: `false`, and nothing moves.
    pub fn apply_vehicle(
        &self,
        p: &mut Particles,
        motion: VehicleMotion,
        mount_yaw: f64,
        seed: u64,
        step: u64,
    ) -> bool {
        if p.heading.is_none() {
            return false;
        }
        let distance = motion.forward.hypot(motion.left);
        let sigma = (distance * self.displacement_sigma).max(self.min_sigma);
        let hs = self.heading_sigma + self.yaw_sigma * motion.yaw.abs();
        let move_block = |b: usize, xs: &mut [f64], ys: &mut [f64], h: Option<&mut [f64]>| {
            let mut rng = block_rng(seed, step, b);
            let h = h.expect("particles with headings");
            for ((x, y), h) in xs.iter_mut().zip(ys.iter_mut()).zip(h.iter_mut()) {
                let d = motion.displacement(*h - mount_yaw);
                let ex: f64 = StandardNormal.sample(&mut rng);
                let ey: f64 = StandardNormal.sample(&mut rng);
                let eh: f64 = StandardNormal.sample(&mut rng);
                *x += d.x + sigma * ex;
                *y += d.y + sigma * ey;
                *h = wrap_rad(motion.heading_after(*h) + hs * eh);
            }
        };
        Self::for_blocks(p, move_block);
        true
    }

    /// Runs `f(block, xs, ys, headings)` over the particles in blocks of
    /// [`BLOCK`], in parallel.
    fn for_blocks(
        p: &mut Particles,
        f: impl Fn(usize, &mut [f64], &mut [f64], Option<&mut [f64]>) + Sync,
    ) {
        let move_block = f;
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

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::FRAC_PI_2;

    #[test]
    fn vehicle_motion_follows_each_particles_heading() {
        let noiseless = MotionModel {
            displacement_sigma: 0.0,
            min_sigma: 0.0,
            heading_sigma: 0.0,
            yaw_sigma: 0.0,
        };
        // One particle facing north, one east; the camera looks 30° right.
        let mount = 30f64.to_radians();
        let mut p = Particles::from_positions(
            &[Enu::new(0.0, 0.0), Enu::new(100.0, 0.0)],
            Some(vec![mount, FRAC_PI_2 + mount]),
        );
        let turn_left = VehicleMotion {
            forward: 10.0,
            left: 1.0,
            yaw: FRAC_PI_2,
        };
        assert!(noiseless.apply_vehicle(&mut p, turn_left, mount, 1, 1));
        // North-facing: 10 m north, 1 m west, now facing west.
        assert!((p.x[0] + 1.0).abs() < 1e-9 && (p.y[0] - 10.0).abs() < 1e-9);
        let h = p.heading.as_ref().unwrap();
        assert!(
            rewag_geo::heading::diff_rad(h[0], 1.5 * std::f64::consts::PI + mount).abs() < 1e-9
        );
        // East-facing: 10 m east, 1 m north, now facing north.
        assert!((p.x[1] - 110.0).abs() < 1e-9 && (p.y[1] - 1.0).abs() < 1e-9);
        assert!(rewag_geo::heading::diff_rad(h[1], mount).abs() < 1e-9);

        // Without per-particle headings nothing moves.
        let mut shared = Particles::from_positions(&[Enu::new(0.0, 0.0)], None);
        assert!(!noiseless.apply_vehicle(&mut shared, turn_left, 0.0, 1, 1));
        assert_eq!(shared.x[0], 0.0);
    }

    #[test]
    fn a_turn_spreads_headings_more_than_a_straight() {
        let m = MotionModel {
            heading_sigma: 0.01,
            yaw_sigma: 0.1,
            ..MotionModel::default()
        };
        let spread = |yaw: f64| {
            let mut p =
                Particles::from_positions(&vec![Enu::new(0.0, 0.0); 4000], Some(vec![1.0; 4000]));
            m.apply_vehicle(
                &mut p,
                VehicleMotion {
                    forward: 10.0,
                    left: 0.0,
                    yaw,
                },
                0.0,
                3,
                1,
            );
            let h = p.heading.unwrap();
            let mean = 1.0 - yaw;
            (h.iter()
                .map(|v| rewag_geo::heading::diff_rad(*v, mean).powi(2))
                .sum::<f64>()
                / 4000.0)
                .sqrt()
        };
        let (straight, turn) = (spread(0.0), spread(FRAC_PI_2));
        // σ = 0.01 straight, 0.01 + 0.1·π/2 = 0.167 in the turn.
        assert!((straight - 0.01).abs() < 0.001, "{straight}");
        assert!((turn - 0.167).abs() < 0.01, "{turn}");
    }
}
