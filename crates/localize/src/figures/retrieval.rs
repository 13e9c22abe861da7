//! What a person looks at to judge a matcher: one query view, the tiles
//! the network ranks first, and the tile the query was taken in.

use super::text::{self, Anchor};
use super::{fill_rect, BLACK, TRUTH, WHITE};
use image::{imageops, Rgb, RgbImage};

/// A candidate tile as the panel shows it.
pub struct Candidate {
    pub image: RgbImage,
    /// Rank among all tiles, 1 = best.
    pub rank: usize,
    pub score: f32,
    /// The tile containing the query's pose.
    pub is_truth: bool,
}

const SIDE: u32 = 180;
const GAP: u32 = 14;

/// One row: the query (scaled to the tiles' height), `best` (the top
/// ranks) and, apart, the true tile; a title above, a caption under each.
pub fn panel(query: &RgbImage, title: &str, best: &[Candidate], truth: &Candidate) -> RgbImage {
    let qw = (f64::from(query.width()) / f64::from(query.height().max(1)) * f64::from(SIDE)).round()
        as u32;
    let n = best.len() as u32;
    let width = GAP + qw + 3 * GAP + (n + 1) * (SIDE + GAP) + 2 * GAP;
    let (top, height) = (40u32, 40 + SIDE + 64);
    let mut img = RgbImage::from_pixel(width, height, WHITE);
    text::draw(
        &mut img,
        title,
        (f64::from(GAP), 20.0),
        17.0,
        Anchor::Left,
        BLACK,
    );
    let q = imageops::resize(query, qw.max(1), SIDE, imageops::FilterType::Triangle);
    imageops::replace(&mut img, &q, i64::from(GAP), i64::from(top));
    caption(
        &mut img,
        "query view",
        f64::from(GAP) + f64::from(qw) / 2.0,
        f64::from(top + SIDE),
    );
    let mut x = GAP + qw + 3 * GAP;
    for (k, c) in best.iter().chain(std::iter::once(truth)).enumerate() {
        if k == best.len() {
            x += 2 * GAP;
        }
        let frame = if c.is_truth {
            TRUTH
        } else {
            Rgb([170, 170, 170])
        };
        let b = 5.0;
        fill_rect(
            &mut img,
            (f64::from(x) - b, f64::from(top) - b),
            (f64::from(SIDE) + 2.0 * b, f64::from(SIDE) + 2.0 * b),
            frame,
            1.0,
        );
        let t = imageops::resize(&c.image, SIDE, SIDE, imageops::FilterType::Triangle);
        imageops::replace(&mut img, &t, i64::from(x), i64::from(top));
        let what = if k == best.len() {
            "true tile, rank"
        } else {
            "rank"
        };
        let label = format!("{what} {}: {:.3}", c.rank, c.score);
        caption(
            &mut img,
            &label,
            f64::from(x + SIDE / 2),
            f64::from(top + SIDE),
        );
        x += SIDE + GAP;
    }
    img
}

fn caption(img: &mut RgbImage, label: &str, centre: f64, below: f64) {
    text::draw(
        img,
        label,
        (centre, below + 24.0),
        15.0,
        Anchor::Centre,
        BLACK,
    );
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_panel_frames_the_true_tile_in_green_wherever_it_ranks() {
        let tile = |v: u8, rank: usize, is_truth: bool| Candidate {
            image: RgbImage::from_pixel(64, 64, Rgb([v, v, v])),
            rank,
            score: 1.0 / rank as f32,
            is_truth,
        };
        let query = RgbImage::from_pixel(64, 32, Rgb([10, 10, 200]));
        let best: Vec<Candidate> = (1..=5).map(|r| tile(60, r, r == 2)).collect();
        let img = panel(&query, "query 1", &best, &tile(60, 2, true));
        // Query 360 wide; six tiles of 180 and their gaps.
        assert_eq!(img.dimensions(), (14 + 360 + 42 + 6 * 194 + 28, 284));
        let greens = |x0: u32, x1: u32| {
            (x0..x1)
                .filter(|&x| img.get_pixel(x, 37).0 == TRUTH.0)
                .count()
        };
        let first = 14 + 360 + 42;
        // Rank 2 and the true tile are framed green; rank 1 is not.
        assert_eq!(greens(first, first + 180), 0);
        assert!(greens(first + 194, first + 194 + 180) > 170);
        let last = first + 5 * 194 + 28;
        assert!(greens(last, last + 180) > 170);
        // The query is scaled into its slot.
        assert_eq!(img.get_pixel(14 + 180, 40 + 90).0, [10, 10, 200]);
    }
}
