//! Backbones: a stack of 3×3 convolutions with ReLU and 2×2 max-pools.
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
use burn::nn::PaddingConfig2d;
use burn::tensor::{Device, Tensor};

#[derive(Module, Debug)]
pub struct ConvStack {
    convs: Vec<Conv2d>,
    /// For each convolution, whether a pool follows it.
    #[module(skip)]
    pool_after: Vec<bool>,
    /// torchvision index of each convolution.
    #[module(skip)]
    index: Vec<usize>,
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
            }
        }
        Self {
            convs,
            pool_after,
            index,
        }
    }

    /// [B, 3, H, W] → [B, C, H/r, W/r].
    ///
    /// Each convolution with its pool and ReLU runs as one fused block
    /// ([`conv_block`]); its values equal burn's conv2d → max_pool2d →
    /// relu to rounding (`tests/conv_block.rs`).
    pub fn forward(&self, x: Tensor<4>) -> Tensor<4> {
        self.blocks().fold(x, |x, (weight, bias, pool)| {
            conv_block(x, weight, bias, pool)
        })
    }

    /// Each convolution's weight and bias (zeros when it has none) with
    /// whether a pool follows it: the blocks [`Self::forward`] runs.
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
        Ok(())
    }
}
