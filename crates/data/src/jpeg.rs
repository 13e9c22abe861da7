//! Baseline JPEG decoded the way IJG libjpeg 9 does it — the library GDAL
//! ships — so that a JPEG-compressed GeoTIFF reads here as it reads in GDAL.
//!
//! The difference that matters is chroma upsampling. libjpeg-turbo, Pillow
//! and the `jpeg-decoder` crate interpolate subsampled chroma with a
//! triangle filter; libjpeg 9 instead evaluates each chroma block's inverse
//! DCT at twice the density ("DCT scaling": a 16 × 16 IDCT of the 8 × 8
//! coefficients). The two disagree by up to ~13 levels where chroma changes
//! across block borders. Here every block's cosine series is evaluated at
//! the output pixel positions, which is libjpeg 9's upsampling in floating
//! point (within a level of its integer arithmetic).
//!
//! Scope: 8-bit sequential Huffman JPEG (SOF0/SOF1) with one interleaved
//! scan, chroma subsampled by 1 or 2 in each direction — what TIFF's JPEG
//! compression writes. Anything else is [`JpegError::Unsupported`], so that
//! a caller can hand it to a general decoder.

use std::f32::consts::PI;

#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum JpegError {
    /// A valid JPEG this decoder does not handle (progressive, 12-bit, …).
    #[error("unsupported JPEG: {0}")]
    Unsupported(String),
    /// The stream is damaged or truncated.
    #[error("malformed JPEG: {0}")]
    Malformed(String),
}

/// What the three components of a colour JPEG are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Colour {
    /// Y, Cb, Cr (JFIF, and TIFF's photometric YCbCr): converted to RGB.
    YCbCr,
    /// Samples as stored (TIFF's photometric RGB).
    AsStored,
}

/// A decoded image: `components` interleaved 8-bit samples per pixel.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    pub width: usize,
    pub height: usize,
    pub components: usize,
    pub pixels: Vec<u8>,
}

struct Component {
    id: u8,
    h: usize,
    v: usize,
    quant: usize,
    dc: usize,
    ac: usize,
}

/// Canonical Huffman table (JPEG Annex C) with a 9-bit lookup for short codes.
#[derive(Clone)]
struct Huffman {
    /// For each 9-bit prefix: (code length, symbol), length 0 if longer.
    fast: Vec<(u8, u8)>,
    /// Largest code of each length 1..=16 (−1 if none), and the index of
    /// that length's first code in `symbols` minus its first code.
    max_code: [i32; 17],
    offset: [i32; 17],
    symbols: Vec<u8>,
}

const FAST_BITS: u32 = 9;

impl Huffman {
    fn new(counts: &[u8; 16], symbols: Vec<u8>) -> Result<Self, JpegError> {
        let mut max_code = [-1i32; 17];
        let mut offset = [0i32; 17];
        let mut fast = vec![(0u8, 0u8); 1 << FAST_BITS];
        let (mut code, mut k) = (0i32, 0usize);
        for len in 1..=16usize {
            let n = usize::from(counts[len - 1]);
            offset[len] = k as i32 - code;
            for _ in 0..n {
                if code >= 1 << len {
                    return Err(JpegError::Malformed(
                        "Huffman table has too many codes".into(),
                    ));
                }
                if len as u32 <= FAST_BITS {
                    let shift = FAST_BITS - len as u32;
                    let base = (code as usize) << shift;
                    for e in &mut fast[base..base + (1 << shift)] {
                        *e = (len as u8, symbols[k]);
                    }
                }
                code += 1;
                k += 1;
            }
            if n > 0 {
                max_code[len] = code - 1;
            }
            code <<= 1;
        }
        Ok(Self {
            fast,
            max_code,
            offset,
            symbols,
        })
    }
}

/// Bits of the entropy-coded segment: byte stuffing removed, stopping at
/// the next marker; past it, zero bits whose use is counted as truncation.
struct Bits<'a> {
    data: &'a [u8],
    pos: usize,
    acc: u64,
    n: u32,
    padding: u32,
}

impl<'a> Bits<'a> {
    fn fill(&mut self) {
        while self.n <= 56 {
            let byte = match self.data.get(self.pos) {
                Some(&0xFF) if self.data.get(self.pos + 1) == Some(&0) => {
                    self.pos += 2;
                    0xFF
                }
                Some(&0xFF) | None => {
                    self.padding += 8;
                    0
                }
                Some(&b) => {
                    self.pos += 1;
                    b
                }
            };
            self.acc |= u64::from(byte) << (56 - self.n);
            self.n += 8;
        }
    }

    fn peek(&mut self, bits: u32) -> u32 {
        if self.n < bits {
            self.fill();
        }
        (self.acc >> (64 - bits)) as u32
    }

    fn skip(&mut self, bits: u32) {
        self.acc <<= bits;
        self.n -= bits;
    }

    fn take(&mut self, bits: u32) -> u32 {
        if bits == 0 {
            return 0;
        }
        let v = self.peek(bits);
        self.skip(bits);
        v
    }

    /// A `bits`-bit magnitude category value, sign-extended (F.2.2.1).
    fn signed(&mut self, bits: u32) -> i32 {
        let v = self.take(bits) as i32;
        if bits > 0 && v < 1 << (bits - 1) {
            v - (1 << bits) + 1
        } else {
            v
        }
    }

    fn symbol(&mut self, t: &Huffman) -> Result<u8, JpegError> {
        let (len, sym) = t.fast[self.peek(FAST_BITS) as usize];
        if len > 0 {
            self.skip(u32::from(len));
            return Ok(sym);
        }
        let word = self.peek(16) as i32;
        for len in FAST_BITS as usize + 1..=16 {
            let code = word >> (16 - len);
            if code <= t.max_code[len] {
                self.skip(len as u32);
                return t
                    .symbols
                    .get((code + t.offset[len]) as usize)
                    .copied()
                    .ok_or_else(|| JpegError::Malformed("Huffman code out of range".into()));
            }
        }
        Err(JpegError::Malformed("invalid Huffman code".into()))
    }

    /// Whether bits past the end of the segment were consumed.
    fn overran(&self) -> bool {
        self.padding > self.n
    }

    /// Drops the partial byte and reads the restart marker that must follow.
    fn restart(&mut self) -> Result<(), JpegError> {
        self.acc = 0;
        self.n = 0;
        self.padding = 0;
        match self.data.get(self.pos..self.pos + 2) {
            Some([0xFF, m]) if (0xD0..=0xD7).contains(m) => {
                self.pos += 2;
                Ok(())
            }
            _ => Err(JpegError::Malformed(format!(
                "expected a restart marker at byte {}",
                self.pos
            ))),
        }
    }
}

/// Natural (row-major) index of the k-th coefficient in zig-zag order.
const ZIGZAG: [usize; 64] = [
    0, 1, 8, 16, 9, 2, 3, 10, 17, 24, 32, 25, 18, 11, 4, 5, 12, 19, 26, 33, 40, 48, 41, 34, 27, 20,
    13, 6, 7, 14, 21, 28, 35, 42, 49, 56, 57, 50, 43, 36, 29, 22, 15, 23, 30, 37, 44, 51, 58, 59,
    52, 45, 38, 31, 39, 46, 53, 60, 61, 54, 47, 55, 62, 63,
];

/// Basis of the 8-coefficient inverse DCT sampled at `n` = 8 or 16 points,
/// frequency-major: `basis[u * 16 + i] = C(u)/2 · cos((2i + 1)uπ / 2n)`.
fn idct_basis(n: usize) -> [f32; 128] {
    let mut b = [0f32; 128];
    for u in 0..8 {
        let c = if u == 0 { 0.5f32.sqrt() } else { 1.0 };
        for i in 0..n {
            let arg = (2 * i + 1) as f32 * u as f32 * PI / (2 * n) as f32;
            b[u * 16 + i] = c / 2.0 * arg.cos();
        }
    }
    b
}

/// Writes the inverse DCT of `coef` (natural order, `rows_used` rows with
/// non-zero coefficients) sampled on an `nx` × `ny` grid, level-shifted and
/// clamped, into `out` (row stride `stride`).
fn idct(
    coef: &[f32; 64],
    rows_used: usize,
    (bx, by): (&[f32; 128], &[f32; 128]),
    (nx, ny): (usize, usize),
    out: &mut [f32],
    stride: usize,
) {
    // Horizontal pass: each coefficient row to nx samples, skipping zeros.
    let mut rows = [[0f32; 16]; 8];
    for (v, row) in rows.iter_mut().enumerate().take(rows_used) {
        for u in 0..8 {
            let c = coef[v * 8 + u];
            if c != 0.0 {
                let basis = &bx[u * 16..u * 16 + 16];
                for (r, b) in row.iter_mut().zip(basis) {
                    *r += c * b;
                }
            }
        }
    }
    // Vertical pass.
    for j in 0..ny {
        let mut acc = [128f32; 16];
        for (v, row) in rows.iter().enumerate().take(rows_used) {
            let w = by[v * 16 + j];
            for (a, r) in acc.iter_mut().zip(row) {
                *a += w * r;
            }
        }
        for (o, a) in out[j * stride..j * stride + nx].iter_mut().zip(&acc) {
            *o = a.clamp(0.0, 255.0);
        }
    }
}

fn marker_error(what: &str) -> JpegError {
    JpegError::Malformed(format!("{what} segment is truncated"))
}

/// Decodes a baseline JPEG (see the module docs for the scope).
pub fn decode(data: &[u8], colour: Colour) -> Result<Image, JpegError> {
    if data.get(..2) != Some(&[0xFF, 0xD8]) {
        return Err(JpegError::Malformed("no SOI marker".into()));
    }
    let mut quant = [[0u16; 64]; 4];
    let mut dc: [Option<Huffman>; 4] = Default::default();
    let mut ac: [Option<Huffman>; 4] = Default::default();
    let mut frame: Option<(usize, usize, Vec<Component>)> = None;
    let mut restart_interval = 0usize;
    let mut pos = 2;
    loop {
        // Markers may be preceded by fill bytes 0xFF.
        while data.get(pos) == Some(&0xFF) && data.get(pos + 1) == Some(&0xFF) {
            pos += 1;
        }
        let marker = match data.get(pos..pos + 2) {
            Some([0xFF, m]) => *m,
            _ => {
                return Err(JpegError::Malformed(format!(
                    "expected a marker at byte {pos}"
                )))
            }
        };
        pos += 2;
        if marker == 0xD9 {
            return Err(JpegError::Malformed("no scan before EOI".into()));
        }
        if (0xD0..=0xD7).contains(&marker) || marker == 0x01 {
            continue;
        }
        let len = match data.get(pos..pos + 2) {
            Some(b) => usize::from(u16::from_be_bytes([b[0], b[1]])),
            None => return Err(marker_error("marker")),
        };
        let seg = data
            .get(pos + 2..pos + len.max(2))
            .ok_or_else(|| marker_error(&format!("marker 0xFF{marker:02X}")))?;
        pos += len;
        match marker {
            0xDB => {
                let mut s = seg;
                while let [pq_tq, rest @ ..] = s {
                    let (precision, id) = (pq_tq >> 4, usize::from(pq_tq & 15));
                    let size = if precision == 0 { 64 } else { 128 };
                    if id > 3 || rest.len() < size {
                        return Err(marker_error("DQT"));
                    }
                    for k in 0..64 {
                        quant[id][k] = if precision == 0 {
                            u16::from(rest[k])
                        } else {
                            u16::from_be_bytes([rest[2 * k], rest[2 * k + 1]])
                        };
                    }
                    s = &rest[size..];
                }
            }
            0xC4 => {
                let mut s = seg;
                while s.len() >= 17 {
                    let (class, id) = (s[0] >> 4, usize::from(s[0] & 15));
                    let counts: [u8; 16] = s[1..17].try_into().expect("16 bytes");
                    let n: usize = counts.iter().map(|&c| usize::from(c)).sum();
                    if id > 3 || class > 1 || s.len() < 17 + n {
                        return Err(marker_error("DHT"));
                    }
                    let table = Huffman::new(&counts, s[17..17 + n].to_vec())?;
                    if class == 0 {
                        dc[id] = Some(table);
                    } else {
                        ac[id] = Some(table);
                    }
                    s = &s[17 + n..];
                }
            }
            0xC0 | 0xC1 => {
                if seg.len() < 6 {
                    return Err(marker_error("SOF"));
                }
                if seg[0] != 8 {
                    return Err(JpegError::Unsupported(format!("{}-bit samples", seg[0])));
                }
                let height = usize::from(u16::from_be_bytes([seg[1], seg[2]]));
                let width = usize::from(u16::from_be_bytes([seg[3], seg[4]]));
                let n = usize::from(seg[5]);
                if seg.len() < 6 + 3 * n {
                    return Err(marker_error("SOF"));
                }
                if width == 0 || height == 0 {
                    return Err(JpegError::Unsupported(format!(
                        "a {width}×{height} frame (size from a DNL marker)"
                    )));
                }
                if n != 1 && n != 3 {
                    return Err(JpegError::Unsupported(format!("{n} components")));
                }
                let comps = seg[6..6 + 3 * n]
                    .chunks_exact(3)
                    .map(|c| Component {
                        id: c[0],
                        h: usize::from(c[1] >> 4),
                        v: usize::from(c[1] & 15),
                        quant: usize::from(c[2] & 3),
                        dc: 0,
                        ac: 0,
                    })
                    .collect();
                frame = Some((width, height, comps));
            }
            0xC2..=0xCF if marker != 0xC4 && marker != 0xC8 && marker != 0xCC => {
                return Err(JpegError::Unsupported(format!(
                    "frame type 0xFF{marker:02X} (only baseline and extended sequential Huffman are read)"
                )))
            }
            0xDD => {
                let b = seg.get(..2).ok_or_else(|| marker_error("DRI"))?;
                restart_interval = usize::from(u16::from_be_bytes([b[0], b[1]]));
            }
            0xDA => {
                let (width, height, mut comps) = frame
                    .ok_or_else(|| JpegError::Malformed("scan before the frame header".into()))?;
                select_tables(seg, &mut comps)?;
                let tables = Tables {
                    quant: &quant,
                    dc: &dc,
                    ac: &ac,
                };
                let scan = &data[pos..];
                return decode_scan(scan, (width, height), &comps, &tables, restart_interval, colour);
            }
            _ => {} // APPn, COM and other segments: skipped.
        }
    }
}

/// Reads a scan header's Huffman table choices into `comps`.
fn select_tables(seg: &[u8], comps: &mut [Component]) -> Result<(), JpegError> {
    let n = usize::from(*seg.first().ok_or_else(|| marker_error("SOS"))?);
    if n != comps.len() {
        return Err(JpegError::Unsupported(
            "components in separate scans".into(),
        ));
    }
    let selectors = seg.get(1..1 + 2 * n).ok_or_else(|| marker_error("SOS"))?;
    for sel in selectors.chunks_exact(2) {
        let c = comps.iter_mut().find(|c| c.id == sel[0]).ok_or_else(|| {
            JpegError::Malformed(format!("scan names unknown component {}", sel[0]))
        })?;
        c.dc = usize::from(sel[1] >> 4);
        c.ac = usize::from(sel[1] & 15);
        if c.dc > 3 || c.ac > 3 {
            return Err(JpegError::Malformed(format!(
                "component {} selects Huffman table {}/{}",
                c.id, c.dc, c.ac
            )));
        }
    }
    Ok(())
}

struct Tables<'a> {
    quant: &'a [[u16; 64]; 4],
    dc: &'a [Option<Huffman>; 4],
    ac: &'a [Option<Huffman>; 4],
}

fn decode_scan(
    data: &[u8],
    (width, height): (usize, usize),
    comps: &[Component],
    tables: &Tables,
    restart_interval: usize,
    colour: Colour,
) -> Result<Image, JpegError> {
    // A single-component scan is not interleaved: its MCU is one block.
    let single = comps.len() == 1;
    let (hmax, vmax) = if single {
        (1, 1)
    } else {
        (
            comps.iter().map(|c| c.h).max().unwrap_or(1),
            comps.iter().map(|c| c.v).max().unwrap_or(1),
        )
    };
    let mut scale = Vec::with_capacity(comps.len());
    for c in comps {
        let (h, v) = if single { (1, 1) } else { (c.h, c.v) };
        if h == 0 || v == 0 || hmax % h != 0 || vmax % v != 0 || hmax / h > 2 || vmax / v > 2 {
            return Err(JpegError::Unsupported(format!(
                "sampling factors {h}×{v} of {hmax}×{vmax}"
            )));
        }
        let huff = (tables.dc[c.dc].as_ref(), tables.ac[c.ac].as_ref());
        if huff.0.is_none() || huff.1.is_none() {
            return Err(JpegError::Malformed(format!(
                "component {} uses an undefined Huffman table",
                c.id
            )));
        }
        scale.push((hmax / h, vmax / v, h, v));
    }
    let (mcu_w, mcu_h) = (8 * hmax, 8 * vmax);
    let (mcus_x, mcus_y) = (width.div_ceil(mcu_w), height.div_ceil(mcu_h));
    let (plane_w, plane_h) = (mcus_x * mcu_w, mcus_y * mcu_h);
    // Every block takes at least two bits (a DC and an end-of-block code):
    // a header claiming more blocks than the data can hold is refused
    // before its planes are allocated.
    let blocks_per_mcu: usize = scale.iter().map(|&(_, _, h, v)| h * v).sum();
    if (mcus_x * mcus_y).saturating_mul(blocks_per_mcu) > data.len().saturating_mul(4) {
        return Err(JpegError::Malformed(format!(
            "{} bytes of scan data cannot hold a {width}×{height} image",
            data.len()
        )));
    }
    let mut planes = vec![vec![0f32; plane_w * plane_h]; comps.len()];
    let bases = [idct_basis(8), idct_basis(16)];
    let mut bits = Bits {
        data,
        pos: 0,
        acc: 0,
        n: 0,
        padding: 0,
    };
    let mut pred = vec![0i32; comps.len()];
    let mut coef = [0f32; 64];
    let total = mcus_x * mcus_y;
    for m in 0..total {
        if restart_interval > 0 && m > 0 && m % restart_interval == 0 {
            bits.restart()?;
            pred.iter_mut().for_each(|p| *p = 0);
        }
        let (mx, my) = (m % mcus_x, m / mcus_x);
        for (ci, c) in comps.iter().enumerate() {
            let (sx, sy, h, v) = scale[ci];
            let (dct, act) = (
                tables.dc[c.dc].as_ref().expect("checked"),
                tables.ac[c.ac].as_ref().expect("checked"),
            );
            let q = &tables.quant[c.quant];
            for by in 0..v {
                for bx in 0..h {
                    coef.fill(0.0);
                    let mut rows_used = 1;
                    let s = bits.symbol(dct)?;
                    if s > 16 {
                        return Err(JpegError::Malformed("DC category over 16".into()));
                    }
                    pred[ci] = pred[ci].wrapping_add(bits.signed(u32::from(s)));
                    coef[0] = pred[ci] as f32 * f32::from(q[0]);
                    let mut k = 1;
                    while k < 64 {
                        let rs = bits.symbol(act)?;
                        let (run, size) = (usize::from(rs >> 4), u32::from(rs & 15));
                        if size == 0 {
                            if run != 15 {
                                break;
                            }
                            k += 16;
                            continue;
                        }
                        k += run;
                        if k > 63 {
                            return Err(JpegError::Malformed("AC run past the block".into()));
                        }
                        coef[ZIGZAG[k]] = bits.signed(size) as f32 * f32::from(q[k]);
                        rows_used = rows_used.max(ZIGZAG[k] / 8 + 1);
                        k += 1;
                    }
                    // Inverse DCT sampled at (8·sx) × (8·sy) points.
                    let (nx, ny) = (8 * sx, 8 * sy);
                    let (x0, y0) = ((mx * h + bx) * nx, (my * v + by) * ny);
                    idct(
                        &coef,
                        rows_used,
                        (&bases[sx - 1], &bases[sy - 1]),
                        (nx, ny),
                        &mut planes[ci][y0 * plane_w + x0..],
                        plane_w,
                    );
                }
            }
        }
        if bits.overran() {
            return Err(JpegError::Malformed(format!(
                "entropy-coded data ends in MCU {m} of {total}"
            )));
        }
    }
    let n = comps.len();
    let mut pixels = Vec::with_capacity(width * height * n);
    for y in 0..height {
        for x in 0..width {
            let i = y * plane_w + x;
            if n == 3 && colour == Colour::YCbCr {
                let (yy, cb, cr) = (planes[0][i], planes[1][i] - 128.0, planes[2][i] - 128.0);
                let q = |v: f32| v.round().clamp(0.0, 255.0) as u8;
                pixels.extend([
                    q(yy + 1.402 * cr),
                    q(yy - 0.344_136 * cb - 0.714_136 * cr),
                    q(yy + 1.772 * cb),
                ]);
            } else {
                pixels.extend(planes.iter().map(|p| p[i].round() as u8));
            }
        }
    }
    Ok(Image {
        width,
        height,
        components: n,
        pixels,
    })
}
