//! The city's plan: street lines, the river, blocks and what stands on them.
//!
//! Streets come in two families of long lines, "vertical" (running roughly
//! north–south, positions x = base + wobble(y)) and "horizontal" (roughly
//! east–west, y = base + wobble(x)). A grid city's lines are straight; an
//! organic city's lines share a smooth family-wide wobble (neighbouring
//! streets bend together and never cross), add a small wobble of their own,
//! and lose some segments (T-junctions, long blocks). An organic city also
//! has a river: a wide wobbly horizontal band with a riverside road on each
//! bank, crossed only by bridge streets.
//!
//! A block lies between two consecutive lines of each family. Its contents
//! (lots, buildings, trees) are a pure function of the seed and the block's
//! indices, generated on demand: only the lines (a few hundred numbers for a
//! 15 km city) are kept in memory.

use crate::hash::{hash, unit, value_noise, Draw};
use rewag_geo::Enu;
use serde::{Deserialize, Serialize};

/// City layout styles.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Style {
    /// Chicago-like: straight, regular streets, towers downtown.
    #[default]
    Grid,
    /// Boston-like: irregular curving streets, a river with bridges and
    /// riverside roads.
    Organic,
}

impl std::str::FromStr for Style {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "grid" => Ok(Self::Grid),
            "organic" => Ok(Self::Organic),
            _ => Err(format!(
                "unknown city style {s:?} (expected grid or organic)"
            )),
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
struct Wave {
    amp: f64,
    k: f64,
    phase: f64,
}

/// One street (or the river's centre line).
#[derive(Debug, Clone, PartialEq)]
pub struct Line {
    pub base: f64,
    waves: [Wave; 3],
    /// Total traffic lanes (2 local, 4 arterial).
    pub lanes: u8,
    /// Sidewalk width on each side, metres.
    pub sidewalk: f64,
    /// Street trees along this street.
    pub trees: bool,
    /// Continues across the river (vertical lines only).
    pub bridge: bool,
    /// Runs along the river bank.
    pub riverside: bool,
}

impl Line {
    /// Position across the line at coordinate `t` along it.
    #[inline]
    pub fn pos(&self, t: f64) -> f64 {
        let mut p = self.base;
        for w in &self.waves {
            if w.amp != 0.0 {
                p += w.amp * (w.k * t + w.phase).sin();
            }
        }
        p
    }

    /// d pos / d t.
    #[inline]
    pub fn slope(&self, t: f64) -> f64 {
        self.waves
            .iter()
            .filter(|w| w.amp != 0.0)
            .map(|w| w.amp * w.k * (w.k * t + w.phase).cos())
            .sum()
    }

    /// Half the width of the carriageway, metres.
    pub fn carriage_half(&self) -> f64 {
        f64::from(self.lanes) * 3.3 / 2.0
    }

    /// Half the width of the whole street: carriageway, curb and sidewalk.
    pub fn corridor_half(&self) -> f64 {
        self.carriage_half() + 0.25 + self.sidewalk
    }

    pub fn is_arterial(&self) -> bool {
        self.lanes >= 4
    }
}

/// The river (organic cities): water where |y − centre(x)| < half width.
#[derive(Debug, Clone, PartialEq)]
pub struct River {
    pub centre: Line,
    pub half_width: f64,
}

/// What a block is used for; drives building size, height and materials.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum BlockUse {
    Downtown,
    Commercial,
    Residential,
    Houses,
    Industrial,
    Park,
    Parking,
    Riverside,
}

/// Facade materials; roofs correlate with them as in real cities.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Facade {
    Glass,
    Concrete,
    Brick,
    Stucco,
    Siding,
    Metal,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Roof {
    Gravel,
    Tar,
    Shingle,
    Tile,
    Metal,
    Green,
}

impl Roof {
    /// Pitched roofs have a ridge along the building's long axis.
    pub fn pitched(self) -> bool {
        matches!(self, Roof::Shingle | Roof::Tile)
    }
}

/// A building: an oriented box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Building {
    pub centre: [f64; 2],
    /// Unit vector along the street frontage.
    pub axis: [f64; 2],
    /// Half-length along `axis`.
    pub half_len: f64,
    /// Half-depth, perpendicular to `axis`.
    pub half_depth: f64,
    pub height: f64,
    pub floor_height: f64,
    /// Window bay width, metres.
    pub bay: f64,
    /// Fraction of a bay and of a floor that is window.
    pub window_w: f64,
    pub window_h: f64,
    pub facade: Facade,
    pub roof: Roof,
    /// Per-building colour jitter, about 1.
    pub tint: [f32; 3],
    /// Ground floor is a shop front.
    pub shopfront: bool,
    pub id: u64,
}

impl Building {
    /// The four footprint corners, counter-clockwise.
    pub fn corners(&self) -> [[f64; 2]; 4] {
        let [ux, uy] = self.axis;
        let (vx, vy) = (-uy, ux);
        let (a, b) = (self.half_len, self.half_depth);
        let c = self.centre;
        [
            [c[0] - ux * a - vx * b, c[1] - uy * a - vy * b],
            [c[0] + ux * a - vx * b, c[1] + uy * a - vy * b],
            [c[0] + ux * a + vx * b, c[1] + uy * a + vy * b],
            [c[0] - ux * a + vx * b, c[1] - uy * a + vy * b],
        ]
    }

    /// Point in the building's own frame (along axis, along normal).
    #[inline]
    pub fn local(&self, p: [f64; 2]) -> [f64; 2] {
        let (dx, dy) = (p[0] - self.centre[0], p[1] - self.centre[1]);
        let [ux, uy] = self.axis;
        [dx * ux + dy * uy, -dx * uy + dy * ux]
    }

    /// Radius of the bounding circle.
    pub fn radius(&self) -> f64 {
        self.half_len.hypot(self.half_depth)
    }
}

/// A tree: a trunk under an ellipsoidal crown.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tree {
    pub centre: [f64; 2],
    pub crown_radius: f64,
    pub crown_base: f64,
    pub top: f64,
    pub tint: f32,
}

/// Everything generated for a region: the buildings and trees on it.
#[derive(Debug, Default, Clone)]
pub struct Scene {
    pub buildings: Vec<Building>,
    pub trees: Vec<Tree>,
}

/// A point between two consecutive lines of a family: the index of the
/// lower one and both lines' positions there.
#[derive(Debug, Clone, Copy)]
pub struct Bracket {
    pub k: usize,
    pub lo: f64,
    pub hi: f64,
}

/// Half the width of a block's service alley, metres.
pub const ALLEY_HALF: f64 = 2.5;

pub(crate) const TAG_LINE_V: u64 = 1;
pub(crate) const TAG_LINE_H: u64 = 2;
const TAG_WAVES: u64 = 3;
const TAG_SEGMENT: u64 = 4;
const TAG_BLOCK: u64 = 5;
const TAG_DENSITY: u64 = 6;
const TAG_INDUSTRY: u64 = 7;
const TAG_PARKS: u64 = 8;
const TAG_RIVER: u64 = 9;

/// The plan of a city: its lines, its river, and the rules that fill blocks.
#[derive(Debug, Clone)]
pub struct Plan {
    pub seed: u64,
    pub style: Style,
    /// Half the side of the (square) city, metres; the city is centred on
    /// the ENU origin.
    pub half: f64,
    pub vertical: Vec<Line>,
    pub horizontal: Vec<Line>,
    pub river: Option<River>,
    /// Index of the south riverside road; the north one is the next line.
    pub river_south: Option<usize>,
    /// Centres of dense districts.
    downtowns: Vec<(Enu, f64)>,
    max_wobble: f64,
}

fn family(seed: u64, tag: u64, style: Style, half: f64) -> Vec<Line> {
    let mut d = Draw::new(hash(seed, tag, 0, 0));
    let (lo, hi) = match style {
        Style::Grid if tag == TAG_LINE_V => (80.0, 140.0),
        Style::Grid => (100.0, 180.0),
        Style::Organic => (70.0, 150.0),
    };
    // The family-wide wobble: two long waves whose phase drifts slowly
    // across the family, so neighbouring lines bend together.
    let mut wd = Draw::new(hash(seed, TAG_WAVES, tag as i64, 0));
    let organic = style == Style::Organic;
    let long = [
        (
            if organic { wd.range(20.0, 40.0) } else { 0.0 },
            wd.range(800.0, 1600.0),
            wd.range(0.0, 6.3),
            wd.range(500.0, 900.0),
        ),
        (
            if organic { wd.range(8.0, 18.0) } else { 0.0 },
            wd.range(350.0, 700.0),
            wd.range(0.0, 6.3),
            wd.range(300.0, 600.0),
        ),
    ];
    let mut lines = Vec::new();
    let mut base = -half - 300.0 + d.range(0.0, lo);
    let mut since_arterial = 0;
    let arterial_every = if organic { 9 } else { 6 };
    while base < half + 300.0 {
        let arterial = since_arterial >= arterial_every && d.chance(0.5);
        since_arterial = if arterial { 0 } else { since_arterial + 1 };
        let own_amp = if organic { d.range(0.0, 5.0) } else { 0.0 };
        let own_len = d.range(160.0, 420.0);
        let waves = [
            Wave {
                amp: long[0].0,
                k: std::f64::consts::TAU / long[0].1,
                phase: long[0].2 + base / long[0].3,
            },
            Wave {
                amp: long[1].0,
                k: std::f64::consts::TAU / long[1].1,
                phase: long[1].2 + base / long[1].3,
            },
            Wave {
                amp: own_amp,
                k: std::f64::consts::TAU / own_len,
                phase: d.range(0.0, 6.3),
            },
        ];
        lines.push(Line {
            base,
            waves,
            lanes: if arterial { 4 } else { 2 },
            sidewalk: if arterial {
                d.range(3.5, 5.0)
            } else {
                d.range(2.0, 3.5)
            },
            trees: d.chance(if arterial { 0.5 } else { 0.7 }),
            bridge: arterial || d.chance(0.25),
            riverside: false,
        });
        base += d.range(lo, hi) + if arterial { 10.0 } else { 0.0 };
    }
    lines
}

/// Intersection of vertical line `v` and horizontal line `h`.
pub fn intersect(v: &Line, h: &Line) -> Enu {
    // Fixed point: the wobble slopes multiply to well under 1.
    let (mut x, mut y) = (v.base, h.base);
    for _ in 0..12 {
        let nx = v.pos(y);
        let ny = h.pos(nx);
        let done = (nx - x).abs() < 1e-9 && (ny - y).abs() < 1e-9;
        x = nx;
        y = ny;
        if done {
            break;
        }
    }
    Enu::new(x, y)
}

/// Index k of the line with pos_k(t) ≤ c < pos_{k+1}(t), if both exist.
pub fn bracket(lines: &[Line], c: f64, t: f64) -> Option<Bracket> {
    if lines.len() < 2 {
        return None;
    }
    let mut k = lines.partition_point(|l| l.base <= c).saturating_sub(1);
    while k + 1 < lines.len() && lines[k + 1].pos(t) <= c {
        k += 1;
    }
    while k > 0 && lines[k].pos(t) > c {
        k -= 1;
    }
    if k + 1 >= lines.len() || lines[k].pos(t) > c {
        return None;
    }
    Some(Bracket {
        k,
        lo: lines[k].pos(t),
        hi: lines[k + 1].pos(t),
    })
}

impl Plan {
    pub fn new(seed: u64, style: Style, size: f64) -> Self {
        let half = size / 2.0;
        let vertical = family(seed, TAG_LINE_V, style, half);
        let mut horizontal = family(seed, TAG_LINE_H, style, half);
        let (mut river, mut river_south) = (None, None);
        let mut d = Draw::new(hash(seed, TAG_RIVER, 0, 0));
        if style == Style::Organic {
            let base = d.range(-0.2, 0.2) * size.min(4000.0);
            let half_width = d.range(55.0, 100.0);
            // The river follows the family wobble at its own base.
            let mut centre = horizontal
                .iter()
                .min_by(|a, b| (a.base - base).abs().total_cmp(&(b.base - base).abs()))
                .cloned()
                .expect("a city has lines");
            let shift = base - centre.base;
            centre.base = base;
            for w in &mut centre.waves[..2] {
                w.phase += shift / 700.0;
            }
            centre.waves[2].amp = 0.0;
            let road = |side: f64| {
                let mut l = centre.clone();
                l.lanes = 2;
                l.sidewalk = 3.0;
                l.trees = true;
                l.riverside = true;
                l.base = base + side * (half_width + 14.0 + l.carriage_half() + 0.25 + l.sidewalk);
                l
            };
            let (south, north) = (road(-1.0), road(1.0));
            let keep_out = half_width + 60.0;
            horizontal.retain(|l| (l.base - base).abs() > keep_out + 20.0);
            horizontal.push(south);
            horizontal.push(north);
            horizontal.sort_by(|a, b| a.base.total_cmp(&b.base));
            river_south = horizontal.iter().position(|l| l.riverside);
            river = Some(River { centre, half_width });
        }
        // Downtowns: the main one near the centre (beside the river in an
        // organic city), smaller ones elsewhere in large cities.
        let main = match &river {
            Some(r) => Enu::new(
                d.range(-0.15, 0.15) * size,
                r.centre.base + r.half_width + 250.0,
            ),
            None => Enu::new(d.range(-0.05, 0.05) * size, d.range(-0.05, 0.05) * size),
        };
        let mut downtowns = vec![(main, (0.18 * size).clamp(350.0, 1300.0))];
        let extra = ((size / 3000.0).powi(2) as usize).min(12);
        for _ in 0..extra {
            downtowns.push((
                Enu::new(d.range(-half, half), d.range(-half, half)),
                d.range(250.0, 550.0),
            ));
        }
        let max_wobble = vertical
            .iter()
            .chain(&horizontal)
            .map(|l| l.waves.iter().map(|w| w.amp.abs()).sum::<f64>())
            .fold(0.0, f64::max);
        Self {
            seed,
            style,
            half,
            vertical,
            horizontal,
            river,
            river_south,
            downtowns,
            max_wobble,
        }
    }

    /// Whether vertical line `k` runs between horizontal lines `j` and `j+1`.
    pub fn vertical_segment(&self, k: usize, j: usize) -> bool {
        let line = &self.vertical[k];
        if Some(j) == self.river_south {
            return line.bridge;
        }
        self.style == Style::Grid
            || line.is_arterial()
            || unit(hash(self.seed, TAG_SEGMENT, k as i64, j as i64)) > 0.12
    }

    /// Whether horizontal line `j` runs between vertical lines `k` and `k+1`.
    pub fn horizontal_segment(&self, j: usize, k: usize) -> bool {
        let line = &self.horizontal[j];
        self.style == Style::Grid
            || line.is_arterial()
            || line.riverside
            || unit(hash(self.seed, TAG_SEGMENT, -(j as i64) - 1, k as i64)) > 0.12
    }

    /// Building density in [0, 1] at a point.
    pub fn density(&self, p: Enu) -> f64 {
        let core = self
            .downtowns
            .iter()
            .enumerate()
            .map(|(i, (c, r))| {
                let w = if i == 0 { 1.0 } else { 0.75 };
                w * (-(p.distance(*c) / r).powi(2)).exp()
            })
            .fold(0.0, f64::max);
        let n = value_noise(self.seed, TAG_DENSITY, p.x, p.y, 1400.0);
        (0.85 * core + 0.6 * (n - 0.3)).clamp(0.0, 1.0)
    }

    /// The use of block (k, j).
    pub fn block_use(&self, k: usize, j: usize) -> BlockUse {
        if Some(j) == self.river_south {
            return BlockUse::Riverside;
        }
        let c = Enu::new(
            (self.vertical[k].base + self.vertical[k + 1].base) / 2.0,
            (self.horizontal[j].base + self.horizontal[j + 1].base) / 2.0,
        );
        let r = unit(hash(self.seed, TAG_BLOCK, k as i64, j as i64));
        // Main streets draw shops and flats to the blocks along them.
        let on_arterial = [
            &self.vertical[k],
            &self.vertical[k + 1],
            &self.horizontal[j],
            &self.horizontal[j + 1],
        ]
        .iter()
        .any(|l| l.is_arterial());
        let d = (self.density(c) + if on_arterial { 0.15 } else { 0.0 }).min(1.0);
        let parks = value_noise(self.seed, TAG_PARKS, c.x, c.y, 900.0);
        if r < 0.04 || parks > 0.82 {
            return BlockUse::Park;
        }
        let industry = value_noise(self.seed, TAG_INDUSTRY, c.x, c.y, 2200.0);
        if d < 0.45 && industry > 0.74 {
            return if r < 0.15 {
                BlockUse::Parking
            } else {
                BlockUse::Industrial
            };
        }
        match d {
            d if d > 0.68 => {
                if r < 0.08 {
                    BlockUse::Parking
                } else {
                    BlockUse::Downtown
                }
            }
            d if d > 0.42 => {
                if r < 0.07 {
                    BlockUse::Parking
                } else {
                    BlockUse::Commercial
                }
            }
            d if d > 0.2 => BlockUse::Residential,
            _ => BlockUse::Houses,
        }
    }

    /// Which vertical/horizontal lines bracket `p`.
    pub fn brackets(&self, p: Enu) -> Option<(Bracket, Bracket)> {
        // Horizontal lines depend on x, vertical lines on y.
        let v = bracket(&self.vertical, p.x, p.y)?;
        let h = bracket(&self.horizontal, p.y, p.x)?;
        Some((v, h))
    }

    /// Every block whose contents may reach into the rectangle.
    pub fn blocks_in(&self, min: Enu, max: Enu) -> impl Iterator<Item = (usize, usize)> + '_ {
        let m = self.max_wobble + 10.0;
        let range = |lines: &[Line], lo: f64, hi: f64| {
            let a = lines.partition_point(|l| l.base < lo - m).saturating_sub(1);
            let b = lines
                .partition_point(|l| l.base <= hi + m)
                .min(lines.len() - 1);
            a..b
        };
        let ks = range(&self.vertical, min.x, max.x);
        let js = range(&self.horizontal, min.y, max.y);
        ks.flat_map(move |k| js.clone().map(move |j| (k, j)))
    }

    /// The buildings and trees of every block reaching into the rectangle.
    pub fn scene(&self, min: Enu, max: Enu, out: &mut Scene) {
        out.buildings.clear();
        out.trees.clear();
        for (k, j) in self.blocks_in(min, max) {
            self.block_contents(k, j, out);
        }
    }

    /// Generates block (k, j)'s buildings and trees into `out`.
    pub fn block_contents(&self, k: usize, j: usize, out: &mut Scene) {
        crate::blocks::fill(self, k, j, out);
    }
}
