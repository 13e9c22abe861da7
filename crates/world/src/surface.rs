//! What covers the ground at a point: the streets' cross-sections, the
//! river and its banks, and each block's ground by its use. The renderers
//! ask this for every pixel of ground they draw.

use crate::layout::{BlockUse, Bracket, Line, Plan, Style, ALLEY_HALF};
use rewag_geo::Enu;

/// What covers the ground at a point.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Surface {
    Asphalt,
    LaneWhite,
    LaneYellow,
    Crosswalk,
    Curb,
    Sidewalk,
    Grass,
    Water,
    Bank,
    Plaza,
    Yard,
    Concrete,
    Parking,
    ParkingLine,
    Path,
}

impl Plan {
    /// The ground cover at `p`.
    pub fn surface(&self, p: Enu) -> Surface {
        self.surface_memo(p, &mut BlockMemo::default())
    }

    /// [`Plan::surface`] with a memo of recently seen blocks, for callers
    /// that query many nearby points.
    pub fn surface_memo(&self, p: Enu, memo: &mut BlockMemo) -> Surface {
        match self.brackets(p) {
            Some((v, h)) => self.surface_in(p, v, h, memo),
            None => Surface::Grass,
        }
    }

    /// The ground cover at `p`, given its brackets (renderers that sweep
    /// rows or columns compute those once per row or column).
    pub fn surface_in(&self, p: Enu, v: Bracket, h: Bracket, memo: &mut BlockMemo) -> Surface {
        // Nearest street of each family, and how far across it p is.
        let (vk, ve) = if p.x - v.lo <= v.hi - p.x {
            (v.k, p.x - v.lo)
        } else {
            (v.k + 1, v.hi - p.x)
        };
        let (hj, he) = if p.y - h.lo <= h.hi - p.y {
            (h.k, p.y - h.lo)
        } else {
            (h.k + 1, h.hi - p.y)
        };
        let vl = &self.vertical[vk];
        let hl = &self.horizontal[hj];
        let v_in = ve < vl.corridor_half() && self.vertical_segment(vk, h.k);
        if let Some(r) = &self.river {
            let off = (p.y - r.centre.pos(p.x)).abs();
            // Bridges carry their street over the water.
            if off < r.half_width + 2.5 && !v_in {
                return if off < r.half_width {
                    Surface::Water
                } else {
                    Surface::Bank
                };
            }
        }
        let h_in = he < hl.corridor_half() && self.horizontal_segment(hj, v.k);
        match (v_in, h_in) {
            (true, true) => {
                let (vc, hc) = (ve < vl.carriage_half(), he < hl.carriage_half());
                match (vc, hc) {
                    (true, true) => Surface::Asphalt,
                    // Crossing the other street's sidewalk: a crosswalk.
                    (true, false) => zebra(ve),
                    (false, true) => zebra(he),
                    (false, false) => Surface::Sidewalk,
                }
            }
            (true, false) => cross_section(vl, ve, p.y, he - hl.corridor_half()),
            (false, true) => cross_section(hl, he, p.x, ve - vl.corridor_half()),
            (false, false) => self.block_ground(p, v, h, memo),
        }
    }

    /// Grid cities have a service alley down the middle of most blocks,
    /// along their long side: `Some((true, x))` for a north–south alley at
    /// x, `Some((false, y))` for an east–west one at y.
    pub fn alley(&self, block_use: BlockUse, v: Bracket, h: Bracket) -> Option<(bool, f64)> {
        if self.style != Style::Grid {
            return None;
        }
        match block_use {
            BlockUse::Houses | BlockUse::Residential | BlockUse::Commercial => {
                let (w, ht) = (v.hi - v.lo, h.hi - h.lo);
                Some(if w < ht {
                    (true, (v.lo + v.hi) / 2.0)
                } else {
                    (false, (h.lo + h.hi) / 2.0)
                })
            }
            _ => None,
        }
    }

    fn block_ground(&self, p: Enu, v: Bracket, h: Bracket, memo: &mut BlockMemo) -> Surface {
        let block_use = memo.get(self, v.k, h.k);
        if let Some((ns, at)) = self.alley(block_use, v, h) {
            let off = if ns {
                (p.x - at).abs()
            } else {
                (p.y - at).abs()
            };
            if off < ALLEY_HALF {
                return Surface::Asphalt;
            }
        }
        match block_use {
            BlockUse::Park => {
                // A few straight paths across parks.
                let a = (p.x * 0.7 + p.y * 0.7).rem_euclid(70.0);
                if a < 2.5 {
                    Surface::Path
                } else {
                    Surface::Grass
                }
            }
            BlockUse::Riverside => {
                let r = self.river.as_ref().expect("riverside blocks need a river");
                let off = (p.y - r.centre.pos(p.x)).abs() - r.half_width;
                if (6.0..9.0).contains(&off) {
                    Surface::Path
                } else {
                    Surface::Grass
                }
            }
            BlockUse::Parking => {
                let (a, b) = (p.x.rem_euclid(2.6), p.y.rem_euclid(16.0));
                if b < 5.0 && a < 0.12 {
                    Surface::ParkingLine
                } else {
                    Surface::Parking
                }
            }
            BlockUse::Houses | BlockUse::Residential => Surface::Yard,
            BlockUse::Industrial => Surface::Concrete,
            BlockUse::Downtown | BlockUse::Commercial => Surface::Plaza,
        }
    }
}

/// The uses of the last few blocks looked at.
#[derive(Debug, Default, Clone)]
pub struct BlockMemo {
    entries: [Option<((usize, usize), BlockUse)>; 4],
    next: usize,
}

impl BlockMemo {
    pub fn get(&mut self, plan: &Plan, k: usize, j: usize) -> BlockUse {
        if let Some((_, u)) = self
            .entries
            .iter()
            .flatten()
            .find(|(key, _)| *key == (k, j))
        {
            return *u;
        }
        let u = plan.block_use(k, j);
        self.entries[self.next] = Some(((k, j), u));
        self.next = (self.next + 1) % self.entries.len();
        u
    }
}

fn zebra(e: f64) -> Surface {
    if e.rem_euclid(1.0) < 0.5 {
        Surface::Crosswalk
    } else {
        Surface::Asphalt
    }
}

/// A street's cross-section at lateral offset `e`, coordinate `along`, with
/// `to_cross` metres to the nearest crossing street's corridor.
fn cross_section(l: &Line, e: f64, along: f64, to_cross: f64) -> Surface {
    let c = l.carriage_half();
    if e < c {
        // No lane lines right at the stop line.
        if to_cross < 1.5 {
            return if (0.3..0.8).contains(&to_cross) {
                Surface::LaneWhite
            } else {
                Surface::Asphalt
            };
        }
        let dash = along.rem_euclid(9.0) < 3.0;
        if l.is_arterial() {
            if e < 0.3 && !(0.08..=0.22).contains(&e) {
                return Surface::LaneYellow;
            }
            if (e - c / 2.0).abs() < 0.08 && dash {
                return Surface::LaneWhite;
            }
        } else if e < 0.08 && dash {
            return Surface::LaneYellow;
        }
        if (e - (c - 0.3)).abs() < 0.08 {
            return Surface::LaneWhite;
        }
        Surface::Asphalt
    } else if e < c + 0.25 {
        Surface::Curb
    } else {
        Surface::Sidewalk
    }
}
