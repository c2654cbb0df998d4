//! Reading published PyTorch weights without PyTorch: the legacy (pre-1.6) `torch.save` format,
//! the zip format, and safetensors, into one flat [`StateDict`] of f32 tensors.
//!
//! A checkpoint is data, never code: the pickle reader (`pickle.rs`) is a small stack machine that
//! understands only what tensor storage needs and refuses every other global. Every count read
//! from a file is checked against the bytes that remain before anything is allocated, so a hostile
//! header cannot make it allocate gigabytes.

mod pickle;
mod safetensors;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Element types a checkpoint may store (all are converted to f32).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DType {
    /// 32-bit float.
    F32,
    /// 64-bit float.
    F64,
    /// IEEE half.
    F16,
    /// bfloat16.
    BF16,
    /// 64-bit integer (e.g. `num_batches_tracked`).
    I64,
    /// 32-bit integer.
    I32,
    /// Unsigned byte.
    U8,
}

impl DType {
    /// Bytes per element.
    pub fn size(self) -> usize {
        match self {
            DType::F64 | DType::I64 => 8,
            DType::F32 | DType::I32 => 4,
            DType::F16 | DType::BF16 => 2,
            DType::U8 => 1,
        }
    }

    fn from_storage(name: &str) -> Option<Self> {
        Some(match name {
            "FloatStorage" => DType::F32,
            "DoubleStorage" => DType::F64,
            "HalfStorage" => DType::F16,
            "BFloat16Storage" => DType::BF16,
            "LongStorage" => DType::I64,
            "IntStorage" => DType::I32,
            "ByteStorage" => DType::U8,
            _ => return None,
        })
    }

    fn from_safetensors(name: &str) -> Option<Self> {
        Some(match name {
            "F32" => DType::F32,
            "F64" => DType::F64,
            "F16" => DType::F16,
            "BF16" => DType::BF16,
            "I64" => DType::I64,
            "I32" => DType::I32,
            "U8" => DType::U8,
            _ => return None,
        })
    }

    fn to_f32(self, b: &[u8]) -> f32 {
        match self {
            DType::F32 => f32::from_le_bytes([b[0], b[1], b[2], b[3]]),
            DType::F64 => f64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]) as f32,
            DType::F16 => half_to_f32(u16::from_le_bytes([b[0], b[1]])),
            DType::BF16 => f32::from_bits((u16::from_le_bytes([b[0], b[1]]) as u32) << 16),
            DType::I64 => i64::from_le_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]]) as f32,
            DType::I32 => i32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f32,
            DType::U8 => b[0] as f32,
        }
    }
}

fn half_to_f32(h: u16) -> f32 {
    let sign = ((h >> 15) as u32) << 31;
    let exp = ((h >> 10) & 0x1f) as u32;
    let frac = (h & 0x3ff) as u32;
    let bits = match (exp, frac) {
        (0, 0) => sign,
        (0, f) => {
            // Subnormal: normalise.
            let mut e = 127 - 15 + 1;
            let mut f = f;
            while f & 0x400 == 0 {
                f <<= 1;
                e -= 1;
            }
            sign | (e << 23) | ((f & 0x3ff) << 13)
        }
        (0x1f, f) => sign | 0x7f80_0000 | (f << 13),
        (e, f) => sign | ((e + 127 - 15) << 23) | (f << 13),
    };
    f32::from_bits(bits)
}

/// One tensor, converted to f32, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Tensor {
    /// Shape (empty for a scalar).
    pub shape: Vec<usize>,
    /// Values.
    pub data: Vec<f32>,
    /// Type in the file.
    pub dtype: DType,
}

/// Named tensors in file order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StateDict {
    /// Names in the order the file lists them.
    pub order: Vec<String>,
    /// The tensors by name.
    pub tensors: BTreeMap<String, Tensor>,
}

impl StateDict {
    /// Number of tensors.
    pub fn len(&self) -> usize {
        self.order.len()
    }

    /// True when empty.
    pub fn is_empty(&self) -> bool {
        self.order.is_empty()
    }

    /// The tensor called `name`.
    pub fn get(&self, name: &str) -> Option<&Tensor> {
        self.tensors.get(name)
    }

    /// Adds (or replaces) a tensor; a new name goes to the end of the order.
    pub fn insert(&mut self, name: String, t: Tensor) {
        if self.tensors.insert(name.clone(), t).is_none() {
            self.order.push(name);
        }
    }
}

/// Why a checkpoint could not be read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// The file could not be read.
    #[error("cannot read checkpoint {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// The file is damaged, truncated or not a checkpoint.
    #[error("{path} is not a readable checkpoint: {reason}")]
    Invalid {
        /// The file.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
}

/// Reads a `.pth` (legacy or zip) or `.safetensors` file, recognised by its first bytes.
pub fn read(path: &Path) -> Result<StateDict, CheckpointError> {
    let bytes = crate::base::files::read_bounded(path, crate::base::files::MAX_MODEL_FILE)
        .map_err(|source| CheckpointError::Io { path: path.to_owned(), source })?;
    parse(&bytes).map_err(|reason| CheckpointError::Invalid { path: path.to_owned(), reason })
}

/// [`read`] on bytes in memory.
pub fn parse(bytes: &[u8]) -> Result<StateDict, String> {
    if bytes.starts_with(b"PK\x03\x04") {
        pickle::read_zip(bytes)
    } else if bytes.len() > 10 && bytes[0] == 0x80 && bytes[1] == 0x02 {
        pickle::read_legacy(bytes)
    } else if bytes.len() >= 8 && bytes.get(8) == Some(&b'{') {
        safetensors::read_safetensors(bytes)
    } else {
        Err("neither a PyTorch .pth (legacy or zip) nor a safetensors file".into())
    }
}

/// One tensor view over a storage: element type, storage key, offset, shape and stride.
pub(super) type TensorRef = (DType, String, usize, Vec<usize>, Vec<usize>);

/// Copies a strided view out of its storage (`storage` is its bytes), after checking that every
/// element it touches lies inside the storage and that it is no larger than the storage: a saved
/// tensor never holds more elements than the storage behind it, while a stride-0 view of a few
/// bytes could otherwise ask for gigabytes.
pub(super) fn materialise(name: &str, t: &TensorRef, storage: &[u8]) -> Result<Tensor, String> {
    let (dtype, _, offset, shape, stride) = t;
    let size = dtype.size();
    let storage_numel = storage.len() / size;
    if shape.len() != stride.len() {
        return Err(format!("{name}: shape and stride disagree"));
    }
    let numel = shape
        .iter()
        .try_fold(1usize, |n, &d| n.checked_mul(d))
        .filter(|&n| n <= storage_numel)
        .ok_or_else(|| format!("{name}: view {shape:?} holds more elements than its storage of {storage_numel}"))?;
    // Largest element index the view touches must lie inside the storage.
    let last = shape.iter().zip(stride).map(|(n, s)| n.saturating_sub(1).saturating_mul(*s)).sum::<usize>();
    if numel > 0 && offset.saturating_add(last) >= storage_numel {
        return Err(format!("{name}: view {shape:?} at offset {offset} runs past its storage of {storage_numel}"));
    }
    let mut data = Vec::with_capacity(numel);
    let mut index = vec![0usize; shape.len()];
    for _ in 0..numel {
        let e = offset + index.iter().zip(stride).map(|(i, s)| i * s).sum::<usize>();
        data.push(dtype.to_f32(&storage[e * size..(e + 1) * size]));
        for d in (0..shape.len()).rev() {
            index[d] += 1;
            if index[d] < shape[d] {
                break;
            }
            index[d] = 0;
        }
    }
    Ok(Tensor { shape: shape.clone(), data, dtype: *dtype })
}

/// Strips DataParallel and wrapper prefixes (`module.`, `rgb_net.module.`), drops
/// `num_batches_tracked` and the duplicated `base_model.*` tensors of the ResNet-18 UNet.
pub fn normalise_keys(dict: StateDict) -> StateDict {
    let mut out = StateDict::default();
    for name in &dict.order {
        let Some(t) = dict.tensors.get(name) else { continue };
        let mut n = name.as_str();
        n = n.strip_prefix("module.").unwrap_or(n);
        let owned = n.replace("rgb_net.module.", "rgb_net.");
        if owned.ends_with("num_batches_tracked") || owned.starts_with("base_model.") || owned.contains(".base_model.")
        {
            continue;
        }
        out.insert(owned, t.clone());
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn mfnet() -> Option<Vec<u8>> {
        let p = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../shared/realdata/mfnet/licence_unclear/MFNet_final_legacy.pth");
        match std::fs::read(&p) {
            Ok(b) => Some(b),
            // Real data may be absent on a developer's machine, never in CI.
            Err(e) if std::env::var_os("CI").is_some() => panic!("{}: {e}, and CI is set", p.display()),
            Err(_) => {
                println!("skipped: {} is absent", p.display());
                None
            }
        }
    }

    #[test]
    fn reads_the_real_legacy_mfnet_checkpoint() {
        let Some(bytes) = mfnet() else { return };
        let d = parse(&bytes).unwrap();
        assert_eq!(d.len(), 228);
        assert_eq!(d.order[0], "conv1_rgb.conv.weight");
        assert_eq!(d.order.last().unwrap(), "decode1.bn.running_var");
        let w = d.get("conv1_rgb.conv.weight").unwrap();
        assert_eq!(w.shape, vec![16, 3, 3, 3]);
        assert_eq!(w.dtype, DType::F32);
        assert!(w.data.iter().all(|v| v.is_finite()) && w.data.iter().any(|&v| v != 0.0));
        let var = d.get("decode1.bn.running_var").unwrap();
        assert!(var.data.iter().all(|&v| v > 0.0), "running variances are positive");
        assert!(!d.order.iter().any(|k| k.contains("num_batches_tracked")));
    }

    #[test]
    fn truncated_or_damaged_checkpoints_are_errors_not_panics() {
        let Some(bytes) = mfnet() else { return };
        for cut in [0, 1, 14, 30, 200, 5_000, 34_235, 38_803, 40_000, bytes.len() / 2, bytes.len() - 1] {
            assert!(parse(&bytes[..cut]).is_err(), "cut at {cut}");
        }
        // A storage claiming 2^62 elements is refused before allocating.
        let mut hostile = bytes.clone();
        hostile[38_803..38_811].copy_from_slice(&(1i64 << 62).to_le_bytes());
        assert!(parse(&hostile).unwrap_err().contains("claims"));
    }

    /// `tests/fixtures/tiny_*.pth`, written by PyTorch 2.5 (`pstnet_reference.py checkpoints`).
    #[test]
    fn a_stride_zero_view_larger_than_its_storage_is_refused() {
        // Four floats viewed as 100000 x 100000 with stride 0: 40 GB from 16 bytes.
        let view = (DType::F32, "k".to_owned(), 0, vec![100_000, 100_000], vec![0, 0]);
        let err = materialise("w", &view, &[0u8; 16]).unwrap_err();
        assert!(err.contains("more elements than its storage"), "{err}");
        // A shape whose element count overflows is refused the same way, not a panic.
        let huge = (DType::F32, "k".to_owned(), 0, vec![usize::MAX, 3], vec![0, 0]);
        assert!(materialise("w", &huge, &[0u8; 16]).is_err());
        // An ordinary transposed view of its whole storage is fine.
        let t = (DType::F32, "k".to_owned(), 0, vec![2, 2], vec![1, 2]);
        let data: Vec<u8> = [1f32, 2.0, 3.0, 4.0].iter().flat_map(|v| v.to_le_bytes()).collect();
        assert_eq!(materialise("w", &t, &data).unwrap().data, vec![1.0, 3.0, 2.0, 4.0]);
    }

    #[test]
    fn half_precision_conversion() {
        assert_eq!(half_to_f32(0x3c00), 1.0);
        assert_eq!(half_to_f32(0xc000), -2.0);
        assert_eq!(half_to_f32(0x0001), 2f32.powi(-24));
        assert!(half_to_f32(0x7c00).is_infinite());
    }

    #[test]
    fn keys_are_normalised_like_the_toolkit_loader() {
        let t = Tensor { shape: vec![1], data: vec![0.0], dtype: DType::F32 };
        let mut d = StateDict::default();
        for k in [
            "module.base_model.conv1.weight",
            "module.layer0.0.weight",
            "module.layer0.1.num_batches_tracked",
            "module.rgb_net.module.conv_last.weight",
            "module.rgb_net.module.base_model.fc.weight",
            "module.initial_block_enc.conv.weight",
        ] {
            d.insert(k.into(), t.clone());
        }
        let n = normalise_keys(d);
        assert_eq!(n.order, vec!["layer0.0.weight", "rgb_net.conv_last.weight", "initial_block_enc.conv.weight"]);
    }
}
