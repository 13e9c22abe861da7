//! Deterministic hashing and value noise: every random choice in the city
//! is a pure function of the seed and the place, so any part of a city can
//! be generated on demand, in any order, with the same result.

/// SplitMix64's finalizer: a strong 64-bit mix.
#[inline]
pub fn mix(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Hash of a seed, a purpose tag and two integer coordinates.
#[inline]
pub fn hash(seed: u64, tag: u64, a: i64, b: i64) -> u64 {
    let h = mix(seed ^ tag.wrapping_mul(0x9E37_79B9_7F4A_7C15));
    let h = mix(h ^ (a as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F));
    mix(h ^ (b as u64).wrapping_mul(0x1656_67B1_9E37_79F9))
}

/// A hash as a uniform number in [0, 1).
#[inline]
pub fn unit(h: u64) -> f64 {
    (h >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// A tiny sequential generator for the choices inside one block or line.
#[derive(Debug, Clone)]
pub struct Draw(u64);

impl Draw {
    pub fn new(h: u64) -> Self {
        Self(h)
    }
    /// Uniform in [0, 1).
    pub fn f(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        unit(mix(self.0))
    }
    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.f()
    }
    /// True with probability p.
    pub fn chance(&mut self, p: f64) -> bool {
        self.f() < p
    }
    /// Index in 0..n.
    pub fn pick(&mut self, n: usize) -> usize {
        ((self.f() * n as f64) as usize).min(n.saturating_sub(1))
    }
}

/// Smooth value noise in [0, 1] at lattice spacing `scale` metres.
pub fn value_noise(seed: u64, tag: u64, x: f64, y: f64, scale: f64) -> f64 {
    let (gx, gy) = (x / scale, y / scale);
    let (ix, iy) = (gx.floor(), gy.floor());
    let (fx, fy) = (gx - ix, gy - iy);
    let (ix, iy) = (ix as i64, iy as i64);
    let s = |t: f64| t * t * (3.0 - 2.0 * t);
    let (sx, sy) = (s(fx), s(fy));
    let v = |a: i64, b: i64| unit(hash(seed, tag, ix + a, iy + b));
    let top = v(0, 0) + (v(1, 0) - v(0, 0)) * sx;
    let bottom = v(0, 1) + (v(1, 1) - v(0, 1)) * sx;
    top + (bottom - top) * sy
}

/// Cheap per-metre texture noise in [0, 1) (no interpolation).
#[inline]
pub fn grain(seed: u64, x: f64, y: f64, cell: f64) -> f64 {
    unit(hash(
        seed,
        0x0067_7261_696e,
        (x / cell).floor() as i64,
        (y / cell).floor() as i64,
    ))
}
