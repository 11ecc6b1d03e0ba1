//! safetensors reading and writing with checked names, dtypes and shapes, so that a weight
//! file of the wrong shape, a truncated one or a foreign one gives a clear error.
//!
//! Tensor names are documented where each type writes them ([`super::Mlp`]:
//! `{prefix}layers.{i}.weight` (out × in) and `{prefix}layers.{i}.bias` (out)); scalars and
//! layout go in the safetensors `__metadata__` string map.
//!
//! safetensors has no checksum of its own: every file written here carries one in its
//! metadata ([`CHECKSUM_META`], SHA-256 over the tensors' names, dtypes, shapes and bytes
//! and the other metadata), and a file whose content no longer matches it is refused, so
//! a flipped bit in a policy or a checkpoint is never read as weights. Files without one
//! (written before it) are read as they are.

use std::collections::HashMap;
use std::path::Path;

use safetensors::tensor::SafeTensors;
use sha2::{Digest, Sha256};

use super::real::Real;
use super::NnError;

/// The metadata key of a file's checksum (module doc).
pub const CHECKSUM_META: &str = "naohrl.sha256";

fn dtype_name(dtype: safetensors::Dtype) -> &'static str {
    match dtype {
        safetensors::Dtype::F32 => "F32",
        safetensors::Dtype::F64 => "F64",
        _ => "other",
    }
}

/// The checksum of `tensors` (name, dtype, shape, bytes; any order) and `metadata`
/// (without [`CHECKSUM_META`]), as hex: every part length-prefixed, tensors by name.
fn checksum<'b>(
    tensors: impl Iterator<Item = (&'b str, safetensors::Dtype, &'b [usize], &'b [u8])>,
    metadata: &HashMap<String, String>,
) -> String {
    let mut tensors: Vec<_> = tensors.collect();
    tensors.sort_by_key(|t| t.0);
    let mut hasher = Sha256::new();
    let mut part = |bytes: &[u8]| {
        hasher.update((bytes.len() as u64).to_le_bytes());
        hasher.update(bytes);
    };
    for (name, dtype, shape, bytes) in tensors {
        part(name.as_bytes());
        part(dtype_name(dtype).as_bytes());
        part(format!("{shape:?}").as_bytes());
        part(bytes);
    }
    let sorted: std::collections::BTreeMap<&String, &String> = metadata
        .iter()
        .filter(|(k, _)| k.as_str() != CHECKSUM_META)
        .collect();
    for (key, value) in sorted {
        part(key.as_bytes());
        part(value.as_bytes());
    }
    crate::stamp::hex(&hasher.finalize())
}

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
        let sum = checksum(
            self.tensors
                .iter()
                .map(|(name, dtype, shape, bytes)| (name.as_str(), *dtype, &shape[..], &bytes[..])),
            &self.metadata,
        );
        let mut metadata: std::collections::BTreeMap<&str, &str> = self
            .metadata
            .iter()
            .map(|(k, v)| (k.as_str(), v.as_str()))
            .collect();
        metadata.insert(CHECKSUM_META, &sum);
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
        if let Some(recorded) = metadata.get(CHECKSUM_META) {
            let views = tensors.tensors();
            let actual = checksum(
                views
                    .iter()
                    .map(|(name, v)| (name.as_str(), v.dtype(), v.shape(), v.data())),
                &metadata,
            );
            if &actual != recorded {
                return Err(NnError::format(
                    source,
                    "its content does not match the checksum written with it (a flipped bit, \
                     or a partial copy?)",
                ));
            }
        }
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

#[cfg(test)]
mod tests {
    use super::*;

    fn file() -> Vec<u8> {
        let mut w = TensorWriter::new();
        w.put("a", &[2, 2], &[1.0f32, 2.0, 3.0, 4.0]);
        w.put("b", &[3], &[0.5f64, -0.5, 1.5]);
        w.put_meta("kind", "test");
        w.to_bytes().unwrap()
    }

    /// safetensors has no checksum: a flipped bit used to be read as a weight (#28).
    #[test]
    fn a_flipped_bit_anywhere_is_refused_and_an_intact_file_reads() {
        let bytes = file();
        let r = TensorReader::parse(&bytes, "ok").unwrap();
        assert_eq!(r.get::<f32>("a", &[2, 2]).unwrap(), [1.0, 2.0, 3.0, 4.0]);
        assert!(r.meta(CHECKSUM_META).is_ok());
        let header = 8 + u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
        for i in [header, bytes.len() - 1] {
            let mut flipped = bytes.clone();
            flipped[i] ^= 0x04;
            let e = TensorReader::parse(&flipped, "flipped").err().unwrap();
            assert!(e.to_string().contains("checksum"), "byte {i}: {e}");
        }
        // A metadata value changed in the header (same length, still valid JSON).
        let mut changed = bytes.clone();
        let at = bytes.windows(6).position(|w| w == b"\"test\"").unwrap();
        changed[at + 4] = b'T';
        let e = TensorReader::parse(&changed, "meta").err().unwrap();
        assert!(e.to_string().contains("checksum"), "{e}");
    }

    #[test]
    fn a_file_without_a_checksum_still_reads() {
        let tensors = vec![(
            "a".to_string(),
            safetensors::tensor::TensorView::new(
                safetensors::Dtype::F32,
                vec![1],
                &[0, 0, 128, 63],
            )
            .unwrap(),
        )];
        let bytes = safetensors::serialize(tensors, None).unwrap();
        let r = TensorReader::parse(&bytes, "old").unwrap();
        assert_eq!(r.get::<f32>("a", &[1]).unwrap(), [1.0]);
    }
}
