//! Backbones: a stack of 3×3 convolutions with ReLU, 2×2 max-pools and
//! optional instance normalizations.
//!
//! VGG-16 and the small CPU backbone are the same struct with different
//! layer lists (see [`crate::config::Backbone`]). Weight names follow
//! torchvision's `nn.Sequential` numbering (`features.N.weight`, N counting
//! convolution, ReLU and pool layers alike), so torchvision checkpoints load
//! as published.

use crate::config::{ConvInit, Layer};
use crate::conv_block::conv_block;
use crate::weights::{init, NamedTensors, WeightError};
use burn::module::{Module, Param};
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::nn::{InstanceNorm, InstanceNormConfig, PaddingConfig2d};
use burn::tensor::{Device, Tensor};

#[derive(Module, Debug)]
pub struct ConvStack {
    convs: Vec<Conv2d>,
    /// The instance normalizations, in order.
    norms: Vec<InstanceNorm>,
    /// For each convolution, whether a pool follows it.
    #[module(skip)]
    pool_after: Vec<bool>,
    /// For each convolution, the norm that follows it (index into `norms`).
    #[module(skip)]
    norm_after: Vec<Option<usize>>,
    /// torchvision index of each convolution.
    #[module(skip)]
    index: Vec<usize>,
    /// torchvision-style index of each norm (as `vgg16_bn` numbers its
    /// batch norms among the convolutions, ReLUs and pools).
    #[module(skip)]
    norm_index: Vec<usize>,
}

impl ConvStack {
    /// A fresh stack, its weights drawn as `conv_init` says.
    pub fn new(
        layers: &[Layer],
        conv_init: ConvInit,
        device: &Device,
        rng: &mut impl rand::Rng,
    ) -> Self {
        let (mut convs, mut pool_after, mut index) = (Vec::new(), Vec::new(), Vec::new());
        let (mut norms, mut norm_after, mut norm_index) = (Vec::new(), Vec::new(), Vec::new());
        let (mut ch, mut n) = (3usize, 0usize);
        for l in layers {
            match *l {
                Layer::Conv(out) => {
                    let mut conv = Conv2dConfig::new([ch, out], [3, 3])
                        .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
                        .init(device);
                    let fan_in = (ch * 9) as f32;
                    let (weight, bias) = match conv_init {
                        ConvInit::Torch => {
                            let bound = 1.0 / fan_in.sqrt();
                            (
                                init::uniform([out, ch, 3, 3], bound, rng, device),
                                init::uniform([out], bound, rng, device),
                            )
                        }
                        ConvInit::He => (
                            init::normal([out, ch, 3, 3], (2.0 / fan_in).sqrt(), rng, device),
                            Tensor::zeros([out], device),
                        ),
                    };
                    conv.weight = Param::from_tensor(weight);
                    conv.bias = Some(Param::from_tensor(bias));
                    convs.push(conv);
                    pool_after.push(false);
                    norm_after.push(None);
                    index.push(n);
                    ch = out;
                    n += 2; // conv, ReLU
                }
                Layer::Pool => {
                    if let Some(last) = pool_after.last_mut() {
                        *last = true;
                    }
                    n += 1;
                }
                Layer::Norm => {
                    // `NetConfig::validate` puts a convolution before each norm.
                    if let Some(last) = norm_after.last_mut() {
                        *last = Some(norms.len());
                        norms.push(InstanceNormConfig::new(ch).init(device));
                        norm_index.push(n);
                    }
                    n += 1;
                }
            }
        }
        Self {
            convs,
            norms,
            pool_after,
            norm_after,
            index,
            norm_index,
        }
    }

    /// [B, 3, H, W] → [B, C, H/r, W/r].
    ///
    /// Each convolution with its pool and ReLU runs as one fused block
    /// ([`conv_block`]); its values equal burn's conv2d → max_pool2d →
    /// relu to rounding (`tests/conv_block.rs`). A norm, where the layers
    /// have one, follows its block.
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.blocks()
            .zip(&self.norm_after)
            .fold(x, |x, ((weight, bias, pool), norm)| {
                let x = conv_block(x, weight, bias, pool);
                match norm {
                    Some(j) => self.norms[*j].forward(x),
                    None => x,
                }
            })
    }

    /// Each convolution's weight and bias (zeros when it has none) with
    /// whether a pool follows it: the blocks [`Self::forward`] runs
    /// (between them, the norms of a stack that has any).
    pub fn blocks(&self) -> impl Iterator<Item = (Tensor<4>, Tensor<1>, bool)> + '_ {
        self.convs
            .iter()
            .zip(&self.pool_after)
            .map(|(conv, &pool)| {
                let weight = conv.weight.val();
                let bias = match &conv.bias {
                    Some(b) => b.val(),
                    None => Tensor::zeros([weight.dims()[0]], &weight.device()),
                };
                (weight, bias, pool)
            })
    }

    /// Weights as `features.N.weight` / `features.N.bias`.
    pub fn export(&self, prefix: &str, out: &mut NamedTensors) {
        for (conv, &i) in self.convs.iter().zip(&self.index) {
            out.push4(format!("{prefix}features.{i}.weight"), conv.weight.val());
            if let Some(b) = &conv.bias {
                out.push1(format!("{prefix}features.{i}.bias"), b.val());
            }
        }
        for (norm, &i) in self.norms.iter().zip(&self.norm_index) {
            let (gamma, beta) = norm_params(norm);
            out.push1(format!("{prefix}features.{i}.weight"), gamma.val());
            out.push1(format!("{prefix}features.{i}.bias"), beta.val());
        }
    }

    /// Loads every convolution from torchvision-named tensors.
    pub fn load(
        &mut self,
        prefix: &str,
        from: &NamedTensors,
        device: &Device,
    ) -> Result<(), WeightError> {
        for (conv, &i) in self.convs.iter_mut().zip(&self.index) {
            let shape = conv.weight.val().dims();
            conv.weight = Param::from_tensor(from.get4(
                &format!("{prefix}features.{i}.weight"),
                shape,
                device,
            )?);
            if let Some(b) = &conv.bias {
                let shape = b.val().dims();
                conv.bias = Some(Param::from_tensor(from.get1(
                    &format!("{prefix}features.{i}.bias"),
                    shape,
                    device,
                )?));
            }
        }
        for (norm, &i) in self.norms.iter_mut().zip(&self.norm_index) {
            let shape = norm_params(norm).0.val().dims();
            let gamma = from.get1(&format!("{prefix}features.{i}.weight"), shape, device)?;
            let beta = from.get1(&format!("{prefix}features.{i}.bias"), shape, device)?;
            norm.gamma = Some(Param::from_tensor(gamma));
            norm.beta = Some(Param::from_tensor(beta));
        }
        Ok(())
    }
}

/// A norm's scale and shift; [`ConvStack::new`] makes every norm affine.
fn norm_params(norm: &InstanceNorm) -> (&Param<Tensor<1>>, &Param<Tensor<1>>) {
    match (&norm.gamma, &norm.beta) {
        (Some(g), Some(b)) => (g, b),
        _ => unreachable!("ConvStack makes every norm with a scale and shift"),
    }
}
