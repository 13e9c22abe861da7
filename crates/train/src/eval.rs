//! Retrieval metrics on a held-out city: recall@1, @5, @1% and hit rate.
//!
//! Each query is a ground view at a road pose; every tile of a grid over
//! the city is a candidate. For the pose-aware models a candidate tile is
//! scored at the query's true heading and the best of a 3×3 grid of in-tile
//! offsets (δ ∈ {−⅓, 0, ⅓}², as the particles spread in that tile would see
//! it), through the exact shortcut; [`recall`] takes another grid too
//! (1×1: the tile centre only). On a grid of overlapping tiles the particles
//! in a tile span only its cell, so the offsets shrink with the stride
//! (stride T/2: δ ∈ {−⅙, 0, ⅙}²). The true tile is the one containing the
//! pose; a hit is a top-1 tile that is the true tile or one of its eight
//! neighbours (which share the view's surroundings, as VIGOR's
//! semi-positives do) — one stride away, so on an overlapping grid a hit
//! is a top-1 tile within half a tile of the true one.

use crate::pairs::{on_road, road_position};
use image::RgbImage;
use rand::Rng;
use rewag_geo::{Enu, TileGrid, TileId, TileLocation};
use rewag_net::shortcut::{FrameScorer, TileCoefficients};
use rewag_net::turn::bracketing_poses;
use rewag_net::Model;
use rewag_world::{Camera, City, Condition};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Recall {
    pub queries: usize,
    pub tiles: usize,
    pub r1: f64,
    pub r5: f64,
    pub r1pct: f64,
    pub hit: f64,
    /// RMS over queries of (best candidate's score − the score of the true
    /// tile at the true pose): how far below the best the truth falls, in
    /// similarity units — the σ a Gaussian likelihood on (s_max − s) should
    /// have for this model (`DESIGN.md` §4).
    #[serde(default)]
    pub gap: f64,
    /// Recall@1% of the queries whose true tile is centred on a road, and
    /// of the others (the true tile's centre is within half a tile of the
    /// road pose either way): a model that saw only road-centred tiles in
    /// training ranks the two kinds very differently.
    #[serde(default)]
    pub r1pct_road_centred: f64,
    #[serde(default)]
    pub r1pct_off_road_centred: f64,
    /// Mean over queries of the fraction of the other tiles the true tile
    /// outscores (ties count against it; chance ½). Unlike recall it moves
    /// with every rank, so it tells a weak model from a slightly less weak
    /// one; recall@1% ≥ 80% needs it near 0.99.
    #[serde(default)]
    pub beaten: f64,
    /// Mean over queries and tiles of the spread (max − min) of a tile's
    /// scores over the offset grid: how much the score depends on where in
    /// the tile the camera is said to be. 0 for a model without the offset
    /// input or a 1 × 1 grid; a pose-aware model near 0 has learnt to
    /// ignore its offset input.
    #[serde(default)]
    pub offset_span: f64,
    /// Fraction of queries whose true tile is outscored by at least half
    /// of the other tiles: frames that tell a filter the truth is less
    /// likely than a typical wrong place. A few such frames in a row cut
    /// the particles at the truth, so this tail, not the mean rank or
    /// recall, is what a drive that fails to converge shows
    /// (docs/experiments/heading-bins.md).
    #[serde(default)]
    pub bottom_half: f64,
    /// Fraction of queries whose pose is near its true tile's edge (an
    /// offset component of at least [`NEAR_EDGE`]), and [`Recall::bottom_half`]
    /// over those alone (`None` when there are none, as on a grid of
    /// overlapping tiles, whose nearest centre is always within a quarter
    /// tile). A model trained on positives centred near the pose can see
    /// such views as foreign to their own tile (heading-bins.md).
    #[serde(default)]
    pub near_edge: f64,
    #[serde(default)]
    pub bottom_half_near_edge: Option<f64>,
}

/// The offset component, in tiles, from which a pose counts as near its
/// tile's edge: within a tenth of a tile of it.
pub const NEAR_EDGE: f64 = 0.4;

/// Unit descriptors of every tile of `grid`, row-major [tiles × turns × D]
/// (one turn per heading bin of the model, one when its tiles are north-up).
pub fn tile_descriptors(
    model: &Model,
    city: &City,
    grid: &TileGrid,
    px: u32,
    batch: usize,
) -> Vec<f32> {
    let c = &model.config;
    let tiles: Vec<TileId> = grid.tiles().collect();
    let ups = c.turn_ups();
    let mut out = Vec::with_capacity(tiles.len() * c.turns() * model.descriptor_len());
    for chunk in tiles.chunks(batch.max(1)) {
        let imgs: Vec<RgbImage> = chunk
            .iter()
            .flat_map(|&t| {
                if ups.is_empty() {
                    vec![city.tile(grid, t, px, Condition::Sunny)]
                } else {
                    let side = grid.tile_side();
                    city.squares_turned(grid.centre(t), side, px, &ups, Condition::Sunny)
                }
            })
            .collect();
        let refs: Vec<&RgbImage> = imgs.iter().collect();
        out.extend(model.tile_descriptors(&refs));
    }
    out
}

/// How many of `tiles` candidates make their top 1% (at least one).
pub fn top_one_percent(tiles: usize) -> usize {
    ((tiles as f64) * 0.01).ceil().max(1.0) as usize
}

/// The side of the offset grid of the retrieval protocol (3 × 3).
pub const ISSUE_OFFSETS: usize = 3;

/// The in-tile offsets (one axis) at the centres of `n` equal cells:
/// n = 1 gives {0}, n = 3 gives {−⅓, 0, ⅓}.
pub fn cell_centres(n: usize) -> Vec<f32> {
    let n = n.max(1);
    (0..n).map(|k| (k as f32 + 0.5) / n as f32 - 0.5).collect()
}

/// The in-tile offsets (one axis) at the centres of `per_axis` cells
/// dividing the part of a tile of `grid` a particle can be in (all of it
/// unless the tiles overlap).
pub fn tile_offsets(grid: &TileGrid, per_axis: usize) -> Vec<f32> {
    let reach = (grid.stride() / grid.tile_side()) as f32;
    cell_centres(per_axis)
        .into_iter()
        .map(|d| d * reach)
        .collect()
}

/// A random road pose inside `grid` and a random heading: where a
/// retrieval query is taken. `None` when the pose falls outside every tile.
pub fn road_query(
    city: &City,
    grid: &TileGrid,
    rng: &mut impl Rng,
) -> Option<(Enu, TileLocation, f64)> {
    let (lo, hi) = grid.bounds();
    let p = loop {
        let p = road_position(city, rng);
        if p.x > lo.x && p.x < hi.x && p.y > lo.y && p.y < hi.y {
            break p;
        }
    };
    let truth = grid.locate(p)?;
    Some((p, truth, rng.random_range(0.0..std::f64::consts::TAU)))
}

/// One query view scored against every tile.
pub struct QueryScores {
    /// Each tile's score, row-major as the grid: for a pose-aware model the
    /// best over the offsets at the query's heading.
    pub scores: Vec<f32>,
    /// The true tile's score at the true heading and offset.
    pub at_truth: f32,
    /// Mean over tiles of max − min score over the offsets.
    pub offset_span: f64,
}

/// Scores the view of `scorer` ([`Model::frame_scorer`] of a view taken at
/// `heading` in `truth`) against the unit
/// descriptors `tiles` [tiles × turns × D] of `grid` ([`tile_descriptors`]),
/// each tile in the turn nearest the heading (and the next, weighed, when
/// the model blends turns: `NetConfig::turn_blend`) and at the best of the
/// in-tile `offsets` (one axis, as fractions of the tile side).
pub fn score_query(
    model: &Model,
    grid: &TileGrid,
    tiles: &[f32],
    scorer: &FrameScorer,
    heading: f64,
    truth: TileLocation,
    offsets: &[f32],
) -> QueryScores {
    let c = &model.config;
    let dim = model.descriptor_len();
    let turns = c.turns();
    let n = tiles.len() / (dim * turns).max(1);
    // The turns a pose at this heading is scored in, and their weights;
    // the turn depends on the heading alone, not on the offset.
    let scored: Vec<(usize, Option<f64>, f32)> =
        bracketing_poses(c.heading_bins, heading, 0.0, 0.0)
            .into_iter()
            .take(if c.turn_blend { 2 } else { 1 })
            .map(|(turn, w)| {
                let up = (c.heading_bins > 0).then_some(turn.up);
                (turn.bin, up, if c.turn_blend { w } else { 1.0 })
            })
            .collect();
    let coefficients = |t: usize| -> Vec<TileCoefficients> {
        scored
            .iter()
            .map(|&(bin, _, _)| {
                let r = t * turns + bin;
                scorer.tile(&tiles[r * dim..(r + 1) * dim])
            })
            .collect()
    };
    let score = |coef: &[TileCoefficients], dx: f64, dy: f64| -> f32 {
        coef.iter()
            .zip(&scored)
            .map(|(k, &(_, up, w))| w * scorer.similarity(k, c.encode_in(up, heading, dx, dy)))
            .sum()
    };
    let mut spans = 0.0f64;
    let scores: Vec<f32> = (0..n)
        .map(|t| {
            let coef = coefficients(t);
            let (worst, best) = offsets
                .iter()
                .flat_map(|&dx| offsets.iter().map(move |&dy| (dx, dy)))
                .map(|(dx, dy)| score(&coef, f64::from(dx), f64::from(dy)))
                .fold((f32::MAX, f32::MIN), |(w, b), s| (w.min(s), b.max(s)));
            spans += f64::from(best - worst);
            best
        })
        .collect();
    let ti = grid
        .index(truth.tile)
        .expect("the true tile is in the grid");
    let at_truth = score(&coefficients(ti), truth.offset.dx, truth.offset.dy);
    QueryScores {
        scores,
        at_truth,
        offset_span: spans / n.max(1) as f64,
    }
}

/// Recall of `queries` random road views (FOV, size, condition given),
/// pose-aware candidates scored at the best of an `offsets_per_axis`² grid
/// of cell centres ([`ISSUE_OFFSETS`] for the issue's protocol; 1: the tile
/// centre only), the cells dividing the part of the tile a particle can be
/// in (all of it unless the tiles overlap).
#[allow(clippy::too_many_arguments)]
pub fn recall(
    model: &Model,
    city: &City,
    grid: &TileGrid,
    tiles: &[f32],
    queries: usize,
    fov_deg: f64,
    view: [u32; 2],
    condition: Condition,
    offsets_per_axis: usize,
    rng: &mut impl Rng,
) -> Recall {
    let poses = (0..queries).filter_map(|_| road_query(city, grid, rng).map(|(p, _, h)| (p, h)));
    recall_at(
        model,
        city,
        grid,
        tiles,
        poses,
        fov_deg,
        view,
        condition,
        offsets_per_axis,
    )
}

/// [`recall`] of views taken at the given poses (position, camera heading)
/// instead of random ones: e.g. a drive's frames, which look along their
/// road. Poses outside every tile of `grid` are skipped.
#[allow(clippy::too_many_arguments)]
pub fn recall_at(
    model: &Model,
    city: &City,
    grid: &TileGrid,
    tiles: &[f32],
    poses: impl IntoIterator<Item = (Enu, f64)>,
    fov_deg: f64,
    view: [u32; 2],
    condition: Condition,
    offsets_per_axis: usize,
) -> Recall {
    let n = grid.len();
    let (mut r1, mut r5, mut r1pct, mut hit, mut done) = (0, 0, 0, 0, 0);
    let mut bottom_half = 0;
    // Queries near their tile's edge, and those of them in the bottom half.
    let (mut near, mut near_bottom) = (0, 0);
    // [road-centred, off-road-centred] × [queries, recalled at 1%].
    let mut by_centre = [[0usize; 2]; 2];
    let mut gap2 = 0.0f64;
    let mut beaten = 0.0f64;
    let mut span = 0.0f64;
    let top_pct = top_one_percent(n);
    let offsets = tile_offsets(grid, offsets_per_axis);
    for (p, heading) in poses {
        let Some(truth) = grid.locate(p) else {
            continue;
        };
        let img = rewag_net::preprocess::ground_view(
            city.view(
                &Camera::street(p, heading, fov_deg, view[0], view[1]),
                condition,
            ),
            fov_deg,
            &model.config,
        );
        let QueryScores {
            scores,
            at_truth,
            offset_span,
        } = score_query(
            model,
            grid,
            tiles,
            &model.frame_scorer(&img, fov_deg),
            heading,
            truth,
            &offsets,
        );
        span += offset_span;
        let ti = grid.index(truth.tile).expect("inside");
        let top = scores.iter().copied().fold(at_truth, f32::max);
        gap2 += f64::from(top - at_truth).powi(2);
        // Ties count against the query: a model that scores every tile
        // alike ranks the true tile last, not first.
        let rank = scores.iter().filter(|&&s| s >= scores[ti]).count() - 1;
        r1 += usize::from(rank < 1);
        r5 += usize::from(rank < 5);
        r1pct += usize::from(rank < top_pct);
        let beats = (n - 1 - rank) as f64 / (n - 1).max(1) as f64;
        beaten += beats;
        let in_bottom = usize::from(beats < 0.5);
        bottom_half += in_bottom;
        if truth.offset.dx.abs().max(truth.offset.dy.abs()) >= NEAR_EDGE {
            near += 1;
            near_bottom += in_bottom;
        }
        let kind = usize::from(!on_road(city.plan().surface(grid.centre(truth.tile))));
        by_centre[kind][0] += 1;
        by_centre[kind][1] += usize::from(rank < top_pct);
        let best = (0..n)
            .max_by(|&a, &b| scores[a].total_cmp(&scores[b]))
            .expect("tiles");
        let bt = grid.tile(best).expect("index");
        hit += usize::from(
            bt.col.abs_diff(truth.tile.col) <= 1 && bt.row.abs_diff(truth.tile.row) <= 1,
        );
        done += 1;
    }
    let f = |k: usize| k as f64 / done.max(1) as f64;
    Recall {
        queries: done,
        tiles: n,
        r1: f(r1),
        r5: f(r5),
        r1pct: f(r1pct),
        hit: f(hit),
        gap: (gap2 / done.max(1) as f64).sqrt(),
        r1pct_road_centred: by_centre[0][1] as f64 / by_centre[0][0].max(1) as f64,
        r1pct_off_road_centred: by_centre[1][1] as f64 / by_centre[1][0].max(1) as f64,
        beaten: beaten / done.max(1) as f64,
        offset_span: span / done.max(1) as f64,
        bottom_half: f(bottom_half),
        near_edge: f(near),
        bottom_half_near_edge: (near > 0).then(|| near_bottom as f64 / near as f64),
    }
}

#[cfg(test)]
mod tests {
    use super::{cell_centres, top_one_percent};

    #[test]
    fn top_one_percent_by_hand() {
        // The held-out city's 1,156 tiles: 11.56 → 12; never none.
        assert_eq!(top_one_percent(1156), 12);
        assert_eq!(top_one_percent(4489), 45);
        assert_eq!(top_one_percent(100), 1);
        assert_eq!(top_one_percent(25), 1);
        assert_eq!(top_one_percent(0), 1);
    }

    #[test]
    fn cell_centres_by_hand() {
        assert_eq!(cell_centres(1), vec![0.0]);
        let third = cell_centres(3);
        assert_eq!(third.len(), 3);
        for (got, want) in third.iter().zip([-1.0f32 / 3.0, 0.0, 1.0 / 3.0]) {
            assert!((got - want).abs() < 1e-6, "{third:?}");
        }
        assert_eq!(cell_centres(2), vec![-0.25, 0.25]);
    }
}
