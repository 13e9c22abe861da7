//! The losses of `DESIGN.md` §5, in similarity form (S = cosine).

use burn::tensor::activation::softplus;
use burn::tensor::{Tensor, TensorData};
use serde::{Deserialize, Serialize};

/// Soft-margin triplet: mean over anchors i and negatives j of
/// log(1 + e^{−α(S_pos,i − S_neg,ij)}). `pos` [B], `neg` [B, M]; `valid`
/// [B, M] is 1 for a true negative and 0 for a pair left out (a tile that
/// contains the anchor's pose is no negative).
pub fn soft_margin_triplet(
    pos: Tensor<1>,
    neg: Tensor<2>,
    valid: Tensor<2>,
    alpha: f64,
) -> Tensor<1> {
    let [b, m] = neg.dims();
    let gap = pos.reshape([b, 1]).repeat_dim(1, m) - neg;
    masked_mean(softplus(gap * (-alpha), 1.0), valid)
}

/// Mean of the entries of `x` where `valid` is 1.
fn masked_mean(x: Tensor<2>, valid: Tensor<2>) -> Tensor<1> {
    let n = valid.clone().sum();
    (x * valid).sum() / n.clamp_min(1.0)
}

/// Symmetric InfoNCE with label smoothing (CLIP; Sample4Geo, ICCV 2023),
/// over a batch's scores at logit scale `scale` ([1]; e^t with t learnt):
/// each view against its positive tile and every tile that is a true
/// negative of it (`neg`, `valid` as for [`soft_margin_triplet`]), and each
/// positive tile against every view whose pose it does not contain. The
/// columns 1..B of `neg` must be the other examples' positive tiles in
/// order (as `step::BatchScores` has them); the rest (the hard negative in
/// column 0, anywhere tiles, wrong offsets) only enter the views' side.
pub fn info_nce(
    pos: Tensor<1>,
    neg: Tensor<2>,
    valid: Tensor<2>,
    scale: Tensor<1>,
    smoothing: f64,
) -> Tensor<1> {
    let [b, m] = neg.dims();
    assert!(
        m >= b,
        "the negatives lack the other examples' positive tiles"
    );
    let device = neg.device();
    // All of a view's tiles, its positive first.
    let x = Tensor::cat(vec![pos.reshape([b, 1]), neg], 1); // [B, 1 + M]
    let v = Tensor::cat(vec![Tensor::ones([b, 1], &device), valid], 1);
    let first = one_hot_columns(b, 1 + m, |_| 0, &device);
    let views = smoothed_cross_entropy(x.clone(), v.clone(), first, scale.clone(), smoothing);
    // The square matrix S[i, j] = view i against example j's positive tile.
    let idx: Vec<i64> = (0..b)
        .flat_map(|i| {
            (0..b).map(move |j| {
                if i == j {
                    0
                } else {
                    2 + j as i64 - i64::from(j > i)
                }
            })
        })
        .collect();
    let idx = Tensor::<2, burn::tensor::Int>::from_data(TensorData::new(idx, [b, b]), &device);
    let square = x.gather(1, idx.clone()).transpose(); // rows: tiles
    let square_valid = v.gather(1, idx).transpose();
    let diagonal = one_hot_columns(b, b, |i| i, &device);
    let tiles = smoothed_cross_entropy(square, square_valid, diagonal, scale, smoothing);
    (views + tiles) / 2.0
}

/// [rows, cols] with a 1 in column `at(row)` of each row.
fn one_hot_columns(
    rows: usize,
    cols: usize,
    at: impl Fn(usize) -> usize,
    device: &burn::tensor::Device,
) -> Tensor<2> {
    let mut t = vec![0.0f32; rows * cols];
    for r in 0..rows {
        t[r * cols + at(r)] = 1.0;
    }
    Tensor::from_data(TensorData::new(t, [rows, cols]), device)
}

/// Mean over rows of the cross-entropy of softmax(scale · logits) over the
/// row's entries marked `valid`, against the target `onehot` smoothed by
/// `smoothing` uniformly over those entries.
fn smoothed_cross_entropy(
    logits: Tensor<2>,
    valid: Tensor<2>,
    onehot: Tensor<2>,
    scale: Tensor<1>,
    smoothing: f64,
) -> Tensor<1> {
    let [r, c] = logits.dims();
    // Entries left out sink far below any logit (|scale · cos| ≤ 100).
    let l = logits * scale.reshape([1, 1]).expand([r, c]) - (valid.clone().neg() + 1.0) * 1e4;
    let top = l.clone().max_dim(1).detach(); // [r, 1], for a stable log-sum-exp
    let lse = (l.clone() - top.clone().expand([r, c]))
        .exp()
        .sum_dim(1)
        .log()
        + top;
    let logp = l - lse.expand([r, c]);
    let n = valid.clone().sum_dim(1); // [r, 1]
    let target = (onehot * logp.clone()).sum_dim(1);
    let uniform = (valid * logp).sum_dim(1) / n;
    (target * (1.0 - smoothing) + uniform * smoothing)
        .neg()
        .mean()
}

/// The trinomial loss's parameters (the seed's parameter table).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Trinomial {
    pub alpha_p: f64,
    pub alpha_s: f64,
    pub alpha_n: f64,
    pub m_p: f64,
    pub m_s: f64,
    pub m_n: f64,
}

impl Default for Trinomial {
    fn default() -> Self {
        Self {
            alpha_p: 5.0,
            alpha_s: 6.0,
            alpha_n: 20.0,
            m_p: 0.0,
            m_s: 0.3,
            m_n: 0.7,
        }
    }
}

impl Trinomial {
    /// Σ log(1+e^{−α_p(S_p−m_p)})/(N_p α_p) + Σ log(1+e^{α_n(S_n−m_n)})/(N_n α_n)
    /// + Σ log(1+e^{−α_s(S_s−m_s)})/(N_s α_s).
    ///
    /// `pos` [B], `semi` [B], `neg` [B, M]; the negatives' sum runs over
    /// those `valid` marks (see [`soft_margin_triplet`]).
    pub fn loss(
        &self,
        pos: Tensor<1>,
        semi: Tensor<1>,
        neg: Tensor<2>,
        valid: Tensor<2>,
    ) -> Tensor<1> {
        let term = |s: Tensor<1>, a: f64, m: f64, sign: f64| {
            softplus((s - m) * (sign * a), 1.0).mean() / a
        };
        term(pos, self.alpha_p, self.m_p, -1.0)
            + masked_mean(softplus((neg - self.m_n) * self.alpha_n, 1.0), valid) / self.alpha_n
            + term(semi, self.alpha_s, self.m_s, -1.0)
    }
}

/// Which loss a step uses (the paper: triplet first, then trinomial).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Loss {
    /// Soft-margin triplet; with `semi_positives`, each semi-positive tile
    /// (at the pose's true offset in it) is a second positive beside the
    /// centred one.
    Triplet {
        alpha: f64,
        semi_positives: bool,
    },
    Trinomial(Trinomial),
    /// Symmetric InfoNCE with label smoothing and a learnt temperature
    /// ([`info_nce`], [`Temperature`]).
    InfoNce {
        smoothing: f64,
    },
}

/// InfoNCE's learnt logit scale e^t, updated by an Adam of its own: it
/// lives outside the network, as nothing at inference uses it. CLIP's
/// start t = ln(1/0.07) and ceiling e^t ≤ 100.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Temperature {
    pub log_scale: f64,
    /// Adam's moments and step count.
    m: f64,
    v: f64,
    steps: u64,
}

impl Default for Temperature {
    fn default() -> Self {
        Self {
            log_scale: (1.0f64 / 0.07).ln(),
            m: 0.0,
            v: 0.0,
            steps: 0,
        }
    }
}

impl Temperature {
    /// The largest log scale (CLIP clips e^t at 100).
    pub const MAX_LOG_SCALE: f64 = 4.605_170_185_988_092;

    /// One Adam step (burn's defaults: β = 0.9, 0.999, ε = 1e-5) on the
    /// gradient of the loss with respect to t.
    pub fn update(&mut self, grad: f64, lr: f64) {
        let (b1, b2, eps) = (0.9, 0.999, 1e-5);
        self.steps += 1;
        self.m = b1 * self.m + (1.0 - b1) * grad;
        self.v = b2 * self.v + (1.0 - b2) * grad * grad;
        let n = self.steps as i32;
        let m = self.m / (1.0 - b1.powi(n));
        let v = self.v / (1.0 - b2.powi(n));
        self.log_scale = (self.log_scale - lr * m / (v.sqrt() + eps)).min(Self::MAX_LOG_SCALE);
    }
}

impl Loss {
    /// Whether the loss scores the semi-positive tiles.
    pub fn uses_semis(self) -> bool {
        !matches!(
            self,
            Self::Triplet {
                semi_positives: false,
                ..
            } | Self::InfoNce { .. }
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::tensor::{Device, TensorData};

    fn t1(v: &[f32]) -> Tensor<1> {
        Tensor::from_data(TensorData::new(v.to_vec(), [v.len()]), &Device::flex())
    }
    fn t2(v: &[f32]) -> Tensor<2> {
        Tensor::from_data(
            TensorData::new(v.to_vec(), [2, v.len() / 2]),
            &Device::flex(),
        )
    }
    fn scalar(t: Tensor<1>) -> f64 {
        f64::from(t.into_data().convert::<f32>().as_slice::<f32>().unwrap()[0])
    }
    fn sp(x: f64) -> f64 {
        (1.0 + x.exp()).ln()
    }

    #[test]
    fn triplet_by_hand() {
        let pos = t1(&[0.9, 0.2]);
        let neg = Tensor::from_data(
            TensorData::new(vec![0.1f32, 0.5, 0.4, 0.2], [2, 2]),
            &Device::flex(),
        );
        let want = (sp(-10.0 * 0.8) + sp(-10.0 * 0.4) + sp(-10.0 * -0.2) + sp(-10.0 * 0.0)) / 4.0;
        let all = t2(&[1.0, 1.0, 1.0, 1.0]);
        let got = scalar(soft_margin_triplet(pos.clone(), neg.clone(), all, 10.0));
        assert!((got - want).abs() < 1e-5);
        // Leaving out the third pair: the mean of the other three.
        let want = (sp(-10.0 * 0.8) + sp(-10.0 * 0.4) + sp(-10.0 * 0.0)) / 3.0;
        let got = scalar(soft_margin_triplet(
            pos,
            neg,
            t2(&[1.0, 1.0, 0.0, 1.0]),
            10.0,
        ));
        assert!((got - want).abs() < 1e-5);
    }

    #[test]
    fn trinomial_by_hand() {
        let t = Trinomial::default();
        let (p, s, n) = ([0.8f32, 0.6], [0.4f32, 0.1], [0.75f32, 0.2, 0.3, 0.9]);
        let neg = Tensor::from_data(TensorData::new(n.to_vec(), [2, 2]), &Device::flex());
        let want = (p.iter().map(|&x| sp(-5.0 * f64::from(x))).sum::<f64>() / 2.0) / 5.0
            + (n.iter()
                .map(|&x| sp(20.0 * (f64::from(x) - 0.7)))
                .sum::<f64>()
                / 4.0)
                / 20.0
            + (s.iter()
                .map(|&x| sp(-6.0 * (f64::from(x) - 0.3)))
                .sum::<f64>()
                / 2.0)
                / 6.0;
        let all = t2(&[1.0; 4]);
        assert!((scalar(t.loss(t1(&p), t1(&s), neg.clone(), all)) - want).abs() < 1e-5);
        // Without the last negative, its term is the mean of the other three.
        let kept = n[..3]
            .iter()
            .map(|&x| sp(20.0 * (f64::from(x) - 0.7)))
            .sum::<f64>()
            / 3.0;
        let full = n
            .iter()
            .map(|&x| sp(20.0 * (f64::from(x) - 0.7)))
            .sum::<f64>()
            / 4.0;
        let want = want - full / 20.0 + kept / 20.0;
        let got = scalar(t.loss(t1(&p), t1(&s), neg, t2(&[1.0, 1.0, 1.0, 0.0])));
        assert!((got - want).abs() < 1e-5);
    }

    #[test]
    fn info_nce_by_hand() {
        // Two views; neg columns: [hard, the other's positive].
        let (p, n) = ([0.8f64, 0.5], [[0.3f64, 0.1], [0.2, 0.6]]);
        let (scale, eps) = (10.0f64, 0.1);
        // Smoothed cross-entropy of one row of logits against index t.
        let ce = |l: &[f64], t: usize| {
            let lse = l.iter().map(|x| (scale * x).exp()).sum::<f64>().ln();
            let logp: Vec<f64> = l.iter().map(|x| scale * x - lse).collect();
            -(1.0 - eps) * logp[t] - eps * logp.iter().sum::<f64>() / l.len() as f64
        };
        // Views: [pos, hard, other]; tiles: column j of S = [[p0, n0_1], [n1_1, p1]].
        let views = (ce(&[p[0], n[0][0], n[0][1]], 0) + ce(&[p[1], n[1][0], n[1][1]], 0)) / 2.0;
        let tiles = (ce(&[p[0], n[1][1]], 0) + ce(&[n[0][1], p[1]], 1)) / 2.0;
        let want = (views + tiles) / 2.0;
        let neg = |v: [[f64; 2]; 2]| {
            Tensor::from_data(
                TensorData::new(
                    v.iter().flatten().map(|&x| x as f32).collect::<Vec<_>>(),
                    [2, 2],
                ),
                &Device::flex(),
            )
        };
        let pos = t1(&[p[0] as f32, p[1] as f32]);
        let got = scalar(info_nce(
            pos.clone(),
            neg(n),
            t2(&[1.0; 4]),
            t1(&[10.0]),
            eps,
        ));
        assert!((got - want).abs() < 1e-5, "{got} against {want}");
        // A pair left out (view 1's hard negative) leaves its row's softmax.
        let views = (ce(&[p[0], n[0][0], n[0][1]], 0) + ce(&[p[1], n[1][1]], 0)) / 2.0;
        let want = (views + tiles) / 2.0;
        let got = scalar(info_nce(
            pos,
            neg(n),
            t2(&[1.0, 1.0, 0.0, 1.0]),
            t1(&[10.0]),
            eps,
        ));
        assert!((got - want).abs() < 1e-5, "{got} against {want}");
    }

    #[test]
    fn info_nce_pulls_positives_up_and_pushes_negatives_down() {
        // At a scale where no softmax is saturated yet (past 1 − ε + ε/n the
        // smoothed target asks for no more, and the signs turn).
        let device = Device::flex().autodiff();
        let pos =
            Tensor::<1>::from_data(TensorData::new(vec![0.6f32, 0.5], [2]), &device).require_grad();
        let neg = Tensor::<2>::from_data(
            TensorData::new(vec![0.3f32, 0.2, 0.1, 0.25], [2, 2]),
            &device,
        )
        .require_grad();
        let scale =
            Tensor::<1>::from_data(TensorData::new(vec![2.0f32], [1]), &device).require_grad();
        let valid = Tensor::<2>::ones([2, 2], &device);
        let l = info_nce(pos.clone(), neg.clone(), valid, scale.clone(), 0.1);
        let grads = l.backward();
        let g = |t: &Tensor<1>| {
            t.grad(&grads)
                .unwrap()
                .into_data()
                .convert::<f32>()
                .try_to_vec::<f32>()
                .unwrap()
        };
        let gn = neg
            .grad(&grads)
            .unwrap()
            .into_data()
            .convert::<f32>()
            .try_to_vec::<f32>()
            .unwrap();
        assert!(g(&pos).iter().all(|&x| x < 0.0), "{:?}", g(&pos));
        assert!(gn.iter().all(|&x| x > 0.0), "{gn:?}");
        // Every positive above its negatives: a sharper softmax lowers the loss.
        assert!(g(&scale)[0] < 0.0, "{:?}", g(&scale));
    }
}
