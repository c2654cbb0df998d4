//! The restricted pickle machine behind `torch.save` files, legacy (pre-1.6: pickles followed by raw
//! storages) and zip (`data.pkl` plus one entry per storage). It understands only what tensor
//! storage needs (dicts, tuples, strings, ints, `OrderedDict`, `_rebuild_tensor_v2`,
//! `_rebuild_parameter`, typed storages) and refuses every other global.

use std::collections::BTreeMap;
use std::io::Read as _;

use super::{DType, StateDict, TensorRef, materialise};

#[derive(Clone, Debug, PartialEq)]
enum Value {
    None,
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Tuple(Vec<Value>),
    List(Vec<Value>),
    Dict(Vec<(Value, Value)>),
    Global(&'static str),
    StorageType(DType),
    /// `(dtype, key, numel)`; in legacy files also the storage's byte size comes later.
    Storage(DType, String, usize),
    Tensor {
        dtype: DType,
        key: String,
        offset: usize,
        shape: Vec<usize>,
        stride: Vec<usize>,
    },
    Mark,
}

const GLOBALS: [(&str, &str, &str); 4] = [
    ("collections", "OrderedDict", "OrderedDict"),
    ("torch._utils", "_rebuild_tensor_v2", "rebuild_tensor"),
    ("torch._utils", "_rebuild_parameter", "rebuild_parameter"),
    ("torch.nn.parameter", "Parameter", "parameter"),
];

struct Pickle<'a> {
    r: crate::base::bytes::ByteReader<'a>,
}

impl<'a> Pickle<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        self.r.take(n).map_err(|e| format!("pickle {e}"))
    }

    fn u8(&mut self) -> Result<u8, String> {
        Ok(self.take(1)?[0])
    }

    fn u16(&mut self) -> Result<u16, String> {
        self.r.u16().map_err(|e| format!("pickle {e}"))
    }

    fn u32(&mut self) -> Result<u32, String> {
        self.r.u32().map_err(|e| format!("pickle {e}"))
    }

    fn line(&mut self) -> Result<&'a str, String> {
        let end = self.r.rest().iter().position(|&b| b == b'\n').ok_or("unterminated GLOBAL")?;
        let line = self.take(end + 1)?;
        std::str::from_utf8(&line[..end]).map_err(|_| "GLOBAL is not UTF-8".into())
    }

    fn string(&mut self, n: usize) -> Result<String, String> {
        String::from_utf8(self.take(n)?.to_vec()).map_err(|_| "string is not UTF-8".into())
    }
}

fn global(module: &str, name: &str) -> Result<Value, String> {
    if module == "torch"
        && let Some(d) = DType::from_storage(name)
    {
        return Ok(Value::StorageType(d));
    }
    GLOBALS
        .iter()
        .find(|(m, n, _)| *m == module && *n == name)
        .map(|(_, _, tag)| Value::Global(tag))
        .ok_or_else(|| format!("refuses {module}.{name}: a checkpoint may hold only tensors (it is data, not code)"))
}

fn as_usize_list(v: &Value) -> Result<Vec<usize>, String> {
    match v {
        Value::Tuple(items) | Value::List(items) => items
            .iter()
            .map(|i| match i {
                Value::Int(n) if *n >= 0 => Ok(*n as usize),
                other => Err(format!("expected a size, got {other:?}")),
            })
            .collect(),
        other => Err(format!("expected a tuple of sizes, got {other:?}")),
    }
}

fn call(func: Value, args: Value) -> Result<Value, String> {
    let Value::Tuple(args) = args else { return Err("REDUCE arguments are not a tuple".into()) };
    match func {
        Value::Global("OrderedDict") => Ok(Value::Dict(Vec::new())),
        Value::Global("rebuild_tensor") => {
            let [storage, offset, shape, stride, ..] = args.as_slice() else {
                return Err("_rebuild_tensor_v2 with too few arguments".into());
            };
            let Value::Storage(dtype, key, _) = storage else { return Err("tensor without storage".into()) };
            let Value::Int(offset) = offset else { return Err("tensor offset is not an int".into()) };
            Ok(Value::Tensor {
                dtype: *dtype,
                key: key.clone(),
                offset: usize::try_from(*offset).map_err(|_| "negative offset")?,
                shape: as_usize_list(shape)?,
                stride: as_usize_list(stride)?,
            })
        }
        Value::Global("rebuild_parameter") | Value::Global("parameter") => {
            args.into_iter().next().ok_or_else(|| "parameter without data".into())
        }
        other => Err(format!("cannot call {other:?}")),
    }
}

/// Runs one pickle; returns the top object and where the pickle ended.
fn unpickle(data: &[u8], start: usize) -> Result<(Value, usize), String> {
    let mut p = Pickle { r: crate::base::bytes::ByteReader::new(data, start) };
    let mut stack: Vec<Value> = Vec::new();
    let mut memo: BTreeMap<u32, Value> = BTreeMap::new();
    let pop = |stack: &mut Vec<Value>| stack.pop().ok_or_else(|| "pickle stack underflow".to_string());
    let pop_mark = |stack: &mut Vec<Value>| -> Result<Vec<Value>, String> {
        let m = stack.iter().rposition(|v| *v == Value::Mark).ok_or("MARK missing")?;
        let items = stack.split_off(m + 1);
        stack.pop();
        Ok(items)
    };
    loop {
        let op = p.u8()?;
        match op {
            0x80 => {
                p.u8()?;
            } // PROTO
            0x95 => {
                p.take(8)?;
            } // FRAME
            b'.' => return Ok((pop(&mut stack)?, p.r.position())),
            b'(' => stack.push(Value::Mark),
            b'}' => stack.push(Value::Dict(Vec::new())),
            b']' => stack.push(Value::List(Vec::new())),
            b')' => stack.push(Value::Tuple(Vec::new())),
            b't' => {
                let items = pop_mark(&mut stack)?;
                stack.push(Value::Tuple(items));
            }
            0x85..=0x87 => {
                let n = (op - 0x84) as usize;
                if stack.len() < n {
                    return Err("pickle stack underflow".into());
                }
                let items = stack.split_off(stack.len() - n);
                stack.push(Value::Tuple(items));
            }
            b'X' => {
                let n = p.u32()? as usize;
                stack.push(Value::Str(p.string(n)?));
            }
            0x8c => {
                let n = p.u8()? as usize;
                stack.push(Value::Str(p.string(n)?));
            }
            b'q' => {
                let k = p.u8()? as u32;
                memo.insert(k, stack.last().cloned().ok_or("BINPUT on an empty stack")?);
            }
            b'r' => {
                let k = p.u32()?;
                memo.insert(k, stack.last().cloned().ok_or("LONG_BINPUT on an empty stack")?);
            }
            0x94 => {
                let k = memo.len() as u32;
                memo.insert(k, stack.last().cloned().ok_or("MEMOIZE on an empty stack")?);
            }
            b'h' => {
                let k = p.u8()? as u32;
                stack.push(memo.get(&k).cloned().ok_or("BINGET of an unknown memo")?);
            }
            b'j' => {
                let k = p.u32()?;
                stack.push(memo.get(&k).cloned().ok_or("LONG_BINGET of an unknown memo")?);
            }
            b'J' => stack.push(Value::Int(p.u32()? as i32 as i64)),
            b'K' => stack.push(Value::Int(p.u8()? as i64)),
            b'M' => stack.push(Value::Int(p.u16()? as i64)),
            0x8a => {
                let n = p.u8()? as usize;
                let b = p.take(n)?;
                if n > 8 {
                    return Err("integer too large".into());
                }
                let mut v: i64 = 0;
                for (i, &byte) in b.iter().enumerate() {
                    v |= (byte as i64) << (8 * i);
                }
                if n > 0 && n < 8 && b[n - 1] & 0x80 != 0 {
                    v -= 1i64 << (8 * n);
                }
                stack.push(Value::Int(v));
            }
            b'G' => {
                let b = p.take(8)?;
                stack.push(Value::Float(f64::from_be_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]])));
            }
            b'N' => stack.push(Value::None),
            0x88 => stack.push(Value::Bool(true)),
            0x89 => stack.push(Value::Bool(false)),
            b'c' => {
                let module = p.line()?.to_owned();
                let name = p.line()?;
                stack.push(global(&module, name)?);
            }
            0x93 => {
                let name = pop(&mut stack)?;
                let module = pop(&mut stack)?;
                match (module, name) {
                    (Value::Str(m), Value::Str(n)) => stack.push(global(&m, &n)?),
                    _ => return Err("STACK_GLOBAL without names".into()),
                }
            }
            b'R' => {
                let args = pop(&mut stack)?;
                let func = pop(&mut stack)?;
                stack.push(call(func, args)?);
            }
            b'Q' => {
                let pid = pop(&mut stack)?;
                let Value::Tuple(items) = pid else { return Err("persistent id is not a tuple".into()) };
                match items.as_slice() {
                    [
                        Value::Str(kind),
                        Value::StorageType(dtype),
                        Value::Str(key),
                        _location,
                        Value::Int(numel),
                        ..,
                    ] if kind == "storage" => {
                        let numel = usize::try_from(*numel).map_err(|_| "negative storage size")?;
                        stack.push(Value::Storage(*dtype, key.clone(), numel));
                    }
                    _ => return Err(format!("unsupported persistent id {items:?}")),
                }
            }
            b's' => {
                let v = pop(&mut stack)?;
                let k = pop(&mut stack)?;
                match stack.last_mut() {
                    Some(Value::Dict(d)) => d.push((k, v)),
                    _ => return Err("SETITEM outside a dict".into()),
                }
            }
            b'u' => {
                let items = pop_mark(&mut stack)?;
                let Some(Value::Dict(d)) = stack.last_mut() else { return Err("SETITEMS outside a dict".into()) };
                let mut it = items.into_iter();
                while let (Some(k), Some(v)) = (it.next(), it.next()) {
                    d.push((k, v));
                }
            }
            b'a' => {
                let v = pop(&mut stack)?;
                match stack.last_mut() {
                    Some(Value::List(l)) => l.push(v),
                    _ => return Err("APPEND outside a list".into()),
                }
            }
            b'e' => {
                let items = pop_mark(&mut stack)?;
                match stack.last_mut() {
                    Some(Value::List(l)) => l.extend(items),
                    _ => return Err("APPENDS outside a list".into()),
                }
            }
            b'b' => {
                // BUILD sets object state (OrderedDict metadata, parameter hooks): not needed.
                pop(&mut stack)?;
            }
            other => return Err(format!("unsupported pickle opcode 0x{other:02x} at byte {}", p.r.position() - 1)),
        }
        if stack.len() > 1 << 20 {
            return Err("pickle stack too deep".into());
        }
    }
}

/// Turns the unpickled object into `(name, tensor description)` pairs.
fn tensors_of(top: Value) -> Result<Vec<(String, TensorRef)>, String> {
    let Value::Dict(items) = top else { return Err("the checkpoint is not a dict of tensors".into()) };
    let mut out = Vec::new();
    for (k, v) in items {
        let Value::Str(name) = k else { return Err("a key is not a string".into()) };
        match v {
            Value::Tensor { dtype, key, offset, shape, stride } => {
                out.push((name, (dtype, key, offset, shape, stride)))
            }
            // A wrapped {"state_dict": {...}} or {"model": {...}}.
            inner @ Value::Dict(_) if out.is_empty() => return tensors_of(inner),
            _ => {}
        }
    }
    Ok(out)
}

pub(super) fn read_legacy(bytes: &[u8]) -> Result<StateDict, String> {
    // The magic number 0x1950a86a20f9469cfc6c is a 10-byte LONG1, more than the reader's i64: check
    // its bytes directly (PROTO 2, LONG1 10, the number little-endian, STOP).
    const MAGIC: &[u8] = b"\x80\x02\x8a\x0a\x6c\xfc\x9c\x46\xf9\x20\x6a\xa8\x50\x19.";
    if !bytes.starts_with(MAGIC) {
        return Err("not a PyTorch legacy file (magic number)".into());
    }
    let at = MAGIC.len();
    let (_protocol, at) = unpickle(bytes, at)?;
    let (_sys_info, at) = unpickle(bytes, at)?;
    let (top, at) = unpickle(bytes, at)?;
    let (keys, mut at) = unpickle(bytes, at)?;
    let Value::List(keys) = keys else { return Err("storage key list missing".into()) };
    let tensors = tensors_of(top)?;
    // Storages follow in key order: an i64 element count, then the raw little-endian data.
    let mut storages: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    let dtype_of: BTreeMap<&str, DType> = tensors.iter().map(|(_, t)| (t.1.as_str(), t.0)).collect();
    for k in &keys {
        let Value::Str(k) = k else { return Err("storage key is not a string".into()) };
        if bytes.len() - at < 8 {
            return Err(format!("truncated: storage {k} is missing"));
        }
        let numel = i64::from_le_bytes(bytes[at..at + 8].try_into().map_err(|_| "short read")?);
        at += 8;
        let numel = usize::try_from(numel).map_err(|_| format!("storage {k} has a negative size"))?;
        let size = dtype_of.get(k.as_str()).map_or(4, |d| d.size());
        let len = numel.checked_mul(size).filter(|&l| l <= bytes.len() - at).ok_or_else(|| {
            format!("truncated: storage {k} claims {numel} elements, only {} bytes remain", bytes.len() - at)
        })?;
        storages.insert(k.clone(), (at, numel));
        at += len;
    }
    let mut out = StateDict::default();
    for (name, t) in &tensors {
        let &(start, numel) = storages.get(&t.1).ok_or_else(|| format!("{name}: its storage is not in the file"))?;
        let tensor = materialise(name, t, &bytes[start..start + numel * t.0.size()], numel)?;
        out.insert(name.clone(), tensor);
    }
    Ok(out)
}

pub(super) fn read_zip(bytes: &[u8]) -> Result<StateDict, String> {
    let mut archive = zip::ZipArchive::new(std::io::Cursor::new(bytes)).map_err(|e| format!("zip: {e}"))?;
    let pkl_name = (0..archive.len())
        .filter_map(|i| archive.name_for_index(i).map(str::to_owned))
        .find(|n| n.ends_with("/data.pkl") || n == "data.pkl")
        .ok_or("zip without data.pkl (not a torch.save file)")?;
    let prefix = pkl_name.trim_end_matches("data.pkl").to_owned();
    let read_entry = |archive: &mut zip::ZipArchive<std::io::Cursor<&[u8]>>, name: &str| -> Result<Vec<u8>, String> {
        let mut f = archive.by_name(name).map_err(|e| format!("{name}: {e}"))?;
        // The declared size is bounded by the file we hold, so this cannot over-allocate.
        if f.size() > bytes.len() as u64 * 2 {
            return Err(format!("{name}: declared size {} exceeds the archive", f.size()));
        }
        let mut v = Vec::with_capacity(f.size() as usize);
        f.read_to_end(&mut v).map_err(|e| format!("{name}: {e}"))?;
        Ok(v)
    };
    let pkl = read_entry(&mut archive, &pkl_name)?;
    let (top, _) = unpickle(&pkl, 0)?;
    let tensors = tensors_of(top)?;
    let mut out = StateDict::default();
    let mut cache: BTreeMap<String, Vec<u8>> = BTreeMap::new();
    for (name, t) in &tensors {
        if !cache.contains_key(&t.1) {
            let data = read_entry(&mut archive, &format!("{prefix}data/{}", t.1))?;
            cache.insert(t.1.clone(), data);
        }
        let data = &cache[&t.1];
        let numel = data.len() / t.0.size();
        out.insert(name.clone(), materialise(name, t, data, numel)?);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::super::parse;
    use super::*;

    fn check_tiny(d: &StateDict) {
        assert_eq!(d.order, vec!["a.weight", "a.bias", "bn.num_batches_tracked", "h", "a.t"]);
        assert_eq!(d.get("a.weight").unwrap().shape, vec![2, 3]);
        assert_eq!(d.get("a.weight").unwrap().data, vec![0.0, 1.0, 2.0, 3.0, 4.0, 5.0]);
        assert_eq!(d.get("a.bias").unwrap().data, vec![0.5, -1.5]);
        assert_eq!(d.get("bn.num_batches_tracked").unwrap().dtype, DType::I64);
        assert_eq!(d.get("bn.num_batches_tracked").unwrap().data, vec![7.0]);
        assert_eq!(d.get("h").unwrap().dtype, DType::F16);
        assert_eq!(d.get("h").unwrap().data, vec![1.0, 2.0]);
        // A transposed view sharing a.weight's storage: strides honoured.
        assert_eq!(d.get("a.t").unwrap().shape, vec![3, 2]);
        assert_eq!(d.get("a.t").unwrap().data, vec![0.0, 3.0, 1.0, 4.0, 2.0, 5.0]);
    }

    #[test]
    fn reads_torch_written_zip_and_legacy_files() {
        let zip = include_bytes!("../../../../tests/fixtures/tiny_zip.pth");
        let legacy = include_bytes!("../../../../tests/fixtures/tiny_legacy.pth");
        assert!(zip.starts_with(b"PK"));
        check_tiny(&parse(zip).unwrap());
        check_tiny(&parse(legacy).unwrap());
        for cut in [10, zip.len() / 2, zip.len() - 10] {
            assert!(parse(&zip[..cut]).is_err(), "zip cut at {cut}");
        }
        for cut in [10, legacy.len() / 2, legacy.len() - 1] {
            assert!(parse(&legacy[..cut]).is_err(), "legacy cut at {cut}");
        }
    }

    #[test]
    fn code_in_a_pickle_is_refused() {
        // A pickle calling os.system, framed as a legacy file's first object.
        let evil = b"\x80\x02cos\nsystem\nq\x00X\x02\x00\x00\x00lsq\x01\x85q\x02Rq\x03.";
        let err = unpickle(evil, 0).unwrap_err();
        assert!(err.contains("refuses os.system"), "{err}");
    }
}
