//! Named f32 tensors and their safetensors files.
//!
//! A model file is a safetensors file whose metadata holds the architecture
//! (`rewag.config`, JSON) and a content hash (`rewag.hash`) over the config
//! and every tensor, so that a database built by one model can refuse
//! another.

use burn::tensor::{Device, Tensor, TensorData};
use safetensors::tensor::Dtype;
use std::collections::BTreeMap;
use std::path::Path;

#[derive(Debug, thiserror::Error)]
pub enum WeightError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: not a safetensors file: {why}")]
    Format { path: String, why: String },
    #[error("{path}: no tensor `{name}`")]
    Missing { path: String, name: String },
    #[error("{path}: tensor `{name}` has shape {got:?}, the model needs {want:?}")]
    Shape {
        path: String,
        name: String,
        got: Vec<usize>,
        want: Vec<usize>,
    },
    #[error("{path}: tensor `{name}` is {dtype}, only F32 is supported")]
    Dtype {
        path: String,
        name: String,
        dtype: String,
    },
}

/// Tensors by name, in a stable (sorted) order.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct NamedTensors {
    /// Where they came from, for error messages.
    pub source: String,
    pub tensors: BTreeMap<String, (Vec<usize>, Vec<f32>)>,
    pub metadata: BTreeMap<String, String>,
}

fn values<const D: usize>(t: Tensor<D>) -> (Vec<usize>, Vec<f32>) {
    let shape = t.dims().to_vec();
    let data = t.into_data().convert::<f32>();
    (shape, data.as_slice::<f32>().expect("f32 tensor").to_vec())
}

impl NamedTensors {
    pub fn push1(&mut self, name: String, t: Tensor<1>) {
        self.tensors.insert(name, values(t));
    }
    pub fn push2(&mut self, name: String, t: Tensor<2>) {
        self.tensors.insert(name, values(t));
    }
    pub fn push3(&mut self, name: String, t: Tensor<3>) {
        self.tensors.insert(name, values(t));
    }
    pub fn push4(&mut self, name: String, t: Tensor<4>) {
        self.tensors.insert(name, values(t));
    }

    fn raw(&self, name: &str, want: &[usize]) -> Result<&[f32], WeightError> {
        let (shape, data) = self.tensors.get(name).ok_or_else(|| WeightError::Missing {
            path: self.source.clone(),
            name: name.into(),
        })?;
        if shape != want {
            return Err(WeightError::Shape {
                path: self.source.clone(),
                name: name.into(),
                got: shape.clone(),
                want: want.to_vec(),
            });
        }
        Ok(data)
    }

    fn get<const D: usize>(
        &self,
        name: &str,
        want: [usize; D],
        device: &Device,
    ) -> Result<Tensor<D>, WeightError> {
        let data = self.raw(name, &want)?;
        Ok(Tensor::from_data(
            TensorData::new(data.to_vec(), want),
            device,
        ))
    }
    pub fn get1(
        &self,
        name: &str,
        want: [usize; 1],
        device: &Device,
    ) -> Result<Tensor<1>, WeightError> {
        self.get(name, want, device)
    }
    pub fn get2(
        &self,
        name: &str,
        want: [usize; 2],
        device: &Device,
    ) -> Result<Tensor<2>, WeightError> {
        self.get(name, want, device)
    }
    pub fn get3(
        &self,
        name: &str,
        want: [usize; 3],
        device: &Device,
    ) -> Result<Tensor<3>, WeightError> {
        self.get(name, want, device)
    }
    pub fn get4(
        &self,
        name: &str,
        want: [usize; 4],
        device: &Device,
    ) -> Result<Tensor<4>, WeightError> {
        self.get(name, want, device)
    }

    /// A 64-bit FNV-1a hash over the metadata entries given and every tensor
    /// (name, shape, values), as 16 hex digits.
    pub fn content_hash(&self, extra: &str) -> String {
        let mut h: u64 = 0xcbf2_9ce4_8422_2325;
        let mut eat = |bytes: &[u8]| {
            for b in bytes {
                h ^= u64::from(*b);
                h = h.wrapping_mul(0x0100_0000_01b3);
            }
        };
        eat(extra.as_bytes());
        for (name, (shape, data)) in &self.tensors {
            eat(name.as_bytes());
            for s in shape {
                eat(&(*s as u64).to_le_bytes());
            }
            for v in data {
                eat(&v.to_le_bytes());
            }
        }
        format!("{h:016x}")
    }

    /// Reads a safetensors file (F32 tensors only).
    pub fn read(path: &Path) -> Result<Self, WeightError> {
        let p = path.display().to_string();
        let bytes = std::fs::read(path).map_err(|source| WeightError::Io {
            path: p.clone(),
            source,
        })?;
        Self::parse(&bytes, p)
    }

    pub fn parse(bytes: &[u8], source: String) -> Result<Self, WeightError> {
        let format = |e: safetensors::SafeTensorError| WeightError::Format {
            path: source.clone(),
            why: e.to_string(),
        };
        let (_, meta) = safetensors::SafeTensors::read_metadata(bytes).map_err(format)?;
        let st = safetensors::SafeTensors::deserialize(bytes).map_err(format)?;
        let mut tensors = BTreeMap::new();
        for (name, view) in st.tensors() {
            if view.dtype() != Dtype::F32 {
                return Err(WeightError::Dtype {
                    path: source.clone(),
                    name,
                    dtype: format!("{:?}", view.dtype()),
                });
            }
            let data: Vec<f32> = view
                .data()
                .chunks_exact(4)
                .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
                .collect();
            tensors.insert(name, (view.shape().to_vec(), data));
        }
        let metadata = meta
            .metadata()
            .clone()
            .unwrap_or_default()
            .into_iter()
            .collect();
        Ok(Self {
            source,
            tensors,
            metadata,
        })
    }

    /// Writes a safetensors file through a temporary name (renamed into
    /// place). The bytes depend only on the contents: tensors and metadata
    /// in name order.
    pub fn write(&self, path: &Path) -> Result<(), WeightError> {
        let p = path.display().to_string();
        let entries: Vec<(&str, &[usize])> = self
            .tensors
            .iter()
            .map(|(n, (s, _))| (n.as_str(), s.as_slice()))
            .collect();
        let mut out = safetensors_header(&entries, &self.metadata);
        for (_, d) in self.tensors.values() {
            out.extend(d.iter().flat_map(|v| v.to_le_bytes()));
        }
        let tmp = path.with_extension("safetensors.part");
        std::fs::write(&tmp, out).map_err(|source| WeightError::Io {
            path: tmp.display().to_string(),
            source,
        })?;
        std::fs::rename(&tmp, path).map_err(|source| WeightError::Io { path: p, source })
    }
}

/// The header of a safetensors file of F32 tensors whose data follow in
/// the order given: the 8-byte length, then the JSON (keys sorted, padded
/// with spaces to a multiple of 8 bytes). Written by hand so that the same
/// contents always give the same bytes (the `safetensors` crate writes its
/// metadata from a `HashMap`), and so that large files can be streamed.
pub fn safetensors_header(
    entries: &[(&str, &[usize])],
    metadata: &BTreeMap<String, String>,
) -> Vec<u8> {
    let q = |s: &str| serde_json::to_string(s).expect("string serializes");
    let mut fields: BTreeMap<String, String> = BTreeMap::new();
    let mut offset = 0usize;
    for (name, shape) in entries {
        let len = 4 * shape.iter().product::<usize>();
        let dims: Vec<String> = shape.iter().map(usize::to_string).collect();
        fields.insert(
            q(name),
            format!(
                r#"{{"dtype":"F32","shape":[{}],"data_offsets":[{},{}]}}"#,
                dims.join(","),
                offset,
                offset + len
            ),
        );
        offset += len;
    }
    let meta: Vec<String> = metadata
        .iter()
        .map(|(k, v)| format!("{}:{}", q(k), q(v)))
        .collect();
    let mut json = format!(r#"{{"__metadata__":{{{}}}"#, meta.join(","));
    for (k, v) in &fields {
        json.push(',');
        json.push_str(k);
        json.push(':');
        json.push_str(v);
    }
    json.push('}');
    while json.len() % 8 != 0 {
        json.push(' ');
    }
    let mut out = Vec::with_capacity(8 + json.len());
    out.extend_from_slice(&(json.len() as u64).to_le_bytes());
    out.extend_from_slice(json.as_bytes());
    out
}

/// Seeded initial values, generated here rather than by the device so that
/// a model is the same for a seed whatever else runs on the device.
pub(crate) mod init {
    use burn::tensor::{Device, Tensor, TensorData};
    use rand::Rng;
    use rand_distr::{Distribution, Normal};

    pub fn uniform<const D: usize>(
        shape: [usize; D],
        bound: f32,
        rng: &mut impl Rng,
        device: &Device,
    ) -> Tensor<D> {
        let n = shape.iter().product();
        let v: Vec<f32> = (0..n).map(|_| rng.random_range(-bound..bound)).collect();
        Tensor::from_data(TensorData::new(v, shape), device)
    }

    pub fn normal<const D: usize>(
        shape: [usize; D],
        std: f32,
        rng: &mut impl Rng,
        device: &Device,
    ) -> Tensor<D> {
        let n = shape.iter().product();
        let d = Normal::new(0.0f32, std).expect("finite std");
        let v: Vec<f32> = (0..n).map(|_| d.sample(rng)).collect();
        Tensor::from_data(TensorData::new(v, shape), device)
    }
}
