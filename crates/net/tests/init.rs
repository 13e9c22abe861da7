//! Initialization: He draws keep the signal's scale through the small
//! backbone's ReLU layers; PyTorch's default draws shrink it.

use burn::tensor::{Device, Tensor, TensorData};
use rand::SeedableRng;
use rand_distr::{Distribution, StandardNormal};
use rewag_net::backbone::ConvStack;
use rewag_net::{Backbone, ConvInit};

fn rms(t: Tensor<4>) -> f32 {
    let v = t.into_data().convert::<f32>().try_to_vec::<f32>().unwrap();
    (v.iter().map(|x| x * x).sum::<f32>() / v.len() as f32).sqrt()
}

fn output_rms(conv_init: ConvInit) -> f32 {
    let device = Device::flex();
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(3);
    let stack = ConvStack::new(&Backbone::small().layers(), conv_init, &device, &mut rng);
    let input: Vec<f32> = (0..4 * 3 * 64 * 64)
        .map(|_| StandardNormal.sample(&mut rng))
        .collect();
    let x = Tensor::from_data(TensorData::new(input, [4, 3, 64, 64]), &device);
    rms(stack.forward(x))
}

#[test]
fn he_draws_keep_the_signal_where_torch_draws_shrink_it() {
    let (he, torch) = (output_rms(ConvInit::He), output_rms(ConvInit::Torch));
    // Five conv + ReLU layers on unit-variance input: He keeps the RMS of
    // order one (each max-pool raises it; 4.6 here), PyTorch's ±1/√fan_in
    // divides it by about √6 per layer (0.05 here).
    assert!((0.3..20.0).contains(&he), "He output RMS {he}");
    assert!(
        torch < he / 10.0,
        "Torch output RMS {torch} against He {he}"
    );
}
