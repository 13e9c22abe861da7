//! The exact per-particle shortcut (`DESIGN.md` §3).
//!
//! The ground SAFA head is affine in the pose u, so for a fixed frame the
//! unnormalized descriptor is g(u) = g0 + G·u. From the frame's g0 and G
//! ([`PoseBasis`], computed once per frame by [`crate::Model::pose_basis`])
//! and a tile descriptor ŝ, a tile needs c0 = ⟨g0, ŝ⟩ and c = Gᵀŝ (O(d·KC),
//! once per occupied tile) and a particle needs
//! s(u) = (c0 + cᵀu) / √(‖g0‖² + 2 g0ᵀG u + uᵀ GᵀG u), O(d²).
//! An ensemble's score is its members' mean, each member exact in its own
//! part of the descriptor ([`FrameScorer::ensemble`]).
//! Plain Rust on f32 slices: the hot path knows nothing of tensors.

use crate::config::PoseEncoding;
use rayon::prelude::*;

/// The most networks an ensemble scores with ([`FrameScorer::ensemble`]).
pub const MAX_MEMBERS: usize = 4;

/// The affine form of one frame's ground descriptor: g(u) = g0 + G·u.
#[derive(Debug, Clone, PartialEq)]
pub struct PoseBasis {
    pub encoding: PoseEncoding,
    /// g0, length D = K·C.
    pub g0: Vec<f32>,
    /// G, D rows of d = encoding.dim() values (row-major).
    pub g: Vec<f32>,
}

/// A tile's contribution to each member's score: c0 = ⟨g0, ŝ⟩ and c = Gᵀŝ
/// over that member's part of the tile descriptor ŝ.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct TileCoefficients {
    pub c0: [f32; MAX_MEMBERS],
    pub c: [[f32; 4]; MAX_MEMBERS],
}

/// Per-frame constants for scoring particles.
#[derive(Debug, Clone)]
pub struct FrameScorer {
    encoding: PoseEncoding,
    d: usize,
    members: Vec<MemberScorer>,
    /// Each member's weight in the score: 1/√M, since each member's part of
    /// an ensemble's tile descriptor is scaled by 1/√M (the whole a unit
    /// vector), so that the score is the members' mean cosine.
    weight: f64,
}

/// One network's constants, over its part of the descriptor.
#[derive(Debug, Clone)]
struct MemberScorer {
    /// Where its part of a tile descriptor starts, and its length.
    start: usize,
    len: usize,
    /// [g0 | G] in blocks of eight rows: block k holds rows 8k..8k+8 of the
    /// five columns (g0, then G's d columns, zero-padded to four), so one
    /// streaming pass over ŝ gives every dot product.
    blocks: Vec<[[f32; 8]; 5]>,
    /// ‖g0‖².
    n0: f64,
    /// Gᵀg0.
    b: [f64; 4],
    /// GᵀG.
    m: [[f64; 4]; 4],
}

impl MemberScorer {
    fn new(basis: &PoseBasis, start: usize) -> Self {
        let d = basis.encoding.dim();
        let dim = basis.g0.len();
        let (mut n0, mut b, mut m) = (0.0f64, [0.0f64; 4], [[0.0f64; 4]; 4]);
        for r in 0..dim {
            let g0 = f64::from(basis.g0[r]);
            n0 += g0 * g0;
            let row = &basis.g[r * d..(r + 1) * d];
            for i in 0..d {
                let gi = f64::from(row[i]);
                b[i] += gi * g0;
                for j in 0..d {
                    m[i][j] += gi * f64::from(row[j]);
                }
            }
        }
        let blocks = (0..dim.div_ceil(8))
            .map(|k| {
                std::array::from_fn(|j| {
                    std::array::from_fn(|l| {
                        let r = k * 8 + l;
                        match (r < dim, j) {
                            (false, _) => 0.0,
                            (true, 0) => basis.g0[r],
                            (true, j) if j <= d => basis.g[r * d + j - 1],
                            _ => 0.0,
                        }
                    })
                })
            })
            .collect();
        Self {
            start,
            len: dim,
            blocks,
            n0,
            b,
            m,
        }
    }

    /// (c0, c) over this member's part of ŝ.
    fn tile(&self, s: &[f32]) -> (f32, [f32; 4]) {
        let s = &s[self.start..self.start + self.len];
        // One pass over ŝ for all 1 + d dot products, eight lanes each.
        let mut acc = [[0.0f32; 8]; 5];
        let whole = s.len() / 8;
        for (block, sv) in self.blocks.iter().zip(s.chunks_exact(8)) {
            for j in 0..5 {
                for l in 0..8 {
                    acc[j][l] += block[j][l] * sv[l];
                }
            }
        }
        let mut out = [0.0f64; 5];
        for (j, o) in out.iter_mut().enumerate() {
            *o = acc[j].iter().map(|v| f64::from(*v)).sum::<f64>();
            if let Some(block) = self.blocks.get(whole) {
                *o += s[whole * 8..]
                    .iter()
                    .enumerate()
                    .map(|(l, v)| f64::from(block[j][l]) * f64::from(*v))
                    .sum::<f64>();
            }
        }
        (
            out[0] as f32,
            [out[1] as f32, out[2] as f32, out[3] as f32, out[4] as f32],
        )
    }

    /// ⟨g(u), ŝ⟩ / ‖g(u)‖ from the tile's (c0, c).
    #[inline]
    fn cosine(&self, d: usize, c0: f32, c: &[f32; 4], u: &[f64; 4]) -> f64 {
        let mut dot = f64::from(c0);
        let mut norm2 = self.n0;
        for i in 0..d {
            dot += f64::from(c[i]) * u[i];
            let mu: f64 = self.m[i][..d].iter().zip(u).map(|(m, u)| m * u).sum();
            norm2 += 2.0 * self.b[i] * u[i] + u[i] * mu;
        }
        dot / norm2.max(1e-24).sqrt()
    }
}

impl FrameScorer {
    /// One network's scorer: the score is the cosine of g(u) and ŝ.
    pub fn new(basis: PoseBasis) -> Self {
        Self::ensemble(&[basis])
    }

    /// An ensemble's scorer, one basis per member, all of one pose
    /// encoding: a tile descriptor is the members' unit descriptors end to
    /// end, each over √M (`Model::tile_descriptors`), and the score is the
    /// members' mean cosine.
    ///
    /// # Panics
    /// With no member, more than [`MAX_MEMBERS`], or members of different
    /// pose encodings (a model file cannot hold such: `Model::load`).
    pub fn ensemble(bases: &[PoseBasis]) -> Self {
        assert!(
            (1..=MAX_MEMBERS).contains(&bases.len()),
            "an ensemble of {} members (1 to {MAX_MEMBERS})",
            bases.len()
        );
        let encoding = bases[0].encoding;
        assert!(
            bases.iter().all(|b| b.encoding == encoding),
            "ensemble members of different pose encodings"
        );
        let mut start = 0;
        let members = bases
            .iter()
            .map(|b| {
                let m = MemberScorer::new(b, start);
                start += b.g0.len();
                m
            })
            .collect();
        Self {
            encoding,
            d: encoding.dim(),
            members,
            weight: 1.0 / (bases.len() as f64).sqrt(),
        }
    }

    pub fn encoding(&self) -> PoseEncoding {
        self.encoding
    }

    /// The length of the tile descriptors it scores: its members' together.
    pub fn descriptor_len(&self) -> usize {
        self.members.iter().map(|m| m.len).sum()
    }

    /// Each member's c0 and c for a unit tile descriptor ŝ (length
    /// [`Self::descriptor_len`]).
    pub fn tile(&self, s: &[f32]) -> TileCoefficients {
        assert_eq!(s.len(), self.descriptor_len(), "tile descriptor length");
        let mut t = TileCoefficients::default();
        for (k, m) in self.members.iter().enumerate() {
            (t.c0[k], t.c[k]) = m.tile(s);
        }
        t
    }

    /// Similarity of the pose-aware ground descriptor at pose u with the
    /// tile whose coefficients are `t`: the cosine, or an ensemble's mean
    /// cosine.
    #[inline]
    pub fn similarity(&self, t: &TileCoefficients, u: [f32; 4]) -> f32 {
        let u = u.map(f64::from);
        let sum: f64 = self
            .members
            .iter()
            .enumerate()
            .map(|(k, m)| m.cosine(self.d, t.c0[k], &t.c[k], &u))
            .sum();
        (sum * self.weight) as f32
    }
}

/// Where the particles are, as the network sees them.
#[derive(Debug, Clone, Copy)]
pub struct ParticlePoses<'a> {
    /// Tile index of each particle; `None` outside the database.
    pub tiles: &'a [Option<u32>],
    /// Normalized in-tile offset (east, north) of each particle.
    pub offsets: &'a [[f32; 2]],
    /// Camera heading in radians: one for all particles, or one each.
    pub headings: Headings<'a>,
}

#[derive(Debug, Clone, Copy)]
pub enum Headings<'a> {
    Shared(f32),
    PerParticle(&'a [f32]),
}

impl Headings<'_> {
    #[inline]
    pub fn get(&self, i: usize) -> f32 {
        match self {
            Self::Shared(h) => *h,
            Self::PerParticle(h) => h[i],
        }
    }
}

/// Scores particles against a descriptor matrix with one row per tile,
/// computing each occupied tile's coefficients once. NaN outside.
///
/// Two passes: the distinct occupied tiles get their coefficients (in
/// parallel), then every particle is scored from its tile's (in parallel).
pub fn similarities<'t>(
    scorer: &FrameScorer,
    tiles: &(dyn Fn(u32) -> Option<&'t [f32]> + Sync),
    poses: &ParticlePoses<'_>,
    cache: &mut TileCache,
    out: &mut [f32],
) {
    cache.next_frame();
    similarities_again(scorer, tiles, poses, cache, out);
}

/// [`similarities`] of more poses of the frame it last scored with
/// `cache`, with the same `scorer` and `tiles`: the rows it computed then
/// are reused (a particle's next turn is often another's nearest:
/// `NetConfig::turn_blend`).
pub fn similarities_again<'t>(
    scorer: &FrameScorer,
    tiles: &(dyn Fn(u32) -> Option<&'t [f32]> + Sync),
    poses: &ParticlePoses<'_>,
    cache: &mut TileCache,
    out: &mut [f32],
) {
    assert_eq!(poses.tiles.len(), out.len());
    let occupied = cache.mark(poses.tiles);
    let coefficients: Vec<Option<TileCoefficients>> = occupied
        .par_iter()
        .map(|&t| tiles(t).map(|s| scorer.tile(s)))
        .collect();
    cache.fill(&occupied, &coefficients);
    let enc = scorer.encoding();
    let cache = &*cache;
    // A shared heading's sine and cosine are computed once, not once per particle.
    let shared = match poses.headings {
        Headings::Shared(h) => Some(h.sin_cos()),
        Headings::PerParticle(_) => None,
    };
    out.par_chunks_mut(4096).enumerate().for_each(|(chunk, o)| {
        for (k, o) in o.iter_mut().enumerate() {
            let i = chunk * 4096 + k;
            *o = match poses.tiles[i].and_then(|t| cache.coefficients(t)) {
                None => f32::NAN,
                Some(coef) => {
                    let [dx, dy] = poses.offsets[i];
                    let u = match shared {
                        Some((s, c)) => enc.encode_rotated(c, s, dx, dy),
                        None => enc.encode(poses.headings.get(i), dx, dy),
                    };
                    scorer.similarity(&coef, u)
                }
            };
        }
    });
}

/// Per-frame memo of tile coefficients, reused across frames without
/// clearing (a generation counter marks what is stale).
#[derive(Debug, Default, Clone)]
pub struct TileCache {
    generation: u32,
    slots: Vec<(u32, Option<TileCoefficients>)>,
}

impl TileCache {
    fn next_frame(&mut self) {
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.slots.iter_mut().for_each(|s| s.0 = u32::MAX);
            self.generation = 1;
        }
    }

    /// The distinct tiles among `tiles` not yet computed this frame.
    fn mark(&mut self, tiles: &[Option<u32>]) -> Vec<u32> {
        let mut new = Vec::new();
        for t in tiles.iter().flatten() {
            let i = *t as usize;
            if i >= self.slots.len() {
                self.slots.resize(i + 1, (u32::MAX, None));
            }
            if self.slots[i].0 != self.generation {
                self.slots[i] = (self.generation, None);
                new.push(*t);
            }
        }
        new
    }

    fn fill(&mut self, tiles: &[u32], coefficients: &[Option<TileCoefficients>]) {
        for (t, c) in tiles.iter().zip(coefficients) {
            self.slots[*t as usize].1 = *c;
        }
    }

    #[inline]
    fn coefficients(&self, tile: u32) -> Option<TileCoefficients> {
        self.slots
            .get(tile as usize)
            .filter(|s| s.0 == self.generation)
            .and_then(|s| s.1)
    }
}
