//! Training examples (`DESIGN.md` §5): a ground view at a pose, its
//! positive tile (centred within T/4 of the pose, or `positive_reach`) and
//! a semi-positive tile (containing the pose, off-centre), with the pose
//! relative to each tile; negatives come from the other examples of a
//! batch, seen at a random in-tile offset, drawn from the synthetic city
//! ([`example`]); a VIGOR dataset's examples are [`crate::vigor`]'s.

use image::RgbImage;
use rand::Rng;
use rewag_geo::{Enu, Tiling};
use rewag_world::surface::Surface;
use rewag_world::{Camera, City, Condition};
use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PairConfig {
    /// Tile side, metres.
    pub tile_side: f64,
    pub tile_px: u32,
    /// Ground view [width, height].
    pub ground_size: [u32; 2],
    pub fov_deg: f64,
    /// With a value [min, max], each training view's FOV is drawn uniformly
    /// from it (for cameras other than the validation's `fov_deg`, as the
    /// paper's 72° Boston camera); without, every view has `fov_deg`.
    /// (Left out of the serialized config when absent, so that checkpoints
    /// of recipes without it keep their fingerprint.)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub fov_range_deg: Option<[f64; 2]>,
    /// Conditions the ground views are drawn in, uniformly.
    pub conditions: Vec<Condition>,
    /// With a value, each view's sun is placed anew: azimuth and elevation
    /// drawn uniformly from these ranges (degrees), the rest of the light
    /// the condition's. Real sunny imagery is taken at every hour, so which
    /// walls are lit is no clue to the place or the heading; the synthetic
    /// city's one sun would make it one. The tiles keep the condition's sun,
    /// as a satellite image has one. (Left out of the serialized config
    /// when absent.)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub sun: Option<SunRange>,
    /// How far from the pose the positive tile's centre may be, each axis,
    /// as a fraction of the tile side: ¼ by default (`DESIGN.md` §5); ½
    /// puts the pose anywhere in its positive tile, as a database's true
    /// tile holds it (a 16-bin model trained at ¼ fails on poses near a
    /// tile's edge: docs/experiments/heading-bins.md). (Left out of the
    /// serialized config at ¼.)
    #[serde(skip_serializing_if = "is_quarter")]
    pub positive_reach: f64,
    /// The distance between tile centres of the databases the model is
    /// for, metres, when tiles are wider than their cells: 120 m tiles
    /// every 60 m show each cell and 30 m around it, so a camera at its
    /// cell's edge looking out still sees its own tile
    /// (docs/experiments/tile-context.md). `positive_reach` must then be
    /// `tile_stride / (2 × tile_side)`, the reach of a database's nearest
    /// centre. Recorded in the model file with the side, so `build-db`,
    /// `eval` and `calibrate` use the same tiles. Without it, the tile side.
    /// (Left out of the serialized config when absent.)
    #[serde(skip_serializing_if = "Option::is_none")]
    pub tile_stride: Option<f64>,
}

/// The default positive reach (a quarter tile).
pub const QUARTER: f64 = 0.25;

fn is_quarter(r: &f64) -> bool {
    *r == QUARTER
}

/// Where in the sky a view's sun may be (`PairConfig::sun`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SunRange {
    /// Clockwise from north, degrees [min, max].
    pub azimuth_deg: [f64; 2],
    /// Above the horizon, degrees [min, max], within (0, 90].
    pub elevation_deg: [f64; 2],
}

impl SunRange {
    /// Refuses ranges that cannot mean anything.
    pub fn validate(&self) -> Result<(), String> {
        let [a0, a1] = self.azimuth_deg;
        let [e0, e1] = self.elevation_deg;
        if !(a0.is_finite() && a1.is_finite() && a0 <= a1) {
            return Err(format!(
                "pairs.sun.azimuth_deg must be [min, max] with min ≤ max, got [{a0}, {a1}]"
            ));
        }
        if !(e0 > 0.0 && e0 <= e1 && e1 <= 90.0) {
            return Err(format!(
                "pairs.sun.elevation_deg must be [min, max] within (0, 90] with min ≤ max, got [{e0}, {e1}]"
            ));
        }
        Ok(())
    }

    /// One sun: (azimuth, elevation), degrees.
    pub fn draw(&self, rng: &mut impl Rng) -> (f64, f64) {
        (
            uniform_in(self.azimuth_deg, rng),
            uniform_in(self.elevation_deg, rng),
        )
    }
}

/// A draw from [lo, hi), or `lo` without a draw when the range is empty (so
/// a fixed value leaves the generator where it was).
fn uniform_in([lo, hi]: [f64; 2], rng: &mut impl Rng) -> f64 {
    if lo < hi {
        rng.random_range(lo..hi)
    } else {
        lo
    }
}

impl Default for PairConfig {
    fn default() -> Self {
        Self {
            tile_side: 60.0,
            tile_px: 128,
            ground_size: [128, 64],
            fov_deg: 90.0,
            fov_range_deg: None,
            conditions: vec![Condition::Sunny],
            sun: None,
            positive_reach: QUARTER,
            tile_stride: None,
        }
    }
}

impl PairConfig {
    /// The tiles the examples are drawn for: `tile_side` wide, centred
    /// every `tile_stride` (or side by side).
    pub fn tiling(&self) -> Result<Tiling, rewag_geo::GeoError> {
        Tiling::new(self.tile_side, self.tile_stride.unwrap_or(self.tile_side))
    }

    /// One view's FOV: `fov_deg`, or drawn from the range when one is set
    /// (no draw otherwise, so a fixed-FOV recipe's batches do not change).
    pub fn fov(&self, rng: &mut impl Rng) -> f64 {
        self.fov_range_deg
            .map_or(self.fov_deg, |range| uniform_in(range, rng))
    }

    /// The ground view through `cam` in `condition`, under a sun drawn from
    /// `sun` when there is one.
    pub fn ground_view(
        &self,
        city: &City,
        cam: &Camera,
        condition: Condition,
        rng: &mut impl Rng,
    ) -> RgbImage {
        match self.sun {
            Some(sun) => {
                let (azimuth, elevation) = sun.draw(rng);
                city.view_lit(cam, &condition.lighting().with_sun(azimuth, elevation))
            }
            None => city.view(cam, condition),
        }
    }
}

/// One training example.
#[derive(Debug, Clone)]
pub struct Example {
    pub position: Enu,
    /// Camera heading, radians clockwise from north.
    pub heading: f64,
    pub ground: RgbImage,
    /// The ground view's horizontal FOV, degrees (for a model that lays
    /// views on a canvas: `NetConfig::ground_canvas_deg`).
    pub fov_deg: f64,
    pub positive: RgbImage,
    /// (pose − positive tile centre) / T.
    pub positive_offset: [f64; 2],
    /// Rendered when [`ExampleTiles::semi`] asks for it.
    pub semi: Option<RgbImage>,
    pub semi_offset: [f64; 2],
    /// A hard negative: a nearby tile that does not contain the pose
    /// (centred one to two tile sides away), as the particles in the
    /// neighbouring tiles are. Rendered when [`ExampleTiles::hard`] asks
    /// for it; mining puts its own there ([`crate::mining::Pool::mine`]).
    pub hard: Option<RgbImage>,
    /// Where the drawn hard negative is centred (the pose, for VIGOR).
    pub hard_centre: Enu,
    /// The heading (radians) facing up in every tile of this example, for
    /// a model with heading bins (`NetConfig::heading_bins`): the bin
    /// nearest the camera's. None: the tiles are north-up.
    pub up: Option<f64>,
    /// The positive tile as a particle at a wrong heading would see it:
    /// rendered when [`ExampleTiles::turned`] asks for it.
    pub turned: Option<TurnedTile>,
    /// Whether [`Example::mirror`] has mirrored it (an odd number of times).
    pub mirrored: bool,
}

impl Example {
    /// Mirrors the example left to right: the view and every tile it
    /// carries flipped about their vertical axes, and its poses marked to
    /// be scored mirrored (`NetConfig::mirror_signs`, in the plan of its
    /// step). Each (view, tile) pair is then a pair of a mirrored city at
    /// the mirrored pose, whichever way the tile is turned. Its position,
    /// heading and offsets stay the real ones, which the batch's checks
    /// (a positive never another's negative) are made on.
    pub fn mirror(&mut self) {
        use image::imageops::flip_horizontal_in_place as flip;
        flip(&mut self.ground);
        flip(&mut self.positive);
        for tile in [&mut self.semi, &mut self.hard].into_iter().flatten() {
            flip(tile);
        }
        if let Some(t) = &mut self.turned {
            flip(&mut t.image);
        }
        self.mirrored = !self.mirrored;
    }
}

/// The positive tile turned for a wrong heading (at least
/// [`WRONG_HEADING_DEG`] off the camera's), as a model with heading bins
/// scores a particle at that heading: against the turn nearest it.
#[derive(Debug, Clone)]
pub struct TurnedTile {
    /// The wrong heading, radians clockwise from north.
    pub heading: f64,
    /// The heading that faces up in `image`.
    pub up: f64,
    pub image: RgbImage,
}

/// Least difference (degrees) of a wrong-heading negative's heading from
/// the true one.
pub const WRONG_HEADING_DEG: f64 = 30.0;

/// A heading (radians) at least [`WRONG_HEADING_DEG`] from `truth`, either way.
pub fn wrong_heading(truth: f64, rng: &mut impl Rng) -> f64 {
    let least = WRONG_HEADING_DEG.to_radians();
    let turn = rng.random_range(least..std::f64::consts::PI);
    if rng.random_bool(0.5) {
        truth + turn
    } else {
        truth - turn
    }
}

/// Which of an example's tiles besides the positive to render: a recipe
/// whose loss has no semi-positive term, or whose hard negatives are
/// mined, would throw them away — two of every three tiles rendered.
/// Rendering draws nothing from the generator, so the batch is the same.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ExampleTiles {
    pub semi: bool,
    pub hard: bool,
    /// The model's heading bins: each tile turned so that the bin nearest
    /// the camera's heading faces up (0: north-up).
    pub heading_bins: usize,
    /// Also the positive tile at a wrong heading's turn ([`TurnedTile`]),
    /// with heading bins only: the negative that teaches such a model to
    /// tell headings apart. Its heading is drawn after everything else, so
    /// the rest of the example is the same either way.
    pub turned: bool,
}

impl ExampleTiles {
    pub const ALL: Self = Self {
        semi: true,
        hard: true,
        heading_bins: 0,
        turned: false,
    };
}

impl Example {
    /// The hard negative, rendered at its drawn centre when nothing (a
    /// renderer or mining) has put one there yet.
    pub fn ensure_hard(&mut self, city: &City, cfg: &PairConfig) {
        if self.hard.is_none() {
            self.hard = Some(tile_up(city, cfg, self.hard_centre, self.up));
        }
    }
}

/// Whether a surface is part of a carriageway (where the vehicle drives).
pub fn on_road(s: Surface) -> bool {
    matches!(
        s,
        Surface::Asphalt | Surface::LaneWhite | Surface::LaneYellow | Surface::Crosswalk
    )
}

/// Half the side of the square (centred in the city, 100 m in from its
/// edge) that training positions and tiles are drawn from.
fn interior_half(city: &City) -> f64 {
    city.config().size / 2.0 - 100.0
}

/// A random position on a road of the city, away from its edge.
pub fn road_position(city: &City, rng: &mut impl Rng) -> Enu {
    let h = interior_half(city);
    loop {
        let p = Enu::new(rng.random_range(-h..h), rng.random_range(-h..h));
        if on_road(city.plan().surface(p)) {
            return p;
        }
    }
}

/// A random road position within `half` metres (each axis) of `centre`,
/// or anywhere on the city's roads where that square has too little road
/// (or no area: `half` ≤ 0).
pub fn road_position_near(city: &City, centre: Enu, half: f64, rng: &mut impl Rng) -> Enu {
    let h = interior_half(city);
    let tries = if half > 0.0 { 256 } else { 0 };
    for _ in 0..tries {
        let p = Enu::new(
            (centre.x + rng.random_range(-half..half)).clamp(-h, h),
            (centre.y + rng.random_range(-half..half)).clamp(-h, h),
        );
        if on_road(city.plan().surface(p)) {
            return p;
        }
    }
    road_position(city, rng)
}

/// The satellite tile centred at `centre` (sunny, as the database's).
pub fn tile(city: &City, cfg: &PairConfig, centre: Enu) -> RgbImage {
    city.square(centre, cfg.tile_side, cfg.tile_px, Condition::Sunny)
}

/// The tile centred at `centre`, turned so that the heading `up` (radians)
/// faces its top, or north-up ([`tile`]) without one.
pub fn tile_up(city: &City, cfg: &PairConfig, centre: Enu, up: Option<f64>) -> RgbImage {
    match up {
        None => tile(city, cfg, centre),
        Some(up) => city
            .squares_turned(centre, cfg.tile_side, cfg.tile_px, &[up], Condition::Sunny)
            .pop()
            .expect("one turn"),
    }
}

/// A tile centred anywhere in a city, road or not: a negative shared by
/// every example of a batch whose pose it does not contain. The database
/// holds every tile of the search area, and a model that only ever saw
/// tiles centred near roads scores the others arbitrarily — in practice
/// above the true one.
#[derive(Debug, Clone)]
pub struct AnywhereTile {
    pub centre: Enu,
    pub image: RgbImage,
}

/// Draws an [`AnywhereTile`] uniformly over the city, away from its edge.
pub fn anywhere_tile(city: &City, cfg: &PairConfig, rng: &mut impl Rng) -> AnywhereTile {
    let h = interior_half(city);
    let centre = Enu::new(rng.random_range(-h..h), rng.random_range(-h..h));
    AnywhereTile {
        centre,
        image: tile(city, cfg, centre),
    }
}

/// Draws one example at a random road position.
pub fn example(city: &City, cfg: &PairConfig, tiles: ExampleTiles, rng: &mut impl Rng) -> Example {
    let position = road_position(city, rng);
    example_at(city, cfg, position, tiles, rng)
}

/// Draws one example at `position`: heading, condition and tile offsets.
pub fn example_at(
    city: &City,
    cfg: &PairConfig,
    position: Enu,
    tiles: ExampleTiles,
    rng: &mut impl Rng,
) -> Example {
    let t = cfg.tile_side;
    let heading = rng.random_range(0.0..std::f64::consts::TAU);
    let condition = cfg.conditions[rng.random_range(0..cfg.conditions.len().max(1))];
    let fov = cfg.fov(rng);
    let cam = Camera::street(
        position,
        heading,
        fov,
        cfg.ground_size[0],
        cfg.ground_size[1],
    );
    let ground = cfg.ground_view(city, &cam, condition, rng);
    // The heading facing up in the turn nearest a heading.
    let up_for = |h: f64| rewag_net::turn::tile_pose(tiles.heading_bins, h, 0.0, 0.0).up;
    let up = (tiles.heading_bins > 0).then(|| up_for(heading));
    let centre =
        |offset: [f64; 2]| Enu::new(position.x - offset[0] * t, position.y - offset[1] * t);
    let tile_at = |offset: [f64; 2]| tile_up(city, cfg, centre(offset), up);
    let r = cfg.positive_reach;
    let positive_offset = snapped_offset(
        city,
        cfg,
        position,
        [rng.random_range(-r..r), rng.random_range(-r..r)],
    );
    let semi_offset = loop {
        let o: [f64; 2] = [rng.random_range(-0.5..0.5), rng.random_range(-0.5..0.5)];
        // Off-centre: beyond the default positive's quarter tile, whatever
        // `positive_reach` is (at ½ nothing would be left beyond it).
        if o[0].abs().max(o[1].abs()) > QUARTER {
            break o;
        }
    };
    let hard_offset = loop {
        let o: [f64; 2] = [rng.random_range(-2.0..2.0), rng.random_range(-2.0..2.0)];
        if o[0].abs().max(o[1].abs()) > 1.0 {
            break o;
        }
    };
    let turned = (tiles.turned && tiles.heading_bins > 0).then(|| {
        let heading = wrong_heading(heading, rng);
        let up = up_for(heading);
        TurnedTile {
            heading,
            up,
            image: tile_up(city, cfg, centre(positive_offset), Some(up)),
        }
    });
    Example {
        fov_deg: fov,
        position,
        heading,
        ground,
        positive: tile_at(positive_offset),
        positive_offset,
        semi: tiles.semi.then(|| tile_at(semi_offset)),
        semi_offset,
        hard: tiles.hard.then(|| tile_at(hard_offset)),
        hard_centre: centre(hard_offset),
        up,
        turned,
        mirrored: false,
    }
}

/// The in-tile offset nearest `offset` whose tile the city cuts from its
/// orthophoto instead of rendering (`City::snap_tile_centre`): within half
/// a pixel each axis, and a pixel further in where that would leave the
/// positive reach. `offset` itself for a city without one.
fn snapped_offset(city: &City, cfg: &PairConfig, position: Enu, offset: [f64; 2]) -> [f64; 2] {
    let t = cfg.tile_side;
    let drawn = Enu::new(position.x - offset[0] * t, position.y - offset[1] * t);
    let centre = city.snap_tile_centre(drawn, t, cfg.tile_px);
    let pixel = t / f64::from(cfg.tile_px);
    let reach = cfg.positive_reach * t;
    // Metres from the pose to the centre, one pixel back towards the pose
    // where the snap crossed the reach.
    let inside = |d: f64| {
        if d.abs() < reach {
            d
        } else {
            d - pixel * d.signum()
        }
    };
    [
        inside(position.x - centre.x) / t,
        inside(position.y - centre.y) / t,
    ]
}

#[cfg(test)]
mod tests {
    use super::PairConfig;
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64Mcg;

    #[test]
    fn a_fixed_fov_draws_nothing_and_a_range_draws_within_it() {
        let fixed = PairConfig::default();
        let mut rng = Pcg64Mcg::seed_from_u64(3);
        let mut twin = rng.clone();
        assert_eq!(fixed.fov(&mut rng), 90.0);
        // The generator did not move: fixed-FOV batches are as before.
        assert_eq!(rng.random::<u64>(), twin.random::<u64>());
        let range = PairConfig {
            fov_range_deg: Some([70.0, 90.0]),
            ..PairConfig::default()
        };
        let fovs: Vec<f64> = (0..200).map(|_| range.fov(&mut rng)).collect();
        assert!(fovs.iter().all(|f| (70.0..90.0).contains(f)), "{fovs:?}");
        let (lo, hi) = fovs
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &f| (a.min(f), b.max(f)));
        assert!(lo < 72.0 && hi > 88.0, "spread {lo}..{hi}");
    }

    #[test]
    fn positive_tiles_are_centred_within_the_reach_of_the_pose() {
        let city = rewag_world::City::new(rewag_world::CityConfig {
            seed: 5,
            style: rewag_world::Style::Grid,
            size: 600.0,
            origin: None,
        })
        .unwrap();
        let tiles = super::ExampleTiles {
            semi: false,
            hard: false,
            heading_bins: 0,
            turned: false,
        };
        let mut rng = Pcg64Mcg::seed_from_u64(9);
        for (reach, widest_below) in [(super::QUARTER, 0.25), (0.5, 0.5)] {
            let cfg = PairConfig {
                tile_px: 8,
                ground_size: [8, 4],
                positive_reach: reach,
                ..PairConfig::default()
            };
            let widest = (0..200)
                .map(|_| super::example(&city, &cfg, tiles, &mut rng).positive_offset)
                .map(|o| o[0].abs().max(o[1].abs()))
                .fold(0.0f64, f64::max);
            // 200 draws per axis reach within 2% of the edge of the range.
            assert!(
                widest < widest_below && widest > 0.98 * widest_below,
                "reach {reach}: widest positive offset {widest}"
            );
        }
    }
}
