//! Drives: routes along the road network, sampled every few tens of metres,
//! with ground truth, noisy odometry and a noisy compass (`DESIGN.md` §6).

use crate::hash::{hash, Draw};
use crate::layout::{intersect, Plan};
use rewag_geo::heading::wrap_rad;
use rewag_geo::{Enu, VehicleMotion};
use serde::{Deserialize, Serialize};

/// How to drive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct DriveConfig {
    pub seed: u64,
    /// Number of frames (poses).
    pub frames: usize,
    /// Distance between consecutive frames, metres.
    pub spacing: f64,
    /// Odometry noise as a fraction of the displacement (paper: 2%).
    pub odometry_sigma: f64,
    /// Compass noise, degrees (1% of a full turn by default).
    pub compass_sigma_deg: f64,
    /// Noise of the odometry's yaw change per frame, degrees (the
    /// vehicle-frame odometry; the ENU odometry takes its heading from the
    /// truth).
    pub yaw_sigma_deg: f64,
    /// Camera yaw relative to the vehicle, degrees clockwise (the paper's
    /// Boston camera: +30°).
    pub mount_yaw_deg: f64,
    /// Where to start (the nearest intersection is used); random if `None`.
    pub start: Option<Enu>,
    /// Chance of turning at an intersection.
    pub turn_probability: f64,
    /// Vehicle speed, m/s, for timestamps.
    pub speed: f64,
}

impl Default for DriveConfig {
    fn default() -> Self {
        Self {
            seed: 1,
            frames: 100,
            spacing: 30.0,
            odometry_sigma: 0.02,
            compass_sigma_deg: 3.6,
            yaw_sigma_deg: 1.0,
            mount_yaw_deg: 0.0,
            start: None,
            turn_probability: 0.3,
            speed: 8.0,
        }
    }
}

/// A position and the vehicle's heading (radians, clockwise from north).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub position: Enu,
    pub heading: f64,
}

/// One frame of a drive.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Frame {
    pub index: usize,
    /// Seconds since the start.
    pub time: f64,
    pub truth: Pose,
    /// True camera heading: vehicle heading + mount yaw (radians).
    pub camera_heading: f64,
    /// Noisy displacement since the previous frame, ENU metres (zero first).
    pub odometry: Enu,
    /// The same motion in the vehicle's axes at the previous frame, with a
    /// noisy yaw change (zero first): what wheels or visual odometry give.
    pub vehicle_odometry: VehicleMotion,
    /// Noisy vehicle heading from the compass, radians.
    pub compass: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Drive {
    pub config: DriveConfig,
    pub frames: Vec<Frame>,
}

#[derive(Debug, thiserror::Error, PartialEq)]
pub enum DriveError {
    #[error("a drive needs at least one frame and a positive spacing")]
    Empty,
    #[error("no drivable intersection near the start")]
    NoRoad,
}

#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Dir {
    N,
    E,
    S,
    W,
}

impl Dir {
    fn left(self) -> Self {
        match self {
            Dir::N => Dir::W,
            Dir::W => Dir::S,
            Dir::S => Dir::E,
            Dir::E => Dir::N,
        }
    }
    fn right(self) -> Self {
        self.left().left().left()
    }
    fn back(self) -> Self {
        self.left().left()
    }
}

fn gauss(d: &mut Draw) -> f64 {
    let u1 = d.f().max(1e-300);
    let u2 = d.f();
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Route planning on the grid of intersections (k, j).
struct Roads<'a> {
    plan: &'a Plan,
    bound: f64,
}

impl Roads<'_> {
    fn node(&self, k: usize, j: usize) -> Enu {
        intersect(&self.plan.vertical[k], &self.plan.horizontal[j])
    }
    fn inside(&self, k: usize, j: usize) -> bool {
        let p = self.node(k, j);
        p.x.abs() < self.bound && p.y.abs() < self.bound
    }
    fn step(&self, (k, j): (usize, usize), d: Dir) -> Option<(usize, usize)> {
        let p = self.plan;
        let next = match d {
            Dir::N => (j + 1 < p.horizontal.len() && p.vertical_segment(k, j)).then(|| (k, j + 1)),
            Dir::S => (j > 0 && p.vertical_segment(k, j - 1)).then(|| (k, j - 1)),
            Dir::E => (k + 1 < p.vertical.len() && p.horizontal_segment(j, k)).then(|| (k + 1, j)),
            Dir::W => (k > 0 && p.horizontal_segment(j, k - 1)).then(|| (k - 1, j)),
        }?;
        self.inside(next.0, next.1).then_some(next)
    }
    /// Points along the street from one intersection to the next.
    fn segment(&self, a: (usize, usize), b: (usize, usize), out: &mut Vec<Enu>) {
        let (pa, pb) = (self.node(a.0, a.1), self.node(b.0, b.1));
        let vertical = a.0 == b.0;
        let (t0, t1) = if vertical { (pa.y, pb.y) } else { (pa.x, pb.x) };
        let n = ((t1 - t0).abs() / 2.0).ceil().max(1.0) as usize;
        for i in 1..=n {
            let t = t0 + (t1 - t0) * i as f64 / n as f64;
            out.push(if vertical {
                Enu::new(self.plan.vertical[a.0].pos(t), t)
            } else {
                Enu::new(t, self.plan.horizontal[a.1].pos(t))
            });
        }
    }
    fn lanes_half(&self, a: (usize, usize), b: (usize, usize)) -> f64 {
        if a.0 == b.0 {
            self.plan.vertical[a.0].carriage_half()
        } else {
            self.plan.horizontal[a.1].carriage_half()
        }
    }
}

/// Drives through the city.
pub fn drive(plan: &Plan, config: DriveConfig) -> Result<Drive, DriveError> {
    if config.frames == 0 || config.spacing.is_nan() || config.spacing <= 0.0 {
        return Err(DriveError::Empty);
    }
    let roads = Roads {
        plan,
        bound: plan.half - 60.0,
    };
    let mut d = Draw::new(hash(plan.seed, 0x0064_7269_7665, config.seed as i64, 0));
    let start = config.start.unwrap_or_else(|| {
        Enu::new(
            d.range(-0.5, 0.5) * plan.half,
            d.range(-0.5, 0.5) * plan.half,
        )
    });
    // The nearest intersection with somewhere to go.
    let mut best: Option<((usize, usize), f64)> = None;
    for k in 0..plan.vertical.len() {
        for j in 0..plan.horizontal.len() {
            let p = roads.node(k, j);
            let dist = p.distance(start);
            if best.is_none_or(|(_, bd)| dist < bd)
                && roads.inside(k, j)
                && [Dir::N, Dir::E, Dir::S, Dir::W]
                    .iter()
                    .any(|&dr| roads.step((k, j), dr).is_some())
            {
                best = Some(((k, j), dist));
            }
        }
    }
    let (mut at, _) = best.ok_or(DriveError::NoRoad)?;
    let mut heading = [Dir::N, Dir::E, Dir::S, Dir::W][d.pick(4)];

    // Walk until the route is long enough, remembering each leg's lane offset.
    let need = config.spacing * (config.frames - 1) as f64 + 1.0;
    let mut points = vec![roads.node(at.0, at.1)];
    let mut offsets = vec![0.0];
    let mut length = 0.0;
    let mut guard = 0;
    while length < need && guard < 100_000 {
        guard += 1;
        let turn = d.chance(config.turn_probability);
        let (first, second) = if d.chance(0.5) {
            (heading.left(), heading.right())
        } else {
            (heading.right(), heading.left())
        };
        let order = if turn {
            [first, second, heading, heading.back()]
        } else {
            [heading, first, second, heading.back()]
        };
        // Prefer streets that lead on (no dead ends, so no U-turns).
        let leads_on = |dr: Dir, n: (usize, usize)| {
            [dr, dr.left(), dr.right()]
                .iter()
                .any(|&d2| roads.step(n, d2).is_some())
        };
        let choice = order
            .iter()
            .filter_map(|&dr| roads.step(at, dr).map(|n| (dr, n)))
            .find(|&(dr, n)| leads_on(dr, n))
            .or_else(|| {
                order
                    .iter()
                    .find_map(|&dr| roads.step(at, dr).map(|n| (dr, n)))
            });
        let Some((dir, next)) = choice else {
            break;
        };
        let before = points.len();
        roads.segment(at, next, &mut points);
        let lane = roads.lanes_half(at, next) / 2.0;
        offsets.resize(points.len(), lane);
        for w in points[before - 1..].windows(2) {
            length += w[0].distance(w[1]);
        }
        at = next;
        heading = dir;
    }

    // Frames every `spacing` metres of arc length, in the right-hand lane.
    let mut frames: Vec<Frame> = Vec::with_capacity(config.frames);
    // Its own stream, so that adding it changed no other draw.
    let mut yaw_noise = Draw::new(hash(plan.seed, 0x0079_6177, config.seed as i64, 0));
    let (mut seg, mut acc) = (0usize, 0.0f64);
    let mut prev: Option<Enu> = None;
    for i in 0..config.frames {
        let target = config.spacing * i as f64;
        while seg + 1 < points.len() - 1 && acc + points[seg].distance(points[seg + 1]) < target {
            acc += points[seg].distance(points[seg + 1]);
            seg += 1;
        }
        if seg + 1 >= points.len() {
            break;
        }
        let (a, b) = (points[seg], points[seg + 1]);
        let len = a.distance(b).max(1e-9);
        let f = ((target - acc) / len).clamp(0.0, 1.0);
        let (ex, ey) = ((b.x - a.x) / len, (b.y - a.y) / len);
        let psi = wrap_rad(ex.atan2(ey));
        let lane = offsets[seg + 1];
        // Right of travel is (ey, −ex).
        let position = Enu::new(
            a.x + (b.x - a.x) * f + ey * lane,
            a.y + (b.y - a.y) * f - ex * lane,
        );
        let odometry = match prev {
            None => Enu::new(0.0, 0.0),
            Some(p) => {
                let (dx, dy) = (position.x - p.x, position.y - p.y);
                let s = dx.hypot(dy) * config.odometry_sigma;
                Enu::new(dx + s * gauss(&mut d), dy + s * gauss(&mut d))
            }
        };
        prev = Some(position);
        let compass = wrap_rad(psi + config.compass_sigma_deg.to_radians() * gauss(&mut d));
        let vehicle_odometry = match frames.last() {
            None => VehicleMotion::default(),
            Some(p) => {
                let h = p.truth.heading;
                let v = VehicleMotion::between(Enu::new(0.0, 0.0), h, odometry, psi);
                VehicleMotion {
                    yaw: v.yaw + config.yaw_sigma_deg.to_radians() * gauss(&mut yaw_noise),
                    ..v
                }
            }
        };
        frames.push(Frame {
            index: i,
            time: target / config.speed.max(1e-6),
            truth: Pose {
                position,
                heading: psi,
            },
            camera_heading: wrap_rad(psi + config.mount_yaw_deg.to_radians()),
            odometry,
            vehicle_odometry,
            compass,
        });
    }
    Ok(Drive { config, frames })
}
