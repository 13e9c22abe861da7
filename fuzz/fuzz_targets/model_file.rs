//! The model-file opener: any bytes at the model path give a model or an
//! error, never a panic or an unbounded allocation.
#![no_main]
use burn::tensor::Device;
use libfuzzer_sys::fuzz_target;
use rewag_net::Model;

fuzz_target!(|data: &[u8]| {
    let dir = tempfile::tempdir().expect("a temporary folder");
    let path = dir.path().join("model.safetensors");
    std::fs::write(&path, data).expect("writing the input");
    if let Ok(model) = Model::load(&path, None, &Device::flex()) {
        assert!(model.config.validate().is_ok());
    }
});
