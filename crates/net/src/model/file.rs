//! The model file: every weight by name, an ensemble's members under their
//! prefixes, and the metadata (architecture, hash, σ, tiling, members) that
//! lets a file be checked before it is used (docs/network.md).

use super::{Model, ModelError};
use crate::config::NetConfig;
use crate::shortcut::MAX_MEMBERS;
use crate::weights::NamedTensors;
use burn::tensor::Device;
use rewag_geo::Tiling;
use std::path::Path;

pub(super) const CONFIG_KEY: &str = "rewag.config";
const HASH_KEY: &str = "rewag.hash";
pub(super) const SIGMA_KEY: &str = "rewag.similarity_sigma";
pub(super) const TILE_SIDE_KEY: &str = "rewag.tile_side";
pub(super) const TILE_STRIDE_KEY: &str = "rewag.tile_stride";
pub(super) const MEMBERS_KEY: &str = "rewag.members";

/// The tensor-name prefix of an ensemble's member `k` (0 is `net`'s, none).
fn member_prefix(k: usize) -> String {
    if k == 0 {
        String::new()
    } else {
        format!("member{}.", k + 1)
    }
}

impl Model {
    /// Every weight, by name (`sat.features.N.weight`, `ground.head.w1`, …).
    /// An ensemble's further members under `member2.`, `member3.`, ….
    pub fn tensors(&self) -> NamedTensors {
        let mut t = NamedTensors::default();
        for (k, net) in self.members().enumerate() {
            let p = member_prefix(k);
            net.sat_backbone.export(&format!("{p}sat."), &mut t);
            net.ground_backbone.export(&format!("{p}ground."), &mut t);
            net.sat_head.export(&format!("{p}sat.head."), &mut t);
            net.ground_head.export(&format!("{p}ground.head."), &mut t);
        }
        t
    }

    /// An ensemble of `models`, scored as their mean (`rewag ensemble`):
    /// one architecture and one tiling, the first model's; σ unmeasured
    /// (the mean's spread is not a member's).
    pub fn ensemble(models: Vec<Model>) -> Result<Self, ModelError> {
        let bad = |why: String| ModelError::Ensemble { why };
        let count: usize = models.iter().map(Model::member_count).sum();
        if !(2..=MAX_MEMBERS).contains(&count) {
            return Err(bad(format!(
                "{count} networks; an ensemble has 2 to {MAX_MEMBERS}"
            )));
        }
        let mut models = models.into_iter();
        let mut first = models.next().expect("two or more");
        for (k, m) in models.enumerate() {
            if m.config != first.config {
                return Err(bad(format!(
                    "model {} has another architecture or preprocessing than model 1:\n  1: {}\n  {}: {}",
                    k + 2,
                    serde_json::to_string(&first.config).expect("config serializes"),
                    k + 2,
                    serde_json::to_string(&m.config).expect("config serializes"),
                )));
            }
            if m.tiling_or_paper() != first.tiling_or_paper() {
                return Err(bad(format!(
                    "model {} was trained on other tiles ({:?}) than model 1 ({:?})",
                    k + 2,
                    m.tiling_or_paper(),
                    first.tiling_or_paper()
                )));
            }
            first.ensemble.push(m.net);
            first.ensemble.extend(m.ensemble);
        }
        first.similarity_sigma = None;
        Ok(first)
    }

    /// The content hash over architecture and weights.
    pub fn hash(&self) -> String {
        self.tensors()
            .content_hash(&serde_json::to_string(&self.config).expect("config serializes"))
    }

    /// The tiles its databases are made of: the recorded tiling, or the
    /// paper's for a file that records none.
    pub fn tiling_or_paper(&self) -> Tiling {
        self.tiling.unwrap_or(Tiling::PAPER)
    }

    /// Saves as safetensors with the architecture, the hash and (when
    /// known) the similarity σ and the tiling in the metadata.
    pub fn save(&self, path: &Path) -> Result<(), ModelError> {
        let mut t = self.tensors();
        let config = serde_json::to_string(&self.config).expect("config serializes");
        let hash = t.content_hash(&config);
        t.metadata.insert(CONFIG_KEY.into(), config);
        t.metadata.insert(HASH_KEY.into(), hash);
        if !self.ensemble.is_empty() {
            t.metadata
                .insert(MEMBERS_KEY.into(), self.member_count().to_string());
        }
        if let Some(sigma) = self.similarity_sigma {
            t.metadata.insert(SIGMA_KEY.into(), sigma.to_string());
        }
        if let Some(tiling) = self.tiling {
            t.metadata
                .insert(TILE_SIDE_KEY.into(), tiling.side.to_string());
            t.metadata
                .insert(TILE_STRIDE_KEY.into(), tiling.stride.to_string());
        }
        Ok(t.write(path)?)
    }

    /// Loads a model file; with `expect`, refuses one of another architecture.
    pub fn load(
        path: &Path,
        expect: Option<&NetConfig>,
        device: &Device,
    ) -> Result<Self, ModelError> {
        let p = path.display().to_string();
        let t = NamedTensors::read(path)?;
        let text = t
            .metadata
            .get(CONFIG_KEY)
            .ok_or_else(|| ModelError::NotAModel { path: p.clone() })?;
        let config: NetConfig = serde_json::from_str(text).map_err(|e| ModelError::BadConfig {
            path: p.clone(),
            why: e.to_string(),
        })?;
        if let Some(want) = expect {
            if *want != config {
                return Err(ModelError::Mismatch {
                    path: p,
                    file: text.clone(),
                    asked: serde_json::to_string(want).expect("config serializes"),
                });
            }
        }
        let found = t.content_hash(text);
        if let Some(recorded) = t.metadata.get(HASH_KEY) {
            if *recorded != found {
                return Err(ModelError::Hash {
                    path: p,
                    recorded: recorded.clone(),
                    found,
                });
            }
        }
        let similarity_sigma = match t.metadata.get(SIGMA_KEY) {
            None => None,
            Some(v) => match v.parse::<f64>() {
                Ok(sigma) if sigma.is_finite() && sigma > 0.0 => Some(sigma),
                _ => {
                    return Err(ModelError::BadSigma {
                        path: p,
                        value: v.clone(),
                    });
                }
            },
        };
        let tiling = read_tiling(&p, &t.metadata)?;
        let members = match t.metadata.get(MEMBERS_KEY) {
            None => 1,
            Some(v) => match v.parse::<usize>() {
                Ok(n) if (1..=MAX_MEMBERS).contains(&n) => n,
                _ => {
                    return Err(ModelError::BadMembers {
                        path: p,
                        value: v.clone(),
                    })
                }
            },
        };
        let mut model = Self::new(config, device, 0)?;
        model.similarity_sigma = similarity_sigma;
        model.tiling = tiling;
        model.ensemble = vec![model.net.clone(); members - 1];
        let Model { net, ensemble, .. } = &mut model;
        for (k, net) in std::iter::once(net).chain(ensemble.iter_mut()).enumerate() {
            let p = member_prefix(k);
            net.sat_backbone.load(&format!("{p}sat."), &t, device)?;
            net.ground_backbone
                .load(&format!("{p}ground."), &t, device)?;
            net.sat_head.load(&format!("{p}sat.head."), &t, device)?;
            net.ground_head
                .load(&format!("{p}ground.head."), &t, device)?;
        }
        Ok(model)
    }

    /// Loads torchvision `features.N` weights (e.g. a VGG-16 checkpoint)
    /// into both backbones.
    pub fn load_torchvision_backbone(&mut self, path: &Path) -> Result<(), ModelError> {
        let t = NamedTensors::read(path)?;
        self.net.sat_backbone.load("", &t, &self.device)?;
        self.net.ground_backbone.load("", &t, &self.device)?;
        Ok(())
    }
}

/// The tiling a file records: both keys or neither.
fn read_tiling(
    path: &str,
    metadata: &std::collections::BTreeMap<String, String>,
) -> Result<Option<Tiling>, ModelError> {
    let (side, stride) = (metadata.get(TILE_SIDE_KEY), metadata.get(TILE_STRIDE_KEY));
    let bad = |why: String| ModelError::BadTiling {
        path: path.to_string(),
        side: side.cloned(),
        stride: stride.cloned(),
        why,
    };
    match (side, stride) {
        (None, None) => Ok(None),
        (Some(a), Some(b)) => {
            let number = |v: &String| v.parse::<f64>().map_err(|e| bad(e.to_string()));
            Tiling::new(number(a)?, number(b)?)
                .map(Some)
                .map_err(|e| bad(e.to_string()))
        }
        _ => Err(bad("a file records both or neither".into())),
    }
}
