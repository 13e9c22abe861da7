//! The search area and its tile grid (`DESIGN.md` §2).
//!
//! Tiles are square and axis-aligned in ENU. Columns count east from the
//! area's west edge and rows count south from its north edge, as in a
//! north-up satellite image, so tile (0, 0) is the north-west one.
//!
//! The grid's *cells* partition the area: a cell owns its west and north
//! edges, `x ∈ [west, east)`, `y ∈ (south, north]`, so every point lies in
//! exactly one cell, and a tile is the square of side T centred on its
//! cell. By default the cell pitch (the *stride*) equals T and tiles do not
//! overlap, as in the paper. With a stride of T/2 neighbouring tiles
//! overlap by half and every point lies within T/4 of its tile's centre —
//! the offsets a network's positives were trained on (`DESIGN.md` §5).

use crate::area::positive;
use crate::{Enu, GeoError, LatLon, LocalFrame, SearchArea};
use serde::{Deserialize, Serialize};

/// A tile by column (east from the west edge) and row (south from the north edge).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub struct TileId {
    pub col: u32,
    pub row: u32,
}

/// Normalized in-tile offset δ = (p − centre)/T, each component in [−½, ½]
/// (within ±stride/2T of the centre for a point located in its own cell);
/// `dx` points east and `dy` north.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Offset {
    pub dx: f64,
    pub dy: f64,
}

/// Where a position falls: its tile and its offset in that tile.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TileLocation {
    pub tile: TileId,
    pub offset: Offset,
}

/// The square tiles covering a search area.
///
/// The grid starts at the area's north-west corner and has as many whole
/// cells as are needed to cover it, so it may reach up to one cell past the
/// area's east and south edges; [`TileGrid::contains`] is the grid's extent.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TileGrid {
    area: SearchArea,
    tile_side: f64,
    /// Cell pitch when it differs from the tile side (absent in files
    /// written before strides existed, and for non-overlapping grids).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    stride: Option<f64>,
    cols: u32,
    rows: u32,
}

/// How a grid's tiles lie: each shows a square of `side` metres and their
/// centres are `stride` metres apart. A stride below the side makes
/// neighbouring tiles overlap, either so that every point is nearer its
/// tile's centre (`--tile-stride 30`) or so that each tile shows the ground
/// around its cell (a model trained on 120 m tiles of a 60 m grid).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Tiling {
    pub side: f64,
    pub stride: f64,
}

impl Tiling {
    /// The paper's database: 60 m tiles, side by side.
    pub const PAPER: Tiling = Tiling {
        side: TileGrid::DEFAULT_TILE_SIDE,
        stride: TileGrid::DEFAULT_TILE_SIDE,
    };

    /// Refuses a side or stride that is not a positive number, and a stride
    /// above the side (the tiles would leave gaps).
    pub fn new(side: f64, stride: f64) -> Result<Self, GeoError> {
        let (side, stride) = (
            positive("tile side", side)?,
            positive("tile stride", stride)?,
        );
        if stride > side {
            return Err(GeoError::Stride { stride, side });
        }
        Ok(Self { side, stride })
    }

    /// The tiling asked for (a side and a stride, each optional) for a
    /// model trained on `trained` tiles (`None`: a model file that does not
    /// say). Unasked, the side is the model's (else the paper's) and the
    /// stride the model's (else the side). A side other than the model's is
    /// refused: its pixels would mean another scale.
    pub fn asked(
        side: Option<f64>,
        stride: Option<f64>,
        trained: Option<Tiling>,
    ) -> Result<Self, GeoError> {
        if let (Some(asked), Some(t)) = (side, trained) {
            if asked != t.side {
                return Err(GeoError::OtherTileSide {
                    asked,
                    trained: t.side,
                });
            }
        }
        let side = side.unwrap_or(trained.unwrap_or(Self::PAPER).side);
        let stride = stride.unwrap_or(trained.map_or(side, |t| t.stride));
        Self::new(side, stride)
    }
}

/// The most tiles a grid may hold (so that a tile index fits in `u32`).
pub const MAX_TILES: u64 = 1 << 31;

impl TileGrid {
    /// The paper's tile side, metres.
    pub const DEFAULT_TILE_SIDE: f64 = 60.0;

    /// Non-overlapping tiles of side `tile_side` (the paper's database).
    pub fn new(area: SearchArea, tile_side: f64) -> Result<Self, GeoError> {
        Self::with_stride(area, tile_side, tile_side)
    }

    /// The tiles of `tiling` over `area`.
    pub fn with_tiling(area: SearchArea, tiling: Tiling) -> Result<Self, GeoError> {
        Self::with_stride(area, tiling.side, tiling.stride)
    }

    /// How this grid's tiles lie.
    pub fn tiling(&self) -> Tiling {
        Tiling {
            side: self.tile_side,
            stride: self.stride(),
        }
    }

    /// Tiles of side `tile_side` centred every `stride` metres; a stride
    /// below the side makes them overlap. The stride may not exceed the
    /// side (the tiles would leave gaps).
    pub fn with_stride(area: SearchArea, tile_side: f64, stride: f64) -> Result<Self, GeoError> {
        let Tiling { side, stride: t } = Tiling::new(tile_side, stride)?;
        // A hair of tolerance so that 1200 m / 60 m is 20 tiles, not 21.
        let count = |len: f64| ((len / t) - 1e-9).ceil().max(1.0) as u64;
        let (cols, rows) = (count(area.width()), count(area.height()));
        if cols.saturating_mul(rows) > MAX_TILES {
            return Err(GeoError::GridTooLarge {
                cols,
                rows,
                max: MAX_TILES,
            });
        }
        Ok(Self {
            area,
            tile_side: side,
            stride: (t != side).then_some(t),
            cols: cols as u32,
            rows: rows as u32,
        })
    }

    pub fn area(&self) -> &SearchArea {
        &self.area
    }
    pub fn frame(&self) -> &LocalFrame {
        self.area.frame()
    }
    /// The side of each tile's footprint, metres.
    pub fn tile_side(&self) -> f64 {
        self.tile_side
    }
    /// The distance between neighbouring tile centres (the cell side), metres.
    pub fn stride(&self) -> f64 {
        self.stride.unwrap_or(self.tile_side)
    }
    pub fn cols(&self) -> u32 {
        self.cols
    }
    pub fn rows(&self) -> u32 {
        self.rows
    }
    pub fn len(&self) -> usize {
        self.cols as usize * self.rows as usize
    }
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// West edge and north edge of the grid.
    fn north_west(&self) -> Enu {
        Enu::new(self.area.min().x, self.area.max().y)
    }

    /// South-west and north-east corners of the whole grid (its cells).
    pub fn bounds(&self) -> (Enu, Enu) {
        let nw = self.north_west();
        let t = self.stride();
        (
            Enu::new(nw.x, nw.y - f64::from(self.rows) * t),
            Enu::new(nw.x + f64::from(self.cols) * t, nw.y),
        )
    }

    /// Whether `p` lies in some cell of the grid.
    pub fn contains(&self, p: Enu) -> bool {
        self.tile_of(p).is_some()
    }

    /// The tile whose cell contains `p` (the tile whose centre is nearest),
    /// or `None` outside the grid.
    pub fn tile_of(&self, p: Enu) -> Option<TileId> {
        let nw = self.north_west();
        let t = self.stride();
        let c = ((p.x - nw.x) / t).floor();
        let r = ((nw.y - p.y) / t).floor();
        // Written so that NaN coordinates are rejected.
        if c >= 0.0 && r >= 0.0 && c < f64::from(self.cols) && r < f64::from(self.rows) {
            Some(TileId {
                col: c as u32,
                row: r as u32,
            })
        } else {
            None
        }
    }

    /// Tile and normalized offset of `p`, or `None` outside the grid.
    pub fn locate(&self, p: Enu) -> Option<TileLocation> {
        let tile = self.tile_of(p)?;
        let c = self.centre(tile);
        let t = self.tile_side;
        let offset = Offset {
            dx: ((p.x - c.x) / t).clamp(-0.5, 0.5),
            dy: ((p.y - c.y) / t).clamp(-0.5, 0.5),
        };
        Some(TileLocation { tile, offset })
    }

    /// Centre of a tile in ENU (the tile need not be inside the grid).
    pub fn centre(&self, tile: TileId) -> Enu {
        let nw = self.north_west();
        let t = self.stride();
        Enu::new(
            nw.x + (f64::from(tile.col) + 0.5) * t,
            nw.y - (f64::from(tile.row) + 0.5) * t,
        )
    }

    /// Centre of a tile as latitude/longitude.
    pub fn centre_latlon(&self, tile: TileId) -> LatLon {
        self.frame().to_latlon(self.centre(tile))
    }

    /// The position at offset δ in a tile: centre + δ·T.
    pub fn position(&self, tile: TileId, offset: Offset) -> Enu {
        let c = self.centre(tile);
        Enu::new(
            c.x + offset.dx * self.tile_side,
            c.y + offset.dy * self.tile_side,
        )
    }

    /// Whether a tile id names a tile of this grid.
    pub fn has(&self, tile: TileId) -> bool {
        tile.col < self.cols && tile.row < self.rows
    }

    /// Row-major index of a tile (`row · cols + col`), or `None` if it is not in the grid.
    pub fn index(&self, tile: TileId) -> Option<usize> {
        self.has(tile)
            .then(|| tile.row as usize * self.cols as usize + tile.col as usize)
    }

    /// The tile at a row-major index.
    pub fn tile(&self, index: usize) -> Option<TileId> {
        (index < self.len()).then(|| TileId {
            col: (index % self.cols as usize) as u32,
            row: (index / self.cols as usize) as u32,
        })
    }

    /// Every tile, row by row from the north-west.
    pub fn tiles(&self) -> impl ExactSizeIterator<Item = TileId> + '_ {
        (0..self.len()).map(|i| self.tile(i).expect("index below len"))
    }

    /// The up to eight tiles around `tile` that are in the grid.
    pub fn neighbours(&self, tile: TileId) -> impl Iterator<Item = TileId> + '_ {
        let (c, r) = (i64::from(tile.col), i64::from(tile.row));
        (-1i64..=1)
            .flat_map(move |dr| (-1i64..=1).map(move |dc| (c + dc, r + dr)))
            .filter(move |&(nc, nr)| (nc, nr) != (c, r))
            .filter(move |&(nc, nr)| {
                nc >= 0 && nr >= 0 && nc < i64::from(self.cols) && nr < i64::from(self.rows)
            })
            .map(|(nc, nr)| TileId {
                col: nc as u32,
                row: nr as u32,
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn grid(w: f64, h: f64, t: f64) -> TileGrid {
        let origin = LatLon::new(42.36, -71.06).unwrap();
        TileGrid::new(SearchArea::around(origin, w, h).unwrap(), t).unwrap()
    }

    #[test]
    fn corner_tiles_and_edges() {
        let g = grid(600.0, 300.0, 60.0);
        assert_eq!((g.cols(), g.rows(), g.len()), (10, 5, 50));
        // North-west corner belongs to tile (0, 0) with offset (−½, +½).
        let loc = g.locate(Enu::new(-300.0, 150.0)).unwrap();
        assert_eq!(loc.tile, TileId { col: 0, row: 0 });
        assert_eq!((loc.offset.dx, loc.offset.dy), (-0.5, 0.5));
        // The east and south edges belong to no tile: half-open on those sides.
        assert!(g.locate(Enu::new(300.0, 0.0)).is_none());
        assert!(g.locate(Enu::new(0.0, -150.0)).is_none());
        assert!(g.locate(Enu::new(f64::NAN, 0.0)).is_none());
        // A partial last tile is still a whole tile.
        let g = grid(610.0, 300.0, 60.0);
        assert_eq!(g.cols(), 11);
        assert!(g.contains(Enu::new(340.0, 0.0)));
    }

    #[test]
    fn half_stride_tiles_overlap_and_keep_offsets_within_a_quarter() {
        let g = {
            let origin = LatLon::new(42.36, -71.06).unwrap();
            let area = SearchArea::around(origin, 600.0, 300.0).unwrap();
            TileGrid::with_stride(area, 60.0, 30.0).unwrap()
        };
        assert_eq!(
            (g.cols(), g.rows(), g.stride(), g.tile_side()),
            (20, 10, 30.0, 60.0)
        );
        // Tile (0, 0) is centred 15 m in from the north-west corner and
        // reaches 15 m past it; its neighbour east is 30 m on.
        assert_eq!(g.centre(TileId { col: 0, row: 0 }), Enu::new(-285.0, 135.0));
        assert_eq!(g.centre(TileId { col: 1, row: 0 }), Enu::new(-255.0, 135.0));
        // A point 29 m east of the corner: cell 0, δ = 14/60 east.
        let loc = g.locate(Enu::new(-271.0, 150.0)).unwrap();
        assert_eq!(loc.tile, TileId { col: 0, row: 0 });
        assert!((loc.offset.dx - 14.0 / 60.0).abs() < 1e-12);
        assert!((loc.offset.dy - 0.25).abs() < 1e-12);
        // The grid's extent is its cells'.
        assert_eq!(
            g.bounds(),
            (Enu::new(-300.0, -150.0), Enu::new(300.0, 150.0))
        );
        // A stride of the side is the plain grid, serialized as before.
        let a = *g.area();
        let plain = TileGrid::with_stride(a, 60.0, 60.0).unwrap();
        assert_eq!(plain, TileGrid::new(a, 60.0).unwrap());
        let text = serde_json::to_string(&plain).unwrap();
        assert!(!text.contains("stride"), "{text}");
        let back: TileGrid = serde_json::from_str(&serde_json::to_string(&g).unwrap()).unwrap();
        assert_eq!(back, g);
        // Gaps are refused.
        assert!(matches!(
            TileGrid::with_stride(a, 60.0, 61.0),
            Err(GeoError::Stride { .. })
        ));
    }

    #[test]
    fn a_tiling_asked_for_defaults_to_the_models_and_refuses_another_side() {
        let wide = Tiling::new(120.0, 60.0).unwrap();
        let ask = |side, stride, trained| Tiling::asked(side, stride, trained);
        // Nothing asked: the model's, else the paper's.
        assert_eq!(ask(None, None, Some(wide)).unwrap(), wide);
        assert_eq!(ask(None, None, None).unwrap(), Tiling::PAPER);
        // The stride is the user's; the side only where the model is silent.
        assert_eq!(
            ask(None, Some(30.0), Some(wide)).unwrap(),
            Tiling::new(120.0, 30.0).unwrap()
        );
        assert_eq!(
            ask(Some(90.0), None, None).unwrap(),
            Tiling::new(90.0, 90.0).unwrap()
        );
        assert_eq!(ask(Some(120.0), None, Some(wide)).unwrap(), wide);
        assert!(matches!(
            ask(Some(60.0), None, Some(wide)),
            Err(GeoError::OtherTileSide { asked, trained }) if asked == 60.0 && trained == 120.0
        ));
        // Gaps and non-numbers are refused.
        assert!(matches!(
            ask(None, Some(150.0), Some(wide)),
            Err(GeoError::Stride { .. })
        ));
        assert!(matches!(
            Tiling::new(f64::NAN, 60.0),
            Err(GeoError::Length { .. })
        ));
        // A grid of a tiling gives it back.
        let o = LatLon::new(42.36, -71.06).unwrap();
        let area = SearchArea::around(o, 600.0, 300.0).unwrap();
        let g = TileGrid::with_tiling(area, wide).unwrap();
        assert_eq!((g.tiling(), g.cols(), g.rows()), (wide, 10, 5));
    }

    #[test]
    fn neighbours_stay_in_the_grid() {
        let g = grid(180.0, 180.0, 60.0);
        let corner: Vec<_> = g.neighbours(TileId { col: 0, row: 0 }).collect();
        assert_eq!(corner.len(), 3);
        assert_eq!(g.neighbours(TileId { col: 1, row: 1 }).count(), 8);
        assert!(g.neighbours(TileId { col: 2, row: 1 }).all(|t| g.has(t)));
    }

    #[test]
    fn bad_sizes_are_rejected() {
        let o = LatLon::new(0.0, 0.0).unwrap();
        assert!(SearchArea::around(o, -1.0, 10.0).is_err());
        assert!(SearchArea::around(o, 10.0, f64::INFINITY).is_err());
        let a = SearchArea::around(o, 10.0, 10.0).unwrap();
        assert!(TileGrid::new(a, 0.0).is_err());
        let huge = SearchArea::around(o, 1e9, 1e9).unwrap();
        assert!(matches!(
            TileGrid::new(huge, 1.0),
            Err(GeoError::GridTooLarge { .. })
        ));
        assert!(SearchArea::from_bbox(42.0, -71.0, 41.0, -70.0).is_err());
    }

    #[test]
    fn tile_centres_round_trip_through_latlon() {
        let g = grid(6000.0, 6000.0, 60.0);
        for tile in [TileId { col: 0, row: 0 }, TileId { col: 99, row: 42 }] {
            let ll = g.centre_latlon(tile);
            let back = g.frame().to_enu(ll);
            assert!(back.distance(g.centre(tile)) < 1e-6);
            assert_eq!(g.tile_of(back), Some(tile));
        }
    }

    fn arb_grid() -> impl Strategy<Value = TileGrid> {
        (
            -70.0..70.0f64,
            -179.0..179.0f64,
            10.0..20_000.0f64,
            10.0..20_000.0f64,
            5.0..500.0f64,
            prop_oneof![Just(1.0), Just(0.5), 0.3..1.0f64],
        )
            .prop_filter_map("grid too large", |(lat, lon, w, h, t, stride)| {
                let area = SearchArea::around(LatLon::new(lat, lon).ok()?, w, h).ok()?;
                TileGrid::with_stride(area, t, stride * t)
                    .ok()
                    .filter(|g| g.len() < 10_000_000)
            })
    }

    proptest! {
        #[test]
        fn position_tile_offset_round_trips(g in arb_grid(), u in 0.0..1.0f64, v in 0.0..1.0f64) {
            let (lo, hi) = g.bounds();
            let p = Enu::new(lo.x + u * (hi.x - lo.x), hi.y - v * (hi.y - lo.y));
            let loc = g.locate(p);
            prop_assert!(loc.is_some(), "{p:?} in {lo:?}..{hi:?}");
            let loc = loc.unwrap();
            // Within half a stride of the centre: ½ for the plain grid.
            let reach = 0.5 * g.stride() / g.tile_side() + 1e-9;
            prop_assert!(loc.offset.dx.abs() <= reach, "{loc:?}");
            prop_assert!(loc.offset.dy.abs() <= reach, "{loc:?}");
            let back = g.position(loc.tile, loc.offset);
            prop_assert!(back.distance(p) <= 1e-9 * g.tile_side().max(hi.x.abs().max(hi.y.abs())));
            // The tile's index names the same tile.
            let idx = g.index(loc.tile).unwrap();
            prop_assert_eq!(g.tile(idx), Some(loc.tile));
        }

        #[test]
        fn tiles_partition_the_grid(g in arb_grid(), u in 0.0..1.0f64, v in 0.0..1.0f64) {
            let (lo, hi) = g.bounds();
            let p = Enu::new(lo.x + u * (hi.x - lo.x), hi.y - v * (hi.y - lo.y));
            let t = g.stride();
            // Exactly one cell's half-open square holds p.
            let owners = [-1i64, 0, 1].iter().flat_map(|dr| [-1i64, 0, 1].map(|dc| (dc, *dr)))
                .filter_map(|(dc, dr)| {
                    let own = g.tile_of(p)?;
                    let col = i64::from(own.col) + dc;
                    let row = i64::from(own.row) + dr;
                    if col < 0 || row < 0 { return None; }
                    let tile = TileId { col: col as u32, row: row as u32 };
                    let c = g.centre(tile);
                    let inside = p.x >= c.x - t / 2.0 && p.x < c.x + t / 2.0
                        && p.y > c.y - t / 2.0 && p.y <= c.y + t / 2.0;
                    (g.has(tile) && inside).then_some(tile)
                })
                .collect::<Vec<_>>();
            prop_assert_eq!(owners, vec![g.tile_of(p).unwrap()]);
            // And the area requested is covered.
            prop_assert!(g.area().contains(p) <= g.contains(p));
        }

        #[test]
        fn outside_positions_are_rejected(g in arb_grid(), side in 0..4u8, u in 0.0..1.0f64, d in 1e-6..1e6f64) {
            let (lo, hi) = g.bounds();
            let along = |a: f64, b: f64| a + u * (b - a);
            let p = match side {
                0 => Enu::new(lo.x - d, along(lo.y, hi.y)),
                1 => Enu::new(hi.x + d, along(lo.y, hi.y)),
                2 => Enu::new(along(lo.x, hi.x), lo.y - d),
                _ => Enu::new(along(lo.x, hi.x), hi.y + d),
            };
            prop_assert!(g.locate(p).is_none(), "{p:?} outside {lo:?}..{hi:?}");
        }

        #[test]
        fn every_area_point_has_a_tile(g in arb_grid(), u in 0.0..=1.0f64, v in 0.0..1.0f64) {
            let a = g.area();
            // The whole requested area except its east/south edges is covered.
            let p = Enu::new(a.min().x + u * a.width() * 0.999_999, a.max().y - v * a.height());
            prop_assert!(g.contains(p));
        }
    }
}
