//! Model files: round trip, and refusal of a mismatch or a damaged file.

use burn::tensor::Device;
mod common;
use common::noise;
use rewag_geo::Tiling;
use rewag_net::{Model, ModelError, NetConfig, PoseEncoding};

fn small() -> NetConfig {
    let mut c = NetConfig::small();
    c.sat_size = [32, 32];
    c.ground_size = [32, 16];
    c
}

#[test]
fn save_load_round_trip_and_refusals() {
    let device = Device::flex();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.safetensors");
    let model = Model::new(small(), &device, 4).unwrap();
    model.save(&path).unwrap();
    let back = Model::load(&path, Some(&small()), &device).unwrap();
    assert_eq!(back.hash(), model.hash());
    let x = noise([2, 3, 32, 32], 262, &device);
    let (a, b) = (
        model.satellite(x.clone()).into_data(),
        back.satellite(x).into_data(),
    );
    assert_eq!(a.as_slice::<f32>().unwrap(), b.as_slice::<f32>().unwrap());

    // The same weights always give the same bytes (reloaded and resaved).
    let again = dir.path().join("again.safetensors");
    back.save(&again).unwrap();
    assert!(std::fs::read(&path).unwrap() == std::fs::read(&again).unwrap());
    // …and the file is standard safetensors: the reference reader agrees.
    let bytes = std::fs::read(&path).unwrap();
    let st = safetensors::SafeTensors::deserialize(&bytes).unwrap();
    assert_eq!(st.len(), model.tensors().tensors.len());

    // Another model has another hash.
    assert_ne!(
        Model::new(small(), &device, 5).unwrap().hash(),
        model.hash()
    );

    // Asked for another architecture: refused, naming both.
    let mut other = small();
    other.pose = PoseEncoding::None;
    match Model::load(&path, Some(&other), &device) {
        Err(ModelError::Mismatch { file, asked, .. }) => {
            assert!(file.contains("full") && asked.contains("none"))
        }
        r => panic!("expected a mismatch, got {r:?}"),
    }

    // A damaged byte in the weights: refused by the hash.
    let mut bytes = std::fs::read(&path).unwrap();
    let n = bytes.len();
    bytes[n - 10] ^= 0x40;
    let bad = dir.path().join("bad.safetensors");
    std::fs::write(&bad, &bytes).unwrap();
    assert!(matches!(
        Model::load(&bad, None, &device),
        Err(ModelError::Hash { .. })
    ));

    // Not a safetensors file at all: a clear error naming the file.
    let junk = dir.path().join("junk.safetensors");
    std::fs::write(&junk, b"hello").unwrap();
    let err = Model::load(&junk, None, &device).unwrap_err().to_string();
    assert!(err.contains("junk.safetensors"), "{err}");
}

#[test]
fn a_measured_similarity_sigma_travels_with_the_model_outside_its_hash() {
    let device = Device::flex();
    let dir = tempfile::tempdir().unwrap();
    let (plain, calibrated) = (dir.path().join("a"), dir.path().join("b"));
    let mut model = Model::new(small(), &device, 4).unwrap();
    model.save(&plain).unwrap();
    assert_eq!(
        Model::load(&plain, None, &device).unwrap().similarity_sigma,
        None
    );

    model.similarity_sigma = Some(0.306);
    model.save(&calibrated).unwrap();
    let back = Model::load(&calibrated, None, &device).unwrap();
    assert_eq!(back.similarity_sigma, Some(0.306));
    // The same weights, the same hash: databases built before stay valid.
    assert_eq!(
        back.hash(),
        Model::load(&plain, None, &device).unwrap().hash()
    );

    // A σ that is no positive number is refused, naming the file and key.
    for value in ["-0.1", "0", "NaN", "inf", "wide"] {
        let mut t = rewag_net::weights::NamedTensors::read(&calibrated).unwrap();
        t.metadata
            .insert("rewag.similarity_sigma".into(), value.into());
        let bad = dir.path().join("bad.safetensors");
        t.write(&bad).unwrap();
        let err = Model::load(&bad, None, &device).unwrap_err().to_string();
        assert!(
            err.contains("bad.safetensors") && err.contains("rewag.similarity_sigma"),
            "{value}: {err}"
        );
    }
}

#[test]
fn the_tiling_travels_with_the_model_and_a_half_or_bad_one_is_refused() {
    let device = Device::flex();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("wide.safetensors");
    let mut model = Model::new(small(), &device, 4).unwrap();
    let unrecorded = model.hash();
    assert_eq!(model.tiling_or_paper(), Tiling::PAPER);
    let wide = Tiling::new(120.0, 60.0).unwrap();
    model.tiling = Some(wide);
    model.save(&path).unwrap();
    let back = Model::load(&path, None, &device).unwrap();
    assert_eq!(back.tiling, Some(wide));
    assert_eq!(back.hash(), unrecorded, "the tiling is outside the hash");

    let cases: [(&[(&str, &str)], &str); 4] = [
        (&[("rewag.tile_stride", "")], "both or neither"),
        (&[("rewag.tile_side", "wide")], "invalid float"),
        (&[("rewag.tile_stride", "150")], "exceeds"),
        (
            &[("rewag.tile_side", "-60"), ("rewag.tile_stride", "-60")],
            "positive",
        ),
    ];
    for (edits, says) in cases {
        let mut t = rewag_net::weights::NamedTensors::read(&path).unwrap();
        for (key, value) in edits {
            if value.is_empty() {
                t.metadata.remove(*key);
            } else {
                t.metadata.insert(key.to_string(), value.to_string());
            }
        }
        let bad = dir.path().join("bad.safetensors");
        t.write(&bad).unwrap();
        let err = Model::load(&bad, None, &device).unwrap_err().to_string();
        assert!(
            err.contains("bad.safetensors")
                && err.contains("rewag.tile_side")
                && err.contains(says),
            "{edits:?}: {err}"
        );
    }
}

/// The parameter count a config states is the one the model holds, and a
/// file whose config asks for an unbounded model is refused before
/// anything is allocated (a damaged or hostile file must not exhaust
/// memory).
#[test]
fn configs_beyond_the_bounds_are_refused_before_allocation() {
    let device = Device::flex();
    for config in [small(), NetConfig::tiny()] {
        let model = Model::new(config.clone(), &device, 1).unwrap();
        let held: usize = model.tensors().tensors.values().map(|(_, v)| v.len()).sum();
        assert_eq!(config.parameters(), held as f64, "{config:?}");
    }
    let mut huge = small();
    huge.sat_size = [8192, 8192];
    let e = huge.validate().unwrap_err();
    assert!(e.contains("parameters"), "{e}");
    let mut wide = small();
    wide.backbone = rewag_net::Backbone::Small {
        layers: vec![rewag_net::Layer::Conv(100_000), rewag_net::Layer::Pool],
    };
    assert!(wide.validate().unwrap_err().contains("4,096"));
    let mut deep = small();
    deep.backbone = rewag_net::Backbone::Small {
        layers: vec![rewag_net::Layer::Pool; 70],
    };
    assert!(deep.validate().is_err());
    // In a file: the shipped header with the config edited to 8192² tiles
    // (no hash, so only the bounds stand in the way).
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("m.safetensors");
    let mut t = Model::new(small(), &device, 2).unwrap().tensors();
    t.metadata
        .insert("rewag.config".into(), serde_json::to_string(&huge).unwrap());
    t.metadata.remove("rewag.hash");
    t.write(&path).unwrap();
    let e = Model::load(&path, None, &device).err().unwrap().to_string();
    assert!(e.contains("parameters"), "{e}");
}
