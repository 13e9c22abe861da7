//! Checkpoints that resume training exactly: the model, Adam's state, and
//! the step reached. Nothing else is needed for the random state: every
//! example, every negative offset and every mining pool is drawn from a
//! generator seeded by (seed, step) or (seed, epoch), so the step alone
//! says which batch comes next.
//!
//! A checkpoint is a folder: `model.safetensors` (the model file format),
//! `optimizer.bin` (burn's optimizer record), `ema.safetensors` (the
//! average of the weights, for recipes that keep one) and `state.json`
//! (step, the configuration's fingerprint and the order of the parameter
//! ids the optimizer record is keyed by). It is written beside the old one and
//! swapped in by renames, so a kill never leaves a half-written checkpoint.

use crate::loss::Temperature;
use burn::module::{Module, ModuleMapper, ModuleVisitor, Param, ParamId};
use burn::optim::{ModuleOptimizer, OptimizerRecord};
use burn::tensor::{Bytes, Device, Tensor};
use rewag_net::{Model, NetConfig};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {why}")]
    Invalid { path: String, why: String },
    #[error(
        "{path}: the checkpoint was made with another training configuration \
         (fingerprint {found}, this configuration {expected}); \
         remove it or point `checkpoint` elsewhere"
    )]
    OtherConfig {
        path: String,
        found: String,
        expected: String,
    },
    #[error(transparent)]
    Model(#[from] rewag_net::ModelError),
}

#[derive(Debug, Serialize, Deserialize)]
struct State {
    /// Steps completed.
    step: usize,
    fingerprint: String,
    /// Parameter ids in module visiting order.
    param_ids: Vec<u64>,
    /// InfoNCE's learnt temperature (absent in checkpoints of recipes
    /// without it, and of versions before it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    temperature: Option<Temperature>,
}

/// What a checkpoint restores.
pub struct Resumed {
    pub step: usize,
    pub model: Model,
    pub optimizer: ModuleOptimizer,
    pub temperature: Temperature,
    /// The average of the weights ([`crate::ema`]), when one was saved.
    pub ema: Option<Model>,
}

struct CollectIds(Vec<u64>);
impl ModuleVisitor for CollectIds {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.0.push(param.id.val());
    }
}

struct AssignIds<'a>(std::slice::Iter<'a, u64>, bool);
impl ModuleMapper for AssignIds<'_> {
    fn map_float<const D: usize>(&mut self, mut param: Param<Tensor<D>>) -> Param<Tensor<D>> {
        match self.0.next() {
            Some(&id) => param.id = ParamId::from(id),
            None => self.1 = false,
        }
        param
    }
}

const EMA_FILE: &str = "ema.safetensors";

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CheckpointError + '_ {
    move |source| CheckpointError::Io {
        path: path.display().to_string(),
        source,
    }
}

fn sibling(dir: &Path, suffix: &str) -> PathBuf {
    let mut name = dir.file_name().unwrap_or_default().to_os_string();
    name.push(suffix);
    dir.with_file_name(name)
}

/// Writes a checkpoint of `step` completed steps to the folder `dir`.
pub fn save(
    dir: &Path,
    step: usize,
    fingerprint: &str,
    model: &Model,
    optimizer: &ModuleOptimizer,
    temperature: Option<&Temperature>,
    ema: Option<&Model>,
) -> Result<(), CheckpointError> {
    let tmp = sibling(dir, ".tmp");
    let old = sibling(dir, ".old");
    if tmp.exists() {
        std::fs::remove_dir_all(&tmp).map_err(io(&tmp))?;
    }
    std::fs::create_dir_all(&tmp).map_err(io(&tmp))?;
    model.save(&tmp.join("model.safetensors"))?;
    if let Some(ema) = ema {
        ema.save(&tmp.join(EMA_FILE))?;
    }
    let bytes = optimizer
        .to_record()
        .into_bytes()
        .map_err(|e| CheckpointError::Invalid {
            path: tmp.display().to_string(),
            why: format!("optimizer record: {e:?}"),
        })?;
    let opt = tmp.join("optimizer.bin");
    std::fs::write(&opt, &bytes[..]).map_err(io(&opt))?;
    let mut ids = CollectIds(Vec::new());
    model.net.visit(&mut ids);
    let state = State {
        step,
        fingerprint: fingerprint.to_string(),
        param_ids: ids.0,
        temperature: temperature.copied(),
    };
    let st = tmp.join("state.json");
    std::fs::write(
        &st,
        serde_json::to_vec_pretty(&state).expect("state serializes"),
    )
    .map_err(io(&st))?;
    // Swap: dir → dir.old, tmp → dir, drop dir.old. A kill between the
    // renames leaves dir.old, which `load` falls back to.
    if dir.exists() {
        if old.exists() {
            std::fs::remove_dir_all(&old).map_err(io(&old))?;
        }
        std::fs::rename(dir, &old).map_err(io(dir))?;
    }
    std::fs::rename(&tmp, dir).map_err(io(&tmp))?;
    if old.exists() {
        std::fs::remove_dir_all(&old).map_err(io(&old))?;
    }
    Ok(())
}

/// Loads the checkpoint in `dir` (or the one a kill left at `dir.old`);
/// `None` when there is none. Refuses a checkpoint of another
/// configuration.
pub fn load(
    dir: &Path,
    fingerprint: &str,
    config: &NetConfig,
    device: &Device,
) -> Result<Option<Resumed>, CheckpointError> {
    let dir = if dir.join("state.json").exists() {
        dir.to_path_buf()
    } else {
        let old = sibling(dir, ".old");
        if old.join("state.json").exists() {
            old
        } else {
            return Ok(None);
        }
    };
    let st = dir.join("state.json");
    let text = std::fs::read(&st).map_err(io(&st))?;
    let state: State = serde_json::from_slice(&text).map_err(|e| CheckpointError::Invalid {
        path: st.display().to_string(),
        why: e.to_string(),
    })?;
    if state.fingerprint != fingerprint {
        return Err(CheckpointError::OtherConfig {
            path: dir.display().to_string(),
            found: state.fingerprint,
            expected: fingerprint.to_string(),
        });
    }
    let mut model = Model::load(&dir.join("model.safetensors"), Some(config), device)?;
    // The optimizer record is keyed by parameter id: give the loaded
    // parameters the ids they had when it was written.
    let mut assign = AssignIds(state.param_ids.iter(), true);
    model.net = model.net.map(&mut assign);
    if !assign.1 || assign.0.next().is_some() {
        return Err(CheckpointError::Invalid {
            path: st.display().to_string(),
            why: "parameter count differs from the model's".into(),
        });
    }
    let opt = dir.join("optimizer.bin");
    let bytes = std::fs::read(&opt).map_err(io(&opt))?;
    let record = OptimizerRecord::from_bytes(Bytes::from_bytes_vec(bytes)).map_err(|e| {
        CheckpointError::Invalid {
            path: opt.display().to_string(),
            why: format!("{e:?}"),
        }
    })?;
    let optimizer = crate::trainer::optimizer().load_record(record);
    let ema = dir.join(EMA_FILE);
    let ema = ema
        .exists()
        .then(|| Model::load(&ema, Some(config), &Device::flex()))
        .transpose()?;
    Ok(Some(Resumed {
        step: state.step,
        model,
        optimizer,
        temperature: state.temperature.unwrap_or_default(),
        ema,
    }))
}
