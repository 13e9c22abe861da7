//! The fused backbone block against burn's own operations: the same
//! values forward and the same gradients backward, on odd and even
//! shapes, pooled or not, with and without autodiff.

use burn::tensor::module::{conv2d, max_pool2d};
use burn::tensor::ops::{ConvOptions, MaxPoolOptions};
use burn::tensor::{activation::relu, Device, Tensor, TensorData};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rewag_net::conv_block::conv_block;

fn random(dims: [usize; 4], rng: &mut impl rand::Rng) -> Vec<f32> {
    (0..dims.iter().product())
        .map(|_| StandardNormal.sample(&mut *rng))
        .collect()
}

/// burn's conv2d (padding 1), bias, max-pool 2×2, ReLU.
fn reference(x: Tensor<4>, weight: Tensor<4>, bias: Tensor<1>, pool: bool) -> Tensor<4> {
    let y = conv2d(
        x,
        weight,
        Some(bias),
        ConvOptions::new([1, 1], [1, 1], [1, 1], 1),
    );
    let y = if pool {
        max_pool2d(y, MaxPoolOptions::new([2, 2]))
    } else {
        y
    };
    relu(y)
}

fn vec(t: Tensor<4>) -> Vec<f32> {
    t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap()
}

fn assert_close(what: &str, got: &[f32], want: &[f32]) {
    assert_eq!(got.len(), want.len(), "{what}: length");
    let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1.0);
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert!(
            (g - w).abs() <= 1e-4 * scale,
            "{what}[{i}]: {g} against burn's {w}"
        );
    }
}

fn grad_vec(t: Option<Tensor<4>>) -> Vec<f32> {
    vec(t.expect("a gradient"))
}

#[test]
fn forward_and_gradients_match_burns_conv_pool_relu() {
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(11);
    // (n, c_in, c_out, h, w, pool): the training shapes' kinds, odd edges,
    // one image (the strip-parallel forward), many (the split backward).
    let cases = [
        (3, 3, 16, 12, 10, true),
        (2, 5, 4, 7, 9, true),
        (1, 4, 6, 5, 6, false),
        (11, 8, 8, 8, 8, false),
        (9, 16, 32, 16, 16, true),
    ];
    let device = Device::flex().autodiff();
    for (n, cin, cout, h, w, pool) in cases {
        let label = format!("{n}×{cin}×{h}×{w} → {cout}, pool {pool}");
        let x = random([n, cin, h, w], &mut rng);
        let weight: Vec<f32> = random([cout, cin, 3, 3], &mut rng);
        let bias: Vec<f32> = random([cout, 1, 1, 1], &mut rng);
        // A loss that weighs each output differently.
        let probe_dims = reference(
            Tensor::zeros([n, cin, h, w], &device),
            Tensor::zeros([cout, cin, 3, 3], &device),
            Tensor::zeros([cout], &device),
            pool,
        )
        .dims();
        let probe = random(probe_dims, &mut rng);

        let run = |f: &dyn Fn(Tensor<4>, Tensor<4>, Tensor<1>) -> Tensor<4>| {
            let xt = Tensor::<4>::from_data(TensorData::new(x.clone(), [n, cin, h, w]), &device)
                .require_grad();
            let wt =
                Tensor::<4>::from_data(TensorData::new(weight.clone(), [cout, cin, 3, 3]), &device)
                    .require_grad();
            let bt = Tensor::<1>::from_data(TensorData::new(bias.clone(), [cout]), &device)
                .require_grad();
            let out = f(xt.clone(), wt.clone(), bt.clone());
            let p = Tensor::<4>::from_data(TensorData::new(probe.clone(), probe_dims), &device);
            let grads = (out.clone() * p).sum().backward();
            let db = bt.grad(&grads).expect("bias gradient");
            (
                vec(out),
                grad_vec(xt.grad(&grads)),
                grad_vec(wt.grad(&grads)),
                db.into_data().convert::<f32>().try_to_vec::<f32>().unwrap(),
            )
        };
        let (out, dx, dw, db) = run(&|x, w, b| conv_block(x, w, b, pool));
        let (out_ref, dx_ref, dw_ref, db_ref) = run(&|x, w, b| reference(x, w, b, pool));
        assert_close(&format!("{label} output"), &out, &out_ref);
        assert_close(&format!("{label} d/dx"), &dx, &dx_ref);
        assert_close(&format!("{label} d/dweight"), &dw, &dw_ref);
        assert_close(&format!("{label} d/dbias"), &db, &db_ref);

        // Without autodiff (database building): the same output.
        let plain = Device::flex();
        let out_plain = conv_block(
            Tensor::from_data(TensorData::new(x.clone(), [n, cin, h, w]), &plain),
            Tensor::from_data(TensorData::new(weight.clone(), [cout, cin, 3, 3]), &plain),
            Tensor::from_data(TensorData::new(bias.clone(), [cout]), &plain),
            pool,
        );
        assert_eq!(vec(out_plain), out, "{label}: plain and autodiff forward");
    }
}

#[test]
fn an_untracked_input_gets_no_gradient_but_the_weights_do() {
    let device = Device::flex().autodiff();
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
    let x = Tensor::<4>::from_data(
        TensorData::new(random([2, 3, 8, 8], &mut rng), [2, 3, 8, 8]),
        &device,
    );
    let w = Tensor::<4>::from_data(
        TensorData::new(random([4, 3, 3, 3], &mut rng), [4, 3, 3, 3]),
        &device,
    )
    .require_grad();
    let b = Tensor::<1>::zeros([4], &device).require_grad();
    let grads = conv_block(x.clone(), w.clone(), b, true).sum().backward();
    assert!(x.grad(&grads).is_none());
    let dw = grad_vec(w.grad(&grads));
    assert!(dw.iter().any(|v| *v != 0.0), "weight gradient all zero");
}
