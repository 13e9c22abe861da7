//! VGG-16 against PyTorch/torchvision on the shared fixture
//! (`../shared/fixtures/vgg16`, see its README): seeded torchvision-layout
//! weights, a real aerial image as input, the output after pool5.
//! Tolerance: max |ours − theirs| / max |theirs| ≤ 1e-4.

use burn::tensor::{Device, Tensor, TensorData};
use rewag_net::backbone::ConvStack;
use rewag_net::weights::NamedTensors;
use rewag_net::{Backbone, ConvInit};
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/fixtures/vgg16");
    let path = dir.join(name);
    assert!(
        path.exists(),
        "missing shared fixture {} (the shared/ folder must sit beside the workspace)",
        path.display()
    );
    path
}

fn tensor4(t: &NamedTensors, name: &str, device: &Device) -> (Tensor<4>, Vec<f32>) {
    let (shape, data) = t
        .tensors
        .get(name)
        .unwrap_or_else(|| panic!("{name} in fixture"));
    let s: [usize; 4] = shape.clone().try_into().unwrap();
    (
        Tensor::from_data(TensorData::new(data.clone(), s), device),
        data.clone(),
    )
}

#[test]
fn vgg16_matches_torchvision() {
    let device = Device::flex();
    let weights = NamedTensors::read(&fixture("vgg16_features_seed515.safetensors")).unwrap();
    assert_eq!(weights.tensors.len(), 26);
    let io = NamedTensors::read(&fixture("vgg16_io.safetensors")).unwrap();
    let mut rng = <rand_pcg::Pcg64Mcg as rand::SeedableRng>::seed_from_u64(0);
    let mut vgg = ConvStack::new(
        &Backbone::Vgg16.layers(),
        ConvInit::Torch,
        &device,
        &mut rng,
    );
    vgg.load("", &weights, &device).unwrap();
    for (x, y) in [("x_sat", "y_sat"), ("x_ground", "y_ground")] {
        let (input, _) = tensor4(&io, x, &device);
        let (_, want) = tensor4(&io, y, &device);
        let got = vgg.forward(input);
        assert_eq!(got.dims().to_vec(), io.tensors[y].0);
        let got = got
            .into_data()
            .convert::<f32>()
            .as_slice::<f32>()
            .unwrap()
            .to_vec();
        let max_ref = want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let max_err = got
            .iter()
            .zip(&want)
            .fold(0.0f32, |m, (a, b)| m.max((a - b).abs()));
        let rel = max_err / max_ref;
        eprintln!("{y}: max |Δ| = {max_err:e}, max |y| = {max_ref:e}, relative {rel:e}");
        assert!(rel <= 1e-4, "{y}: relative error {rel:e}");
    }
}
