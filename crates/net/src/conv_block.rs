//! [`conv_block`]: the backbone's convolution + bias + optional 2×2
//! max-pool + ReLU as one burn operation, with its own backward pass
//! (the kernels are [`crate::conv_kernel`]'s). Registered for burn-flex,
//! plain and under autodiff, through burn's backend-extension mechanism.

use crate::conv_kernel::{self, BlockShape};
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::autodiff::Autodiff;
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{backend_extension, Backend, Dispatch, Flex, TensorMetadata};
use burn::tensor::{DType, Tensor, TensorData};
use std::borrow::Cow;
use std::sync::Arc;

/// `relu(pool?(conv3×3(x, weight, padding 1) + bias))`, in one pass.
///
/// x: `[n, c_in, h, w]`, weight: `[c_out, c_in, 3, 3]`, bias: `[c_out]`;
/// the output is `[n, c_out, h/2, w/2]` under a pool (odd edges dropped,
/// as burn's `max_pool2d` does), else `[n, c_out, h, w]`. ReLU after the
/// pool equals ReLU before it, values and gradients alike.
pub fn conv_block(x: Tensor<4>, weight: Tensor<4>, bias: Tensor<1>, pool: bool) -> Tensor<4> {
    Tensor::from_dispatch(<Dispatch as ConvBlockOps>::conv_block(
        x.into_dispatch(),
        weight.into_dispatch(),
        bias.into_dispatch(),
        pool,
    ))
}

#[backend_extension(Flex, Autodiff)]
pub trait ConvBlockOps: Backend {
    fn conv_block(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        pool: bool,
    ) -> FloatTensor<Self>;
}

impl ConvBlockOps for Flex {
    fn conv_block(x: FlexTensor, weight: FlexTensor, bias: FlexTensor, pool: bool) -> FlexTensor {
        let s = block_shape(&x, &weight, &bias, pool);
        let (out, _) = conv_kernel::forward(&values(&x), &values(&weight), &values(&bias), &s);
        tensor(out, &out_dims(&s))
    }
}

impl<C: CheckpointStrategy> ConvBlockOps for Autodiff<Flex, C> {
    fn conv_block(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        pool: bool,
    ) -> FloatTensor<Self> {
        let (x, node_x) = x.into_parts();
        let (weight, node_weight) = weight.into_parts();
        let (bias, node_bias) = bias.into_parts();
        match ConvBlockBackward
            .prepare::<C>([node_x, node_weight, node_bias])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let s = block_shape(&x, &weight, &bias, pool);
                let (out, argmax) =
                    conv_kernel::forward(&values(&x), &values(&weight), &values(&bias), &s);
                let out = tensor(out, &out_dims(&s));
                let saved = Saved {
                    x,
                    weight,
                    out: out.clone(),
                    argmax: Arc::new(argmax),
                    shape: s,
                };
                prep.finish(saved, out)
            }
            OpsKind::UnTracked(prep) => {
                prep.finish(<Flex as ConvBlockOps>::conv_block(x, weight, bias, pool))
            }
        }
    }
}

#[derive(Debug)]
struct ConvBlockBackward;

/// What the backward pass needs from the forward: its input, weights,
/// output (whose sign is the ReLU's mask) and pool choices.
#[derive(Clone, Debug)]
struct Saved {
    x: FlexTensor,
    weight: FlexTensor,
    out: FlexTensor,
    argmax: Arc<Vec<u8>>,
    shape: BlockShape,
}

impl Backward<Flex, 3> for ConvBlockBackward {
    type State = Saved;

    fn backward(self, ops: Ops<Saved, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
        let [node_x, node_weight, node_bias] = ops.parents;
        let grad_out = grads.consume::<Flex>(&ops.node);
        let saved = ops.state;
        let s = saved.shape;
        let g = conv_kernel::backward(
            &values(&saved.x),
            &values(&saved.weight),
            &values(&saved.out),
            &saved.argmax,
            &values(&grad_out),
            &s,
            node_x.is_some(),
        );
        if let (Some(node), Some(dx)) = (node_x, g.x) {
            grads.register::<Flex>(
                node.id,
                tensor(dx, &[s.n, s.in_channels, s.height, s.width]),
            );
        }
        if let Some(node) = node_weight {
            grads.register::<Flex>(
                node.id,
                tensor(g.weight, &[s.out_channels, s.in_channels, 3, 3]),
            );
        }
        if let Some(node) = node_bias {
            grads.register::<Flex>(node.id, tensor(g.bias, &[s.out_channels]));
        }
    }
}

fn block_shape(x: &FlexTensor, weight: &FlexTensor, bias: &FlexTensor, pool: bool) -> BlockShape {
    let (xs, ws, bs) = (x.shape(), weight.shape(), bias.shape());
    assert!(
        xs.num_dims() == 4 && ws.num_dims() == 4 && bs.num_dims() == 1,
        "conv_block takes x [n, c, h, w], weight [c_out, c_in, 3, 3], bias [c_out]; got {xs:?}, {ws:?}, {bs:?}"
    );
    assert!(
        ws[1] == xs[1] && ws[2] == 3 && ws[3] == 3 && bs[0] == ws[0],
        "conv_block shapes disagree: x {xs:?}, weight {ws:?}, bias {bs:?}"
    );
    BlockShape {
        n: xs[0],
        in_channels: xs[1],
        height: xs[2],
        width: xs[3],
        out_channels: ws[0],
        pool,
    }
}

fn out_dims(s: &BlockShape) -> [usize; 4] {
    let (h, w) = s.out_hw();
    [s.n, s.out_channels, h, w]
}

/// The tensor's values in row-major order, borrowed when it is stored so.
fn values(t: &FlexTensor) -> Cow<'_, [f32]> {
    assert_eq!(t.dtype(), DType::F32, "conv_block runs in f32");
    match t.layout().contiguous_offsets() {
        Some((start, end)) => Cow::Borrowed(&t.storage::<f32>()[start..end]),
        None => Cow::Owned(
            t.clone()
                .into_data()
                .try_into_vec::<f32>()
                .expect("an f32 tensor's data is f32"),
        ),
    }
}

fn tensor(values: Vec<f32>, dims: &[usize]) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, dims.to_vec()))
}
