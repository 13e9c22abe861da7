//! Instance normalization in the backbone (`Layer::Norm`): what it
//! removes, that it travels in the model file, and where it may stand.

use burn::tensor::{Device, Tensor};
mod common;
use common::noise;
use rewag_net::backbone::ConvStack;
use rewag_net::weights::NamedTensors;
use rewag_net::{Backbone, ConvInit, Layer, Model, NetConfig};

fn values(t: Tensor<4>) -> Vec<f32> {
    t.into_data().try_into_vec::<f32>().unwrap()
}

/// With He initialization the biases start at zero, so a block is
/// positively homogeneous: three times the light, three times the
/// response. A norm after it takes the factor out, as a change of light
/// that scales a filter's response should be.
#[test]
fn a_norm_removes_a_change_in_the_scale_of_the_light() {
    let device = Device::flex();
    let rng = || <rand_pcg::Pcg64Mcg as rand::SeedableRng>::seed_from_u64(7);
    let normed = ConvStack::new(
        &[Layer::Conv(8), Layer::Pool, Layer::Norm, Layer::Conv(8)],
        ConvInit::He,
        &device,
        &mut rng(),
    );
    let plain = ConvStack::new(
        &[Layer::Conv(8), Layer::Pool, Layer::Conv(8)],
        ConvInit::He,
        &device,
        &mut rng(),
    );
    let x = noise([2, 3, 16, 16], 11, &device);
    let (a, b) = (
        values(normed.forward(x.clone())),
        values(normed.forward(x.clone() * 3.0)),
    );
    let worst = a
        .iter()
        .zip(&b)
        .map(|(p, q)| (p - q).abs())
        .fold(0.0, f32::max);
    let scale = a.iter().map(|v| v.abs()).fold(0.0, f32::max);
    assert!(
        scale > 0.1 && worst < 1e-4 * scale,
        "{worst} against {scale}"
    );
    // Without the norm the response scales with the light.
    let (a, b) = (
        values(plain.forward(x.clone())),
        values(plain.forward(x * 3.0)),
    );
    let ratio: f32 = b.iter().sum::<f32>() / a.iter().sum::<f32>();
    assert!((ratio - 3.0).abs() < 1e-3, "{ratio}");
}

#[test]
fn norms_travel_in_the_model_file_and_count_as_parameters() {
    use Layer::*;
    let device = Device::flex();
    let mut config = NetConfig::tiny();
    config.backbone = Backbone::Small {
        layers: vec![Conv(4), Pool, Norm, Conv(8), Norm, Pool],
    };
    // A norm before a pool is refused: the pool runs with its convolution.
    let e = config.validate().unwrap_err();
    assert!(e.contains("before a pool"), "{e}");
    config.backbone = Backbone::Small {
        layers: vec![Conv(4), Pool, Norm, Conv(8), Pool, Norm],
    };
    config.validate().unwrap();
    let model = Model::new(config.clone(), &device, 3).unwrap();
    let tensors = model.tensors();
    let held: usize = tensors.tensors.values().map(|(_, v)| v.len()).sum();
    assert_eq!(config.parameters(), held as f64);
    // conv 0, ReLU 1, pool 2, norm 3, conv 4, ReLU 5, pool 6, norm 7.
    for name in ["sat.features.3.weight", "ground.features.7.bias"] {
        assert!(tensors.tensors.contains_key(name), "{name} missing");
    }
    // Trained scales and shifts come back from the file.
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("normed.safetensors");
    model.save(&path).unwrap();
    let mut t = NamedTensors::read(&path).unwrap();
    for (name, (_, v)) in t.tensors.iter_mut() {
        if name.ends_with("features.3.weight") || name.ends_with("features.7.bias") {
            v.iter_mut()
                .enumerate()
                .for_each(|(i, x)| *x = 0.5 + i as f32);
        }
    }
    t.metadata.remove("rewag.hash");
    t.write(&path).unwrap();
    let back = Model::load(&path, None, &device).unwrap();
    let x = noise([1, 3, 32, 32], 5, &device);
    let (fresh, loaded) = (
        model.satellite(x.clone()).into_data(),
        back.satellite(x).into_data(),
    );
    assert_ne!(fresh, loaded, "the edited norms did not load");
    back.save(&path).unwrap();
    let again = Model::load(&path, Some(&config), &device).unwrap();
    assert_eq!(again.hash(), back.hash());
}

#[test]
fn a_norm_stands_after_a_convolution() {
    let mut config = NetConfig::tiny();
    for layers in [
        vec![
            Layer::Norm,
            Layer::Conv(4),
            Layer::Pool,
            Layer::Conv(8),
            Layer::Pool,
        ],
        vec![
            Layer::Pool,
            Layer::Norm,
            Layer::Conv(4),
            Layer::Pool,
            Layer::Conv(8),
        ],
        vec![
            Layer::Conv(4),
            Layer::Pool,
            Layer::Norm,
            Layer::Norm,
            Layer::Conv(8),
            Layer::Pool,
        ],
    ] {
        config.backbone = Backbone::Small { layers };
        let e = config.validate().unwrap_err();
        assert!(e.contains("a norm follows a convolution"), "{e}");
    }
}
