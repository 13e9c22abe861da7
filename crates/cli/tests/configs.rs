//! The recipes under `configs/` parse (unknown fields are refused) and
//! pass training's checks, and
//! each shipped one's model file is in `models/` with the architecture the
//! recipe names and the tiles it was trained on — a model retrained from a
//! changed recipe, or a recipe edited without retraining, fails here.

use burn::tensor::Device;
use rewag_net::Model;
use rewag_train::config::TrainConfig;
use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

fn recipes(dir: &Path) -> Vec<(PathBuf, TrainConfig)> {
    let mut out: Vec<_> = std::fs::read_dir(dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|x| x == "toml"))
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap();
            let cfg: TrainConfig =
                toml::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
            // The checks `rewag train` makes before any work.
            if let Err(e) = cfg.check() {
                panic!("{}: {e}", p.display());
            }
            (p, cfg)
        })
        .collect();
    out.sort_by(|a, b| a.0.cmp(&b.0));
    out
}

#[test]
fn every_recipe_parses_and_every_shipped_model_matches_its_recipe() {
    let (quick, shipped): (Vec<_>, Vec<_>) = recipes(&root().join("configs"))
        .into_iter()
        .partition(|(p, _)| p.ends_with("quick.toml"));
    assert!(shipped.len() >= 5, "{} shipped recipes", shipped.len());
    // The quick recipe is for trying training: it must not overwrite a
    // shipped model.
    assert_eq!(quick.len(), 1, "configs/quick.toml is missing");
    assert!(!quick[0].1.out.starts_with("models"));
    for (path, cfg) in &shipped {
        assert!(
            cfg.out.starts_with("models"),
            "{}: a shipped recipe writes under models/, not {}",
            path.display(),
            cfg.out.display()
        );
        let file = root().join(&cfg.out);
        let model = Model::load(&file, Some(&cfg.net), &Device::flex())
            .unwrap_or_else(|e| panic!("{} (from {}): {e}", file.display(), path.display()));
        // A recipe with `tile_stride` records its tiles in the model (the
        // older recipes predate the record, and their files hold none).
        if cfg.pairs.tile_stride.is_some() {
            assert_eq!(
                model.tiling,
                Some(cfg.pairs.tiling().unwrap()),
                "{}: the model's tiles are not the recipe's",
                path.display()
            );
        }
    }
    let experiments = recipes(&root().join("configs/experiments"));
    assert!(!experiments.is_empty());
    for (path, cfg) in &experiments {
        assert!(
            !cfg.out.starts_with("models"),
            "{}: an experiment must not overwrite a shipped model",
            path.display()
        );
    }
}
