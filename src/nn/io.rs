//! safetensors reading and writing with checked names, dtypes and shapes, so that a weight
//! file of the wrong shape, a truncated one or a foreign one gives a clear error.
//!
//! Tensor names are documented where each type writes them ([`super::Mlp`]:
//! `{prefix}layers.{i}.weight` (out × in) and `{prefix}layers.{i}.bias` (out)); scalars and
//! layout go in the safetensors `__metadata__` string map.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::SafeTensors;

use super::real::Real;
use super::NnError;

/// Collects named tensors and metadata, then serialises them.
#[derive(Debug, Default)]
pub struct TensorWriter {
    tensors: Vec<(String, safetensors::Dtype, Vec<usize>, Vec<u8>)>,
    metadata: HashMap<String, String>,
}

impl TensorWriter {
    pub fn new() -> Self {
        Self::default()
    }

    /// Adds a tensor; `values` is row-major with the given `shape`.
    pub fn put<T: Real>(&mut self, name: &str, shape: &[usize], values: &[T]) {
        assert_eq!(shape.iter().product::<usize>(), values.len(), "{name}");
        let mut bytes = Vec::with_capacity(values.len() * T::BYTES);
        for &v in values {
            v.write_le(&mut bytes);
        }
        self.tensors
            .push((name.to_string(), T::DTYPE, shape.to_vec(), bytes));
    }

    pub fn put_meta(&mut self, key: &str, value: impl Into<String>) {
        self.metadata.insert(key.to_string(), value.into());
    }

    /// The safetensors bytes. Written here rather than by `safetensors::serialize`, whose
    /// metadata map is a `HashMap`: its order changes from run to run, and a checkpoint must
    /// be the same bytes for the same state. Layout as the crate writes it: tensors sorted by
    /// descending dtype size then name, header JSON (keys sorted) padded with spaces to a
    /// multiple of 8 bytes.
    pub fn to_bytes(&self) -> Result<Vec<u8>, NnError> {
        let mut order: Vec<usize> = (0..self.tensors.len()).collect();
        order.sort_by(|&a, &b| {
            let (ta, tb) = (&self.tensors[a], &self.tensors[b]);
            tb.1.bitsize().cmp(&ta.1.bitsize()).then(ta.0.cmp(&tb.0))
        });
        let mut names = std::collections::BTreeSet::new();
        let mut header = std::collections::BTreeMap::<String, serde_json::Value>::new();
        let mut offset = 0usize;
        for &i in &order {
            let (name, dtype, shape, bytes) = &self.tensors[i];
            if name == "__metadata__" || !names.insert(name.as_str()) {
                return Err(NnError::format(
                    "<in memory>",
                    format!("duplicate tensor {name:?}"),
                ));
            }
            let dtype = match dtype {
                safetensors::Dtype::F32 => "F32",
                safetensors::Dtype::F64 => "F64",
                other => {
                    return Err(NnError::format("<in memory>", format!("dtype {other:?}")));
                }
            };
            header.insert(
                name.clone(),
                serde_json::json!({
                    "dtype": dtype,
                    "shape": shape,
                    "data_offsets": [offset, offset + bytes.len()],
                }),
            );
            offset += bytes.len();
        }
        let metadata: std::collections::BTreeMap<&String, &String> = self.metadata.iter().collect();
        header.insert("__metadata__".into(), serde_json::json!(metadata));
        let mut header_bytes = serde_json::to_vec(&header)
            .map_err(|e| NnError::format("<in memory>", e.to_string()))?;
        header_bytes.resize(header_bytes.len().next_multiple_of(8), b' ');
        let mut out = Vec::with_capacity(8 + header_bytes.len() + offset);
        out.extend_from_slice(&(header_bytes.len() as u64).to_le_bytes());
        out.extend_from_slice(&header_bytes);
        for &i in &order {
            out.extend_from_slice(&self.tensors[i].3);
        }
        Ok(out)
    }

    /// Writes the file atomically.
    pub fn write(&self, path: &Path) -> Result<(), NnError> {
        let bytes = self.to_bytes()?;
        crate::artifact::write_bytes_atomic(path, &bytes)?;
        Ok(())
    }
}

/// A parsed safetensors buffer with checked accessors.
pub struct TensorReader<'a> {
    tensors: SafeTensors<'a>,
    metadata: HashMap<String, String>,
    source: String,
}

impl<'a> TensorReader<'a> {
    /// Parses `bytes`; `source` (a path) names the file in errors.
    pub fn parse(bytes: &'a [u8], source: &str) -> Result<Self, NnError> {
        let fail = |e: safetensors::SafeTensorError| {
            NnError::format(source, format!("not a valid safetensors file ({e})"))
        };
        let (_, header) = SafeTensors::read_metadata(bytes).map_err(fail)?;
        let metadata = header.metadata().clone().unwrap_or_default();
        let tensors = SafeTensors::deserialize(bytes).map_err(fail)?;
        Ok(TensorReader {
            tensors,
            metadata,
            source: source.to_string(),
        })
    }

    pub fn source(&self) -> &str {
        &self.source
    }

    pub fn has(&self, name: &str) -> bool {
        self.tensors.tensor(name).is_ok()
    }

    /// The tensor `name`, which must have dtype `T` and exactly `shape`, all finite.
    pub fn get<T: Real>(&self, name: &str, shape: &[usize]) -> Result<Vec<T>, NnError> {
        let view = self
            .tensors
            .tensor(name)
            .map_err(|_| NnError::format(&self.source, format!("no tensor {name:?}")))?;
        if view.dtype() != T::DTYPE {
            return Err(NnError::format(
                &self.source,
                format!(
                    "tensor {name:?} has dtype {:?}, expected {:?}",
                    view.dtype(),
                    T::DTYPE
                ),
            ));
        }
        if view.shape() != shape {
            return Err(NnError::format(
                &self.source,
                format!(
                    "tensor {name:?} has shape {:?}, expected {shape:?}",
                    view.shape()
                ),
            ));
        }
        let values: Vec<T> = view.data().chunks_exact(T::BYTES).map(T::read_le).collect();
        if let Some(i) = values.iter().position(|v| !v.is_finite()) {
            return Err(NnError::format(
                &self.source,
                format!("tensor {name:?} entry {i} is not finite"),
            ));
        }
        Ok(values)
    }

    /// The shape of tensor `name`.
    pub fn shape(&self, name: &str) -> Result<Vec<usize>, NnError> {
        self.tensors
            .tensor(name)
            .map(|v| v.shape().to_vec())
            .map_err(|_| NnError::format(&self.source, format!("no tensor {name:?}")))
    }

    pub fn meta(&self, key: &str) -> Result<&str, NnError> {
        self.metadata
            .get(key)
            .map(String::as_str)
            .ok_or_else(|| NnError::format(&self.source, format!("no metadata {key:?}")))
    }

    pub fn meta_opt(&self, key: &str) -> Option<&str> {
        self.metadata.get(key).map(String::as_str)
    }

    pub fn meta_parse<V: std::str::FromStr>(&self, key: &str) -> Result<V, NnError> {
        let raw = self.meta(key)?;
        raw.parse().map_err(|_| {
            NnError::format(
                &self.source,
                format!("metadata {key:?} = {raw:?} is malformed"),
            )
        })
    }

    pub fn meta_json<V: serde::de::DeserializeOwned>(&self, key: &str) -> Result<V, NnError> {
        let raw = self.meta(key)?;
        serde_json::from_str(raw).map_err(|e| {
            NnError::format(&self.source, format!("metadata {key:?} is malformed: {e}"))
        })
    }
}
