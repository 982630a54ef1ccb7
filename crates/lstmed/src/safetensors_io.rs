//! Safetensors encoding of weight sets: named f32 tensors with PyTorch names, as the model
//! file stores one set and a checkpoint several under prefixes. Bytes in memory only; files
//! are written by [`crate::atomic`].

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use safetensors::tensor::{Dtype, SafeTensors, TensorView};

use crate::params::{Architecture, Weights};
use crate::{LstmedError, Result};

/// Serialises named f32 arrays (name, shape, values) to safetensors bytes, with `meta` as the
/// header's `__metadata__`. The same arrays always give the same bytes.
pub(crate) fn to_safetensors(
    tensors: &[(String, Vec<usize>, &[f32])],
    meta: &BTreeMap<String, String>,
) -> Result<Vec<u8>> {
    let bytes: Vec<Vec<u8>> = tensors
        .iter()
        .map(|(_, _, v)| v.iter().flat_map(|x| x.to_le_bytes()).collect())
        .collect();
    let mut views = Vec::with_capacity(tensors.len());
    for ((name, shape, _), b) in tensors.iter().zip(&bytes) {
        let view = TensorView::new(Dtype::F32, shape.clone(), b).map_err(|source| {
            LstmedError::Safetensors {
                path: PathBuf::from(name),
                source,
            }
        })?;
        views.push((name.clone(), view));
    }
    let plain = safetensors::serialize(views, None).map_err(|source| LstmedError::Safetensors {
        path: PathBuf::from("<memory>"),
        source,
    })?;
    with_metadata(&plain, meta)
}

/// Inserts `meta` as the first entry of the header of `plain` (safetensors bytes without
/// metadata). safetensors writes metadata from a `HashMap`, whose order changes from one map to
/// the next, so the same weights gave different bytes and digests; written here in key order,
/// the bytes are those safetensors writes when its map happens to iterate sorted.
fn with_metadata(plain: &[u8], meta: &BTreeMap<String, String>) -> Result<Vec<u8>> {
    let bad = || LstmedError::Data("safetensors wrote an unexpected header".into());
    let n = plain
        .get(..8)
        .and_then(|b| <[u8; 8]>::try_from(b).ok())
        .map(u64::from_le_bytes)
        .and_then(|n| usize::try_from(n).ok())
        .ok_or_else(bad)?;
    let header = plain
        .get(8..8 + n)
        .and_then(|h| std::str::from_utf8(h).ok())
        .ok_or_else(bad)?;
    // The header is compact JSON padded with spaces to a multiple of 8 bytes.
    let rest = header
        .trim_end_matches(' ')
        .strip_prefix('{')
        .ok_or_else(bad)?;
    let meta_json = serde_json::to_string(meta).map_err(|source| LstmedError::Json {
        path: PathBuf::from("<memory>"),
        source,
    })?;
    let mut h = format!("{{\"__metadata__\":{meta_json}");
    if rest != "}" {
        h.push(',');
    }
    h.push_str(rest);
    let padded = h.len().next_multiple_of(8);
    h.extend(std::iter::repeat_n(' ', padded - h.len()));
    let mut out = Vec::with_capacity(8 + h.len() + plain.len() - 8 - n);
    out.extend_from_slice(&(h.len() as u64).to_le_bytes());
    out.extend_from_slice(h.as_bytes());
    out.extend_from_slice(&plain[8 + n..]);
    Ok(out)
}

/// Reads the f32 tensor `name` with `shape` from a parsed file.
fn get_f32(st: &SafeTensors<'_>, path: &Path, name: &str, shape: &[usize]) -> Result<Vec<f32>> {
    let view = st.tensor(name).map_err(|_| LstmedError::MissingTensor {
        path: path.to_path_buf(),
        name: name.to_owned(),
    })?;
    if view.dtype() != Dtype::F32 {
        return Err(LstmedError::TensorDtype {
            path: path.to_path_buf(),
            name: name.to_owned(),
            found: view.dtype().to_string(),
        });
    }
    if view.shape() != shape {
        return Err(LstmedError::TensorShape {
            path: path.to_path_buf(),
            name: name.to_owned(),
            expected: shape.to_vec(),
            found: view.shape().to_vec(),
        });
    }
    let v: Vec<f32> = view
        .data()
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    if let Some(index) = v.iter().position(|x| !x.is_finite()) {
        return Err(LstmedError::NonFiniteWeight {
            path: path.to_path_buf(),
            name: name.to_owned(),
            index,
        });
    }
    Ok(v)
}

pub(crate) fn parse_safetensors<'a>(bytes: &'a [u8], path: &Path) -> Result<SafeTensors<'a>> {
    SafeTensors::deserialize(bytes).map_err(|source| LstmedError::Safetensors {
        path: path.to_path_buf(),
        source,
    })
}

/// The weights as named PyTorch tensors, in [`Architecture::slots`] order.
pub(crate) fn named_tensors<'a>(
    arch: &Architecture,
    w: &'a Weights,
    prefix: &str,
) -> Vec<(String, Vec<usize>, &'a [f32])> {
    arch.slots()
        .into_iter()
        .map(|s| {
            let v = w.slot(&s);
            (format!("{prefix}{}", s.name), s.shape, v)
        })
        .collect()
}

/// Reads weights saved by [`named_tensors`] with `prefix`; `strict` rejects other tensors
/// (the model file) while checkpoints hold several sets.
pub(crate) fn weights_from(
    st: &SafeTensors<'_>,
    path: &Path,
    arch: &Architecture,
    prefix: &str,
    strict: bool,
) -> Result<Weights> {
    let slots = arch.slots();
    if strict {
        let known: std::collections::HashSet<&str> =
            slots.iter().map(|s| s.name.as_str()).collect();
        let mut names = st.names();
        names.sort_unstable();
        if let Some(extra) = names.iter().find(|n| !known.contains(**n)) {
            return Err(LstmedError::UnexpectedTensor {
                path: path.to_path_buf(),
                name: (*extra).to_owned(),
            });
        }
    }
    let mut w = Weights::zeros(arch);
    for s in &slots {
        let v = get_f32(st, path, &format!("{prefix}{}", s.name), &s.shape)?;
        w.module_mut(s.module)[s.offset..s.offset + s.len()].copy_from_slice(&v);
    }
    Ok(w)
}

/// The header's `__metadata__` (empty when the file has none). Parses only the header, which
/// [`parse_safetensors`] does not expose.
pub(crate) fn header_metadata(
    bytes: &[u8],
    path: &Path,
) -> Result<std::collections::HashMap<String, String>> {
    let (_, meta) =
        SafeTensors::read_metadata(bytes).map_err(|source| LstmedError::Safetensors {
            path: path.to_path_buf(),
            source,
        })?;
    Ok(meta.metadata().clone().unwrap_or_default())
}
