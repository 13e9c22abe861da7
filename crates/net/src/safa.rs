//! The SAFA head (Shi et al.): K spatial-aware attention maps over the
//! backbone's feature map, each pooling the features into one C-vector.
//!
//! For head k, with F ∈ R^{C×P} and m = max over channels of F:
//! a_k = W2_k (W1_k z + b1_k) + b2_k (P + d → P/2 → P, no non-linearity),
//! g_k = F a_k, g = [g_1 … g_K] / ‖·‖. The ground branch appends the
//! particle's pose u ∈ R^d to z = [m; u] (ReWAG); the satellite branch has
//! d = 0. Because the head is affine in u, g(u) = g0 + G·u before
//! normalization — see [`crate::shortcut`]. A ground head told the FOV
//! ([`crate::NetConfig::fov_input`]) takes z = [m; φ; u], φ the same for
//! every pose of a view, so it stays in g0.

use crate::weights::{init, NamedTensors, WeightError};
use burn::module::{Module, Param};
use burn::tensor::{Device, Tensor};

#[derive(Module, Debug)]
pub struct Safa {
    /// [K, P + f + d, P/2]
    pub w1: Param<Tensor<3>>,
    /// [K, P/2]
    pub b1: Param<Tensor<2>>,
    /// [K, P/2, P]
    pub w2: Param<Tensor<3>>,
    /// [K, P]
    pub b2: Param<Tensor<2>>,
    #[module(skip)]
    pub positions: usize,
    /// f: the inputs after m that are the same at every pose (the FOV's code).
    #[module(skip)]
    pub frame_dim: usize,
    #[module(skip)]
    pub pose_dim: usize,
}

impl Safa {
    /// SAFA's initialization: weights N(0, 0.005²), biases 0.1.
    pub fn new(
        heads: usize,
        positions: usize,
        frame_dim: usize,
        pose_dim: usize,
        device: &Device,
        rng: &mut impl rand::Rng,
    ) -> Self {
        let (p, h) = (positions, positions / 2);
        let zin = p + frame_dim + pose_dim;
        Self {
            w1: Param::from_tensor(init::normal([heads, zin, h], 0.005, rng, device)),
            b1: Param::from_tensor(Tensor::full([heads, h], 0.1, device)),
            w2: Param::from_tensor(init::normal([heads, h, p], 0.005, rng, device)),
            b2: Param::from_tensor(Tensor::full([heads, p], 0.1, device)),
            positions,
            frame_dim,
            pose_dim,
        }
    }

    pub fn heads(&self) -> usize {
        self.w1.val().dims()[0]
    }

    /// Attention maps a [B, K, P] from z = [m; φ; u], m [B, P], φ [B, f]
    /// (a head told the FOV), u [B, d].
    pub fn attention(
        &self,
        m: Tensor<2>,
        fov: Option<Tensor<2>>,
        pose: Option<Tensor<2>>,
    ) -> Tensor<3> {
        let [b, _] = m.dims();
        let [k, zin, half] = self.w1.val().dims();
        let mut z = vec![m];
        z.extend(fov.filter(|_| self.frame_dim > 0));
        z.extend(pose.filter(|_| self.pose_dim > 0));
        let z = Tensor::cat(z, 1);
        assert_eq!(z.dims()[1], zin, "SAFA input must be P + f + d");
        // [B, z] @ [z, K·h] for all heads at once, then per head [K, B, h] @ [K, h, P].
        let w1 = self.w1.val().swap_dims(0, 1).reshape([zin, k * half]);
        let hidden = z.matmul(w1).reshape([b, k, half]) + self.b1.val().unsqueeze_dim::<3>(0);
        let a = hidden.swap_dims(0, 1).matmul(self.w2.val()) + self.b2.val().unsqueeze_dim::<3>(1);
        a.swap_dims(0, 1)
    }

    /// Descriptors [B, K·C] from features [B, C, P], the FOV codes [B, f]
    /// of a head told them, and optional poses [B, d].
    pub fn forward(
        &self,
        features: Tensor<3>,
        fov: Option<Tensor<2>>,
        pose: Option<Tensor<2>>,
    ) -> Tensor<2> {
        let [b, c, p] = features.dims();
        let m = features.clone().max_dim(1).reshape([b, p]);
        let a = self.attention(m, fov, pose);
        // g_k = F a_k: [B, K, P] @ [B, P, C] → [B, K, C].
        let g = a
            .matmul(features.swap_dims(1, 2))
            .reshape([b, self.heads() * c]);
        l2_normalize(g)
    }

    /// Descriptors [N, K·C] of one frame's features F [C, P] at N poses [N, d]
    /// (the direct per-particle evaluation), with the frame's FOV code when
    /// the head takes one.
    pub fn forward_shared(
        &self,
        features: Tensor<2>,
        fov: Option<f32>,
        pose: Tensor<2>,
    ) -> Tensor<2> {
        l2_normalize(self.descriptors_shared(features, fov, pose))
    }

    /// [`Self::forward_shared`] before the normalization.
    pub fn descriptors_shared(
        &self,
        features: Tensor<2>,
        fov: Option<f32>,
        pose: Tensor<2>,
    ) -> Tensor<2> {
        let [c, p] = features.dims();
        let [n, _] = pose.dims();
        let m = features.clone().max_dim(0).reshape([1, p]).repeat_dim(0, n);
        let fov = fov.map(|phi| Tensor::full([n, 1], phi, &pose.device()));
        let a = self.attention(m, fov, Some(pose)); // [N, K, P]
        let k = self.heads();
        a.reshape([n * k, p])
            .matmul(features.transpose())
            .reshape([n, k * c])
    }

    pub fn export(&self, prefix: &str, out: &mut NamedTensors) {
        out.push3(format!("{prefix}w1"), self.w1.val());
        out.push2(format!("{prefix}b1"), self.b1.val());
        out.push3(format!("{prefix}w2"), self.w2.val());
        out.push2(format!("{prefix}b2"), self.b2.val());
    }

    pub fn load(
        &mut self,
        prefix: &str,
        from: &NamedTensors,
        device: &Device,
    ) -> Result<(), WeightError> {
        self.w1 =
            Param::from_tensor(from.get3(&format!("{prefix}w1"), self.w1.val().dims(), device)?);
        self.b1 =
            Param::from_tensor(from.get2(&format!("{prefix}b1"), self.b1.val().dims(), device)?);
        self.w2 =
            Param::from_tensor(from.get3(&format!("{prefix}w2"), self.w2.val().dims(), device)?);
        self.b2 =
            Param::from_tensor(from.get2(&format!("{prefix}b2"), self.b2.val().dims(), device)?);
        Ok(())
    }
}

/// Rows scaled to unit length.
pub fn l2_normalize(g: Tensor<2>) -> Tensor<2> {
    let norm = g.clone().powi_scalar(2).sum_dim(1).sqrt().clamp_min(1e-12);
    g / norm
}
