//! Filling a block: lots along each street frontage, a building on each lot,
//! street trees on the sidewalks, trees in parks and yards.
//!
//! Sizes, heights and materials follow the block's use, with the
//! correlations of real cities: glass and concrete towers with flat gravel
//! roofs downtown, brick and concrete mid-rise with tar roofs, brick,
//! stucco and siding houses with pitched shingle or tile roofs, metal sheds
//! with metal roofs in industrial areas.

use crate::hash::{hash, Draw};
use crate::layout::{
    intersect, BlockUse, Bracket, Building, Facade, Line, Plan, Roof, Scene, Tree, ALLEY_HALF,
};
use rewag_geo::Enu;

const TAG_CONTENTS: u64 = 0x0062_6c6f_636b;

/// Lot and building parameters of a block use.
struct Zoning {
    frontage: (f64, f64),
    gap: (f64, f64),
    depth: (f64, f64),
    setback: (f64, f64),
    height: (f64, f64),
    facades: &'static [Facade],
}

fn zoning(u: BlockUse) -> Option<Zoning> {
    use Facade::*;
    Some(match u {
        BlockUse::Downtown => Zoning {
            frontage: (22.0, 45.0),
            gap: (0.0, 3.0),
            depth: (18.0, 34.0),
            setback: (0.0, 2.0),
            height: (35.0, 150.0),
            facades: &[Glass, Glass, Concrete, Glass, Concrete, Brick],
        },
        BlockUse::Commercial => Zoning {
            frontage: (10.0, 28.0),
            gap: (0.0, 0.5),
            depth: (14.0, 26.0),
            setback: (0.0, 1.0),
            height: (8.0, 32.0),
            facades: &[Brick, Concrete, Brick, Stucco, Glass],
        },
        BlockUse::Residential => Zoning {
            frontage: (8.0, 18.0),
            gap: (0.0, 2.5),
            depth: (11.0, 17.0),
            setback: (1.5, 4.0),
            height: (6.0, 14.0),
            facades: &[Brick, Siding, Stucco, Brick],
        },
        BlockUse::Houses => Zoning {
            frontage: (12.0, 20.0),
            gap: (3.0, 8.0),
            depth: (9.0, 13.0),
            setback: (5.0, 9.0),
            height: (5.0, 9.0),
            facades: &[Siding, Siding, Stucco, Brick],
        },
        BlockUse::Industrial => Zoning {
            frontage: (30.0, 75.0),
            gap: (8.0, 20.0),
            depth: (20.0, 40.0),
            setback: (6.0, 14.0),
            height: (6.0, 13.0),
            facades: &[Metal, Metal, Concrete],
        },
        BlockUse::Park | BlockUse::Parking | BlockUse::Riverside => return None,
    })
}

fn roof_for(f: Facade, height: f64, d: &mut Draw) -> Roof {
    match f {
        Facade::Glass => {
            if d.chance(0.15) {
                Roof::Green
            } else {
                Roof::Gravel
            }
        }
        Facade::Concrete => {
            if d.chance(0.5) {
                Roof::Gravel
            } else {
                Roof::Tar
            }
        }
        Facade::Metal => {
            if d.chance(0.7) {
                Roof::Metal
            } else {
                Roof::Tar
            }
        }
        Facade::Brick if height > 15.0 => Roof::Tar,
        Facade::Brick => {
            if d.chance(0.4) {
                Roof::Tar
            } else {
                Roof::Shingle
            }
        }
        Facade::Stucco => {
            if d.chance(0.5) {
                Roof::Tile
            } else {
                Roof::Shingle
            }
        }
        Facade::Siding => Roof::Shingle,
    }
}

/// One side of a block along a street line.
struct Edge<'a> {
    line: &'a Line,
    /// The line runs north–south (positions are x = pos(y)).
    vertical: bool,
    t0: f64,
    t1: f64,
    /// +1 if the block is on the side of increasing position.
    side: f64,
    /// Whether the street is really there (else buildings reach its centre).
    street: bool,
}

impl Edge<'_> {
    fn point(&self, t: f64) -> [f64; 2] {
        let p = self.line.pos(t);
        if self.vertical {
            [p, t]
        } else {
            [t, p]
        }
    }
    /// Unit tangent (increasing t) and the unit normal into the block.
    fn frame(&self, t: f64) -> ([f64; 2], [f64; 2]) {
        let s = self.line.slope(t);
        let n = (1.0 + s * s).sqrt();
        let (tan, across) = if self.vertical {
            ([s / n, 1.0 / n], [1.0 / n, -s / n])
        } else {
            ([1.0 / n, s / n], [-s / n, 1.0 / n])
        };
        (tan, [across[0] * self.side, across[1] * self.side])
    }
    fn inset(&self) -> f64 {
        if self.street {
            self.line.corridor_half()
        } else {
            0.0
        }
    }
}

pub fn fill(plan: &Plan, k: usize, j: usize, out: &mut Scene) {
    let (v0, v1) = (&plan.vertical[k], &plan.vertical[k + 1]);
    let (h0, h1) = (&plan.horizontal[j], &plan.horizontal[j + 1]);
    let sw = intersect(v0, h0);
    let se = intersect(v1, h0);
    let ne = intersect(v1, h1);
    let nw = intersect(v0, h1);
    let block_use = plan.block_use(k, j);
    let mut d = Draw::new(hash(plan.seed, TAG_CONTENTS, k as i64, j as i64));
    let edges = [
        Edge {
            line: v0,
            vertical: true,
            t0: sw.y,
            t1: nw.y,
            side: 1.0,
            street: plan.vertical_segment(k, j),
        },
        Edge {
            line: v1,
            vertical: true,
            t0: se.y,
            t1: ne.y,
            side: -1.0,
            street: plan.vertical_segment(k + 1, j),
        },
        Edge {
            line: h0,
            vertical: false,
            t0: sw.x,
            t1: se.x,
            side: 1.0,
            street: plan.horizontal_segment(j, k),
        },
        Edge {
            line: h1,
            vertical: false,
            t0: nw.x,
            t1: ne.x,
            side: -1.0,
            street: plan.horizontal_segment(j + 1, k),
        },
    ];
    let width = (se.x - sw.x).min(ne.x - nw.x);
    let height = (nw.y - sw.y).min(ne.y - se.y);

    // Street trees on every side with a tree-lined street.
    for e in &edges {
        if !(e.street && e.line.trees) || block_use == BlockUse::Riverside && !e.line.riverside {
            continue;
        }
        let off = e.line.carriage_half() + 0.25 + 0.9;
        let (start, end) = (e.t0 + 12.0, e.t1 - 12.0);
        let mut t = start + d.range(0.0, 6.0);
        while t < end {
            let (_, n) = e.frame(t);
            let p = e.point(t);
            out.trees
                .push(tree([p[0] + n[0] * off, p[1] + n[1] * off], &mut d, 1.0));
            t += d.range(8.0, 13.0);
        }
    }

    // Grid blocks keep their middle free for the alley (see Plan::alley).
    let alley = plan
        .alley(
            block_use,
            Bracket {
                k,
                lo: sw.x,
                hi: se.x,
            },
            Bracket {
                k: j,
                lo: sw.y,
                hi: nw.y,
            },
        )
        .map(|a| a.0);
    match zoning(block_use) {
        Some(z) => buildings(
            &edges, &z, block_use, width, height, alley, &mut d, k, j, out,
        ),
        None => {
            // Keep riverside trees out of the water and off the bank path.
            let keep = |c: [f64; 2]| match &plan.river {
                Some(r) if block_use == BlockUse::Riverside => {
                    let off = (c[1] - r.centre.pos(c[0])).abs() - r.half_width;
                    off > 4.0 && !(4.0..11.0).contains(&off)
                }
                _ => true,
            };
            open_ground(block_use, [sw, se, ne, nw], &edges, &mut d, keep, out)
        }
    }
}

fn tree(c: [f64; 2], d: &mut Draw, scale: f64) -> Tree {
    let r = d.range(2.0, 3.8) * scale;
    let top = d.range(6.0, 11.0) * scale.sqrt();
    Tree {
        centre: c,
        crown_radius: r,
        crown_base: (top - 2.0 * r).max(1.8),
        top,
        tint: d.range(0.8, 1.15) as f32,
    }
}

#[allow(clippy::too_many_arguments)]
fn buildings(
    edges: &[Edge; 4],
    z: &Zoning,
    block_use: BlockUse,
    width: f64,
    height: f64,
    alley: Option<bool>,
    d: &mut Draw,
    k: usize,
    j: usize,
    out: &mut Scene,
) {
    // Vertical edges run the full length between the horizontal streets'
    // insets; horizontal edges fill what is left between them.
    let mut used_depth = [0.0f64; 2];
    for (ei, e) in edges.iter().enumerate() {
        let across = if e.vertical { width } else { height };
        // Lots backing onto an alley stop short of it and get a garage there.
        let on_alley = alley == Some(e.vertical);
        let reserve = if on_alley { ALLEY_HALF + 7.5 } else { 1.0 };
        let max_depth = (across / 2.0 - e.inset() - reserve).max(0.0);
        let (lo_cap, hi_cap) = if e.vertical {
            (edges[2].inset(), edges[3].inset())
        } else {
            (
                edges[0].inset() + used_depth[0] + 1.0,
                edges[1].inset() + used_depth[1] + 1.0,
            )
        };
        let (start, end) = (e.t0 + lo_cap, e.t1 - hi_cap);
        if end - start < 6.0 || max_depth < 6.0 {
            continue;
        }
        let setback = d.range(z.setback.0, z.setback.1).min(max_depth / 3.0);
        let depth = d.range(z.depth.0, z.depth.1).min(max_depth - setback);
        if depth < 5.0 {
            continue;
        }
        if e.vertical {
            used_depth[ei] = setback + depth;
        }
        let mut t = start;
        while end - t > 6.0 {
            let frontage = d.range(z.frontage.0, z.frontage.1).min(end - t);
            let gap = d.range(z.gap.0, z.gap.1);
            let built = frontage - gap;
            if built >= 5.0 {
                let mid = t + frontage / 2.0;
                let (tan, n) = e.frame(mid);
                let p = e.point(mid);
                let front = e.inset() + setback;
                let centre = [
                    p[0] + n[0] * (front + depth / 2.0),
                    p[1] + n[1] * (front + depth / 2.0),
                ];
                out.buildings.push(building(
                    centre,
                    tan,
                    built / 2.0,
                    depth / 2.0,
                    z,
                    block_use,
                    d,
                    k,
                    j,
                ));
                if on_alley && block_use != BlockUse::Commercial && d.chance(0.6) {
                    let g = across / 2.0 - ALLEY_HALF - 3.5;
                    let gc = [p[0] + n[0] * g, p[1] + n[1] * g];
                    let mut garage =
                        building(gc, tan, d.range(2.8, 3.5), 3.0, z, block_use, d, k, j);
                    garage.height = d.range(2.6, 3.4);
                    garage.shopfront = false;
                    out.buildings.push(garage);
                }
                if block_use == BlockUse::Houses && d.chance(0.7) {
                    let back = front + depth + d.range(3.0, 7.0);
                    if back + 3.0 < across / 2.0 {
                        let c = [
                            p[0] + n[0] * back + tan[0] * d.range(-4.0, 4.0),
                            p[1] + n[1] * back + tan[1] * d.range(-4.0, 4.0),
                        ];
                        out.trees.push(tree(c, d, 1.1));
                    }
                }
            }
            t += frontage;
        }
    }
}

#[allow(clippy::too_many_arguments)]
fn building(
    centre: [f64; 2],
    axis: [f64; 2],
    half_len: f64,
    half_depth: f64,
    z: &Zoning,
    block_use: BlockUse,
    d: &mut Draw,
    k: usize,
    j: usize,
) -> Building {
    // Heights skew low: a few towers among many shorter buildings.
    let u = d.f();
    let height = z.height.0 + (z.height.1 - z.height.0) * u * u * u.max(0.3);
    let facade = z.facades[d.pick(z.facades.len())];
    let roof = roof_for(facade, height, d);
    let t = [
        d.range(0.85, 1.15) as f32,
        d.range(0.9, 1.1) as f32,
        d.range(0.85, 1.15) as f32,
    ];
    Building {
        centre,
        axis,
        half_len,
        half_depth,
        height,
        floor_height: if facade == Facade::Glass {
            d.range(3.6, 4.2)
        } else {
            d.range(2.9, 3.6)
        },
        bay: d.range(2.4, 4.2),
        window_w: if facade == Facade::Glass {
            0.9
        } else {
            d.range(0.35, 0.6)
        },
        window_h: if facade == Facade::Glass {
            0.8
        } else {
            d.range(0.4, 0.6)
        },
        facade,
        roof,
        tint: t,
        shopfront: matches!(block_use, BlockUse::Commercial | BlockUse::Downtown) && d.chance(0.7),
        id: hash(
            k as u64,
            j as u64,
            centre[0].to_bits() as i64,
            centre[1].to_bits() as i64,
        ),
    }
}

fn open_ground(
    block_use: BlockUse,
    corners: [Enu; 4],
    edges: &[Edge; 4],
    d: &mut Draw,
    keep: impl Fn([f64; 2]) -> bool,
    out: &mut Scene,
) {
    let [sw, se, ne, nw] = corners;
    // Bilinear points inside the block, away from the streets.
    let margin_x = edges[0].inset().max(edges[1].inset()) + 4.0;
    let margin_y = edges[2].inset().max(edges[3].inset()) + 4.0;
    let w = (se.x - sw.x).min(ne.x - nw.x) - 2.0 * margin_x;
    let h = (nw.y - sw.y).min(ne.y - se.y) - 2.0 * margin_y;
    if w <= 0.0 || h <= 0.0 {
        return;
    }
    let count = match block_use {
        BlockUse::Park => (w * h / 140.0) as usize,
        BlockUse::Riverside => (w * h / 400.0) as usize,
        _ => (w * h / 2500.0) as usize,
    }
    .min(400);
    for _ in 0..count {
        let (a, b) = (d.f(), d.f());
        let x0 = sw.x + (se.x - sw.x) * a;
        let x1 = nw.x + (ne.x - nw.x) * a;
        let y0 = sw.y + (nw.y - sw.y) * b;
        let y1 = se.y + (ne.y - se.y) * b;
        let x = x0 + (x1 - x0) * b;
        let y = y0 + (y1 - y0) * a;
        let (cx, cy) = ((sw.x + ne.x) / 2.0, (sw.y + ne.y) / 2.0);
        // Pull towards the centre so trees stay clear of sidewalks.
        let sx = (w / (w + 2.0 * margin_x)).min(1.0);
        let sy = (h / (h + 2.0 * margin_y)).min(1.0);
        let c = [cx + (x - cx) * sx, cy + (y - cy) * sy];
        let t = tree(c, d, 1.2);
        if keep(c) {
            out.trees.push(t);
        }
    }
}
