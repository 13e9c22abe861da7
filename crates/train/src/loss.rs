//! The losses of `DESIGN.md` §5, in similarity form (S = cosine).

use burn::tensor::activation::softplus;
use burn::tensor::Tensor;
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
}
