//! The backbone's one block — 3×3 convolution (padding 1) + bias, an
//! optional 2×2 max-pool, ReLU — forward and backward on plain `f32`
//! slices in NCHW order (`DESIGN.md` §3's backbone).
//!
//! Why by hand: burn-flex runs the block as three generic kernels (an
//! im2col convolution, a 3-D max-pool with i64 indices, an element-wise
//! ReLU) and its backward as three more, each through a freshly
//! allocated full-size tensor; on the small backbone's training shapes
//! that came to ~33 GFLOP/s where a plain product runs at ~180
//! (docs/experiments/training-speed.md). Here each image is cut into
//! strips of rows whose im2col matrix stays in cache; one `gemm` product
//! per strip, and bias, pool and ReLU applied to the product while it is
//! hot. The backward recomputes the strip's im2col instead of keeping it.
//!
//! Parallelism is over (image, strip) in the forward and over a fixed
//! split of the batch in the backward, summed in a fixed order: the
//! result does not depend on the number of threads.

use rayon::prelude::*;

/// Bytes of im2col matrix per strip: small enough to stay in L2.
const STRIP_BYTES: usize = 256 * 1024;
/// The backward's batch is cut into at most this many parts, whatever the
/// thread count, so that the weight gradient sums in a fixed order.
const BACKWARD_PARTS: usize = 8;

/// The shapes of one block on one batch.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct BlockShape {
    /// Images in the batch.
    pub n: usize,
    pub in_channels: usize,
    pub height: usize,
    pub width: usize,
    pub out_channels: usize,
    /// Whether a 2×2 max-pool (stride 2, odd edges dropped) follows.
    pub pool: bool,
}

impl BlockShape {
    /// Output height and width.
    pub fn out_hw(&self) -> (usize, usize) {
        if self.pool {
            (self.height / 2, self.width / 2)
        } else {
            (self.height, self.width)
        }
    }

    /// Elements of the output.
    pub fn out_len(&self) -> usize {
        let (h, w) = self.out_hw();
        self.n * self.out_channels * h * w
    }

    /// Rows of one image in, per output channel.
    fn k(&self) -> usize {
        self.in_channels * 9
    }

    fn image_len(&self) -> usize {
        self.in_channels * self.height * self.width
    }

    fn out_image_len(&self) -> usize {
        let (h, w) = self.out_hw();
        self.out_channels * h * w
    }

    /// Rows whose convolution reaches the output (a pool drops an odd last row).
    fn conv_rows(&self) -> usize {
        if self.pool {
            2 * (self.height / 2)
        } else {
            self.height
        }
    }

    /// Row ranges `[r0, r1)` covering `conv_rows`, each even-sized under a pool.
    fn strips(&self) -> Vec<(usize, usize)> {
        let per_row = (self.k() * self.width * 4).max(1);
        let mut rows = (STRIP_BYTES / per_row).max(1);
        if self.pool {
            rows = (rows & !1).max(2);
        }
        let end = self.conv_rows();
        (0..end)
            .step_by(rows)
            .map(|r0| (r0, (r0 + rows).min(end)))
            .collect()
    }
}

/// The forward pass: the block's output (`[n, out_channels, h', w']`) and,
/// under a pool, which of its window's four inputs each output took
/// (`2·dy + dx`, the first maximum on ties).
///
/// `weight` is `[out_channels, in_channels, 3, 3]`, `bias` `[out_channels]`.
pub fn forward(x: &[f32], weight: &[f32], bias: &[f32], s: &BlockShape) -> (Vec<f32>, Vec<u8>) {
    check_lengths(x, weight, bias, s);
    let strips = s.strips();
    let tasks: Vec<(usize, usize, usize)> = (0..s.n)
        .flat_map(|img| strips.iter().map(move |&(r0, r1)| (img, r0, r1)))
        .collect();
    let parts: Vec<(Vec<f32>, Vec<u8>)> = tasks
        .par_iter()
        .map_init(Vec::new, |col, &(img, r0, r1)| {
            let x_img = &x[img * s.image_len()..][..s.image_len()];
            strip_forward(x_img, weight, bias, s, r0, r1, col)
        })
        .collect();

    // Each strip's output is [out_channels, its rows, w']: lay them out in place.
    let (ho, wo) = s.out_hw();
    let mut out = vec![0.0f32; s.out_len()];
    let mut argmax = if s.pool {
        vec![0u8; s.out_len()]
    } else {
        Vec::new()
    };
    for (&(img, r0, r1), (y, a)) in tasks.iter().zip(&parts) {
        let (o0, o1) = if s.pool { (r0 / 2, r1 / 2) } else { (r0, r1) };
        let rows = (o1 - o0) * wo;
        for co in 0..s.out_channels {
            let at = img * s.out_image_len() + co * ho * wo + o0 * wo;
            out[at..at + rows].copy_from_slice(&y[co * rows..][..rows]);
            if s.pool {
                argmax[at..at + rows].copy_from_slice(&a[co * rows..][..rows]);
            }
        }
    }
    (out, argmax)
}

/// One strip's output `[out_channels, rows', w']` (rows' = its output rows).
fn strip_forward(
    x_img: &[f32],
    weight: &[f32],
    bias: &[f32],
    s: &BlockShape,
    r0: usize,
    r1: usize,
    col: &mut Vec<f32>,
) -> (Vec<f32>, Vec<u8>) {
    let (k, w, cout) = (s.k(), s.width, s.out_channels);
    let sw = (r1 - r0) * w;
    col.resize(k * sw, 0.0);
    im2col(x_img, s, r0, r1, col);
    let mut y = vec![0.0f32; cout * sw];
    matmul(
        MatMut::row_major(&mut y, cout, sw),
        Mat::row_major(weight, cout, k),
        Mat::row_major(col, k, sw),
        false,
    );
    if !s.pool {
        for (co, row) in y.chunks_mut(sw).enumerate() {
            let b = bias[co];
            row.iter_mut().for_each(|v| *v = (*v + b).max(0.0));
        }
        return (y, Vec::new());
    }
    let wo = s.width / 2;
    let orows = (r1 - r0) / 2;
    let mut out = vec![0.0f32; cout * orows * wo];
    let mut arg = vec![0u8; cout * orows * wo];
    for co in 0..cout {
        let b = bias[co];
        let plane = &y[co * sw..][..sw];
        for orow in 0..orows {
            let top = &plane[2 * orow * w..][..w];
            let bottom = &plane[(2 * orow + 1) * w..][..w];
            let at = (co * orows + orow) * wo;
            for oc in 0..wo {
                let c = [
                    top[2 * oc],
                    top[2 * oc + 1],
                    bottom[2 * oc],
                    bottom[2 * oc + 1],
                ];
                let mut best = 0;
                for i in 1..4 {
                    if c[i] > c[best] {
                        best = i;
                    }
                }
                out[at + oc] = (c[best] + b).max(0.0);
                arg[at + oc] = best as u8;
            }
        }
    }
    (out, arg)
}

/// Gradients of a loss through the block.
pub struct BlockGrads {
    /// `[n, in_channels, h, w]`, when asked for.
    pub x: Option<Vec<f32>>,
    pub weight: Vec<f32>,
    pub bias: Vec<f32>,
}

/// The backward pass, from the forward's input, output and pool choices
/// and the loss's gradient with respect to the output.
pub fn backward(
    x: &[f32],
    weight: &[f32],
    out: &[f32],
    argmax: &[u8],
    grad_out: &[f32],
    s: &BlockShape,
    want_x: bool,
) -> BlockGrads {
    assert_eq!(out.len(), s.out_len(), "block output length");
    assert_eq!(grad_out.len(), s.out_len(), "block output gradient length");
    assert!(
        !s.pool || argmax.len() == s.out_len(),
        "pool choices length"
    );
    let per_part = s.n.div_ceil(BACKWARD_PARTS).max(1);
    let strips = s.strips();
    let parts: Vec<BlockGrads> = (0..s.n)
        .step_by(per_part)
        .collect::<Vec<_>>()
        .par_iter()
        .map(|&first| {
            let images = first..(first + per_part).min(s.n);
            part_backward(x, weight, out, argmax, grad_out, s, want_x, images, &strips)
        })
        .collect();
    let mut total = BlockGrads {
        x: want_x.then(|| Vec::with_capacity(x.len())),
        weight: vec![0.0; weight.len()],
        bias: vec![0.0; s.out_channels],
    };
    for p in parts {
        total
            .weight
            .iter_mut()
            .zip(&p.weight)
            .for_each(|(t, v)| *t += v);
        total
            .bias
            .iter_mut()
            .zip(&p.bias)
            .for_each(|(t, v)| *t += v);
        if let (Some(t), Some(v)) = (total.x.as_mut(), p.x) {
            t.extend_from_slice(&v);
        }
    }
    total
}

#[allow(clippy::too_many_arguments)]
fn part_backward(
    x: &[f32],
    weight: &[f32],
    out: &[f32],
    argmax: &[u8],
    grad_out: &[f32],
    s: &BlockShape,
    want_x: bool,
    images: std::ops::Range<usize>,
    strips: &[(usize, usize)],
) -> BlockGrads {
    let (k, w, cout) = (s.k(), s.width, s.out_channels);
    let (ho, wo) = s.out_hw();
    let mut grads = BlockGrads {
        x: want_x.then(|| vec![0.0; images.len() * s.image_len()]),
        weight: vec![0.0; weight.len()],
        bias: vec![0.0; cout],
    };
    let (mut col, mut dy, mut dcol) = (Vec::new(), Vec::new(), Vec::new());
    for (i, img) in images.enumerate() {
        let x_img = &x[img * s.image_len()..][..s.image_len()];
        let o_img = img * s.out_image_len();
        for &(r0, r1) in strips {
            let sw = (r1 - r0) * w;
            col.resize(k * sw, 0.0);
            im2col(x_img, s, r0, r1, &mut col);

            // The gradient at the convolution's output, through ReLU and pool.
            dy.clear();
            dy.resize(cout * sw, 0.0);
            for co in 0..cout {
                let plane = &mut dy[co * sw..][..sw];
                let o_plane = o_img + co * ho * wo;
                if s.pool {
                    for orow in r0 / 2..r1 / 2 {
                        for oc in 0..wo {
                            let o = o_plane + orow * wo + oc;
                            if out[o] > 0.0 {
                                let a = argmax[o] as usize;
                                let r = 2 * orow + a / 2 - r0;
                                plane[r * w + 2 * oc + a % 2] = grad_out[o];
                            }
                        }
                    }
                } else {
                    let o = o_plane + r0 * w;
                    for (j, d) in plane.iter_mut().enumerate() {
                        if out[o + j] > 0.0 {
                            *d = grad_out[o + j];
                        }
                    }
                }
                grads.bias[co] += plane.iter().sum::<f32>();
            }

            // dW += dY · colᵀ
            matmul(
                MatMut::row_major(&mut grads.weight, cout, k),
                Mat::row_major(&dy, cout, sw),
                Mat::row_major(&col, k, sw).t(),
                true,
            );
            if let Some(dx) = grads.x.as_mut() {
                // dcol = Wᵀ · dY, folded back onto the image.
                dcol.resize(k * sw, 0.0);
                matmul(
                    MatMut::row_major(&mut dcol, k, sw),
                    Mat::row_major(weight, cout, k).t(),
                    Mat::row_major(&dy, cout, sw),
                    false,
                );
                let dx_img = &mut dx[i * s.image_len()..][..s.image_len()];
                col2im(&dcol, s, r0, r1, dx_img);
            }
        }
    }
    grads
}

fn check_lengths(x: &[f32], weight: &[f32], bias: &[f32], s: &BlockShape) {
    assert_eq!(x.len(), s.n * s.image_len(), "block input length for {s:?}");
    assert_eq!(
        weight.len(),
        s.out_channels * s.k(),
        "block weight length for {s:?}"
    );
    assert_eq!(bias.len(), s.out_channels, "block bias length for {s:?}");
}

/// The strip's im2col matrix `[in_channels·9, (r1 − r0)·w]`: row
/// `ci·9 + ky·3 + kx` holds input channel `ci` shifted by `(ky − 1, kx − 1)`,
/// zero outside the image.
fn im2col(x_img: &[f32], s: &BlockShape, r0: usize, r1: usize, col: &mut [f32]) {
    let (h, w) = (s.height, s.width);
    let sw = (r1 - r0) * w;
    for ci in 0..s.in_channels {
        let plane = &x_img[ci * h * w..][..h * w];
        for ky in 0..3 {
            for kx in 0..3 {
                let row = &mut col[(ci * 9 + ky * 3 + kx) * sw..][..sw];
                for r in r0..r1 {
                    let dst = &mut row[(r - r0) * w..][..w];
                    let Some(yy) = (r + ky).checked_sub(1).filter(|&yy| yy < h) else {
                        dst.fill(0.0);
                        continue;
                    };
                    let src = &plane[yy * w..][..w];
                    match kx {
                        0 => {
                            dst[0] = 0.0;
                            dst[1..].copy_from_slice(&src[..w - 1]);
                        }
                        1 => dst.copy_from_slice(src),
                        _ => {
                            dst[..w - 1].copy_from_slice(&src[1..]);
                            dst[w - 1] = 0.0;
                        }
                    }
                }
            }
        }
    }
}

/// The adjoint of [`im2col`]: adds each row of `dcol` back where it came from.
fn col2im(dcol: &[f32], s: &BlockShape, r0: usize, r1: usize, dx_img: &mut [f32]) {
    let (h, w) = (s.height, s.width);
    let sw = (r1 - r0) * w;
    let add = |d: &mut [f32], v: &[f32]| d.iter_mut().zip(v).for_each(|(d, v)| *d += v);
    for ci in 0..s.in_channels {
        let plane = &mut dx_img[ci * h * w..][..h * w];
        for ky in 0..3 {
            for kx in 0..3 {
                let row = &dcol[(ci * 9 + ky * 3 + kx) * sw..][..sw];
                for r in r0..r1 {
                    let Some(yy) = (r + ky).checked_sub(1).filter(|&yy| yy < h) else {
                        continue;
                    };
                    let src = &row[(r - r0) * w..][..w];
                    let dst = &mut plane[yy * w..][..w];
                    match kx {
                        0 => add(&mut dst[..w - 1], &src[1..]),
                        1 => add(dst, src),
                        _ => add(&mut dst[1..], &src[..w - 1]),
                    }
                }
            }
        }
    }
}

/// A read-only strided matrix view.
#[derive(Clone, Copy)]
struct Mat<'a> {
    data: &'a [f32],
    rows: usize,
    cols: usize,
    row_stride: usize,
    col_stride: usize,
}

impl<'a> Mat<'a> {
    fn row_major(data: &'a [f32], rows: usize, cols: usize) -> Self {
        assert!(
            data.len() >= rows * cols,
            "matrix of {rows}×{cols} over {} values",
            data.len()
        );
        Self {
            data,
            rows,
            cols,
            row_stride: cols,
            col_stride: 1,
        }
    }

    /// The transpose, as a view.
    fn t(self) -> Self {
        Self {
            rows: self.cols,
            cols: self.rows,
            row_stride: self.col_stride,
            col_stride: self.row_stride,
            ..self
        }
    }
}

struct MatMut<'a> {
    data: &'a mut [f32],
    rows: usize,
    cols: usize,
}

impl<'a> MatMut<'a> {
    fn row_major(data: &'a mut [f32], rows: usize, cols: usize) -> Self {
        assert!(
            data.len() >= rows * cols,
            "matrix of {rows}×{cols} over {} values",
            data.len()
        );
        Self { data, rows, cols }
    }
}

/// `dst = lhs · rhs`, or `dst += lhs · rhs` when `accumulate`; one thread
/// (the callers parallelize around it).
fn matmul(dst: MatMut, lhs: Mat, rhs: Mat, accumulate: bool) {
    let (m, n, k) = (dst.rows, dst.cols, lhs.cols);
    assert!(
        lhs.rows == m && rhs.rows == k && rhs.cols == n,
        "matmul shapes"
    );
    if m == 0 || n == 0 {
        return;
    }
    if k == 0 {
        if !accumulate {
            dst.data[..m * n].fill(0.0);
        }
        return;
    }
    // The views' asserts bound every index the product reads or writes.
    // SAFETY: `dst` is m×n row-major within its slice; `lhs` and `rhs` are
    // views whose last element (rows−1)·rs + (cols−1)·cs lies within theirs.
    for v in [lhs, rhs] {
        assert!((v.rows - 1) * v.row_stride + (v.cols - 1) * v.col_stride < v.data.len());
    }
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            dst.data.as_mut_ptr(),
            1,
            n as isize,
            accumulate,
            lhs.data.as_ptr(),
            lhs.col_stride as isize,
            lhs.row_stride as isize,
            rhs.data.as_ptr(),
            rhs.col_stride as isize,
            rhs.row_stride as isize,
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strips_cover_the_rows_in_even_pieces_under_a_pool() {
        let s = BlockShape {
            n: 1,
            in_channels: 64,
            height: 161,
            width: 320,
            out_channels: 64,
            pool: true,
        };
        let strips = s.strips();
        assert!(strips.len() > 1);
        assert_eq!(strips[0].0, 0);
        assert_eq!(strips.last().unwrap().1, 160);
        for pair in strips.windows(2) {
            assert_eq!(pair[0].1, pair[1].0);
        }
        assert!(strips.iter().all(|(a, b)| (b - a) % 2 == 0));
    }
}
