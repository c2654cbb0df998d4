//! safetensors files: an 8-byte header length, a JSON header of names, dtypes, shapes and byte
//! ranges, then the data; every range is checked against the data before it is read.

use super::{DType, StateDict, materialise};

pub(super) fn read_safetensors(bytes: &[u8]) -> Result<StateDict, String> {
    let n = u64::from_le_bytes(bytes[..8].try_into().map_err(|_| "short header")?) as usize;
    let header = bytes.get(8..8usize.saturating_add(n)).ok_or("truncated safetensors header")?;
    let body = &bytes[8 + n..];
    let v: serde_json::Value = serde_json::from_slice(header).map_err(|e| format!("safetensors header: {e}"))?;
    let obj = v.as_object().ok_or("safetensors header is not an object")?;
    let mut entries: Vec<(usize, String, DType, Vec<usize>, usize)> = Vec::new();
    for (name, info) in obj {
        if name == "__metadata__" {
            continue;
        }
        let dtype = info["dtype"].as_str().and_then(DType::from_safetensors).ok_or(format!("{name}: dtype"))?;
        let shape: Vec<usize> = info["shape"]
            .as_array()
            .ok_or(format!("{name}: shape"))?
            .iter()
            .map(|s| s.as_u64().map(|s| s as usize).ok_or(format!("{name}: shape")))
            .collect::<Result<_, _>>()?;
        let offsets = info["data_offsets"].as_array().ok_or(format!("{name}: data_offsets"))?;
        let (a, b) = match offsets.as_slice() {
            [a, b] => (a.as_u64().unwrap_or(u64::MAX) as usize, b.as_u64().unwrap_or(u64::MAX) as usize),
            _ => return Err(format!("{name}: data_offsets")),
        };
        let numel: usize = shape.iter().product();
        if a > b || b > body.len() || b - a != numel.saturating_mul(dtype.size()) {
            return Err(format!("{name}: data_offsets {a}..{b} do not fit shape {shape:?} in {} bytes", body.len()));
        }
        entries.push((a, name.clone(), dtype, shape, numel));
    }
    entries.sort_by_key(|e| e.0);
    let mut out = StateDict::default();
    for (a, name, dtype, shape, numel) in entries {
        let stride: Vec<usize> = (0..shape.len()).map(|i| shape[i + 1..].iter().product()).collect();
        let t = (dtype, String::new(), 0, shape, stride);
        out.insert(name.clone(), materialise(&name, &t, &body[a..a + numel * dtype.size()])?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::super::*;

    #[test]
    fn safetensors_round_trip_and_bounds() {
        let header = br#"{"a":{"dtype":"F32","shape":[2,2],"data_offsets":[0,16]},"b":{"dtype":"F16","shape":[1],"data_offsets":[16,18]}}"#;
        let mut bytes = (header.len() as u64).to_le_bytes().to_vec();
        bytes.extend_from_slice(header);
        for v in [1.0f32, 2.0, 3.0, 4.0] {
            bytes.extend_from_slice(&v.to_le_bytes());
        }
        bytes.extend_from_slice(&0x3c00u16.to_le_bytes()); // 1.0 in half
        let d = parse(&bytes).unwrap();
        assert_eq!(d.get("a").unwrap().data, vec![1.0, 2.0, 3.0, 4.0]);
        assert_eq!(d.get("b").unwrap().data, vec![1.0]);
        assert!(parse(&bytes[..bytes.len() - 1]).is_err());
    }
}
