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

/// Values one pickle may build per byte of pickle (every copy a memo lookup makes counts), with a
/// floor for small pickles; a few hundred bytes of memo lookups can otherwise ask for gigabytes.
const NODES_PER_BYTE: usize = 16;
/// Floor of the value budget.
const MIN_NODES: usize = 1 << 20;
/// Deepest nesting of containers a pickle may build (a state dict nests three or four deep; values
/// nested hundreds of thousands deep overflow the stack when dropped).
const MAX_DEPTH: usize = 100;

/// How big a value is: nodes in it, and its nesting depth.
#[derive(Clone, Copy, Debug, Default)]
struct Extent {
    nodes: usize,
    depth: usize,
}

/// The unpickler's stack with the extent of each entry, and what is left of the value budget.
struct Machine {
    stack: Vec<(Value, Extent)>,
    budget: usize,
}

impl Machine {
    fn charge(&mut self, nodes: usize) -> Result<(), String> {
        self.budget = self.budget.checked_sub(nodes).ok_or("pickle builds too many values (a memo bomb?)")?;
        Ok(())
    }

    fn push(&mut self, v: Value) -> Result<(), String> {
        self.charge(1)?;
        self.stack.push((v, Extent { nodes: 1, depth: 0 }));
        Ok(())
    }

    /// Pushes a copy of a memoised value, paying for every node copied.
    fn push_copy(&mut self, entry: &(Value, Extent)) -> Result<(), String> {
        self.charge(entry.1.nodes)?;
        self.stack.push(entry.clone());
        Ok(())
    }

    fn pop(&mut self) -> Result<(Value, Extent), String> {
        self.stack.pop().ok_or_else(|| "pickle stack underflow".to_string())
    }

    fn pop_mark(&mut self) -> Result<Vec<(Value, Extent)>, String> {
        let m = self.stack.iter().rposition(|(v, _)| *v == Value::Mark).ok_or("MARK missing")?;
        let items = self.stack.split_off(m + 1);
        self.stack.pop();
        Ok(items)
    }

    fn pop_n(&mut self, n: usize) -> Result<Vec<(Value, Extent)>, String> {
        if self.stack.len() < n {
            return Err("pickle stack underflow".into());
        }
        Ok(self.stack.split_off(self.stack.len() - n))
    }

    /// Pushes a container holding `items`.
    fn push_container(&mut self, items: Vec<(Value, Extent)>, make: fn(Vec<Value>) -> Value) -> Result<(), String> {
        let extent = container_extent(items.iter().map(|(_, e)| *e))?;
        self.charge(1)?;
        self.stack.push((make(items.into_iter().map(|(v, _)| v).collect()), extent));
        Ok(())
    }

    /// The container on top, for APPEND / SETITEM, with its extent grown by what is added.
    fn top_grown_by(&mut self, added: &[Extent]) -> Result<&mut Value, String> {
        let (top, extent) = self.stack.last_mut().ok_or("pickle stack underflow")?;
        let grown = container_extent(added.iter().copied().chain([Extent { nodes: extent.nodes, depth: 0 }]))?;
        extent.nodes = grown.nodes - 1;
        extent.depth = extent.depth.max(grown.depth);
        Ok(top)
    }
}

fn container_extent(items: impl Iterator<Item = Extent>) -> Result<Extent, String> {
    let (mut nodes, mut depth) = (1usize, 0usize);
    for e in items {
        nodes = nodes.saturating_add(e.nodes);
        depth = depth.max(e.depth + 1);
    }
    if depth > MAX_DEPTH {
        return Err(format!("pickle nests containers more than {MAX_DEPTH} deep"));
    }
    Ok(Extent { nodes, depth })
}

/// Runs one pickle; returns the top object and where the pickle ended.
fn unpickle(data: &[u8], start: usize) -> Result<(Value, usize), String> {
    let mut p = Pickle { r: crate::base::bytes::ByteReader::new(data, start) };
    let budget = data.len().saturating_sub(start).saturating_mul(NODES_PER_BYTE).max(MIN_NODES);
    let mut m = Machine { stack: Vec::new(), budget };
    let mut memo: BTreeMap<u32, (Value, Extent)> = BTreeMap::new();
    let top = |m: &Machine, what: &str| m.stack.last().cloned().ok_or_else(|| format!("{what} on an empty stack"));
    loop {
        let op = p.u8()?;
        match op {
            0x80 => {
                p.u8()?;
            } // PROTO
            0x95 => {
                p.take(8)?;
            } // FRAME
            b'.' => return Ok((m.pop()?.0, p.r.position())),
            b'(' => m.push(Value::Mark)?,
            b'}' => m.push(Value::Dict(Vec::new()))?,
            b']' => m.push(Value::List(Vec::new()))?,
            b')' => m.push(Value::Tuple(Vec::new()))?,
            b't' => {
                let items = m.pop_mark()?;
                m.push_container(items, Value::Tuple)?;
            }
            0x85..=0x87 => {
                let items = m.pop_n((op - 0x84) as usize)?;
                m.push_container(items, Value::Tuple)?;
            }
            b'X' => {
                let n = p.u32()? as usize;
                let s = p.string(n)?;
                m.push(Value::Str(s))?;
            }
            0x8c => {
                let n = p.u8()? as usize;
                let s = p.string(n)?;
                m.push(Value::Str(s))?;
            }
            // Memo entries are copies of the top of the stack; storing one costs its size too.
            b'q' | b'r' | 0x94 => {
                let k = match op {
                    b'q' => p.u8()? as u32,
                    b'r' => p.u32()?,
                    _ => memo.len() as u32,
                };
                let entry = top(&m, "memo PUT")?;
                m.charge(entry.1.nodes)?;
                memo.insert(k, entry);
            }
            b'h' | b'j' => {
                let k = if op == b'h' { p.u8()? as u32 } else { p.u32()? };
                let entry = memo.get(&k).ok_or("memo GET of an unknown entry")?;
                m.push_copy(entry)?;
            }
            b'J' => m.push(Value::Int(p.u32()? as i32 as i64))?,
            b'K' => m.push(Value::Int(p.u8()? as i64))?,
            b'M' => m.push(Value::Int(p.u16()? as i64))?,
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
                m.push(Value::Int(v))?;
            }
            b'G' => {
                let b = p.take(8)?;
                m.push(Value::Float(f64::from_be_bytes([b[0], b[1], b[2], b[3], b[4], b[5], b[6], b[7]])))?;
            }
            b'N' => m.push(Value::None)?,
            0x88 => m.push(Value::Bool(true))?,
            0x89 => m.push(Value::Bool(false))?,
            b'c' => {
                let module = p.line()?.to_owned();
                let name = p.line()?;
                m.push(global(&module, name)?)?;
            }
            0x93 => {
                let (name, _) = m.pop()?;
                let (module, _) = m.pop()?;
                match (module, name) {
                    (Value::Str(module), Value::Str(name)) => m.push(global(&module, &name)?)?,
                    _ => return Err("STACK_GLOBAL without names".into()),
                }
            }
            b'R' => {
                let (args, _) = m.pop()?;
                let (func, _) = m.pop()?;
                m.push(call(func, args)?)?;
            }
            b'Q' => {
                let (pid, _) = m.pop()?;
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
                        m.push(Value::Storage(*dtype, key.clone(), numel))?;
                    }
                    _ => return Err(format!("unsupported persistent id {items:?}")),
                }
            }
            b's' | b'u' => {
                let items = if op == b's' { m.pop_n(2)? } else { m.pop_mark()? };
                let extents: Vec<Extent> = items.iter().map(|(_, e)| *e).collect();
                let Value::Dict(d) = m.top_grown_by(&extents)? else { return Err("SETITEM outside a dict".into()) };
                let mut it = items.into_iter().map(|(v, _)| v);
                while let (Some(k), Some(v)) = (it.next(), it.next()) {
                    d.push((k, v));
                }
            }
            b'a' | b'e' => {
                let items = if op == b'a' { m.pop_n(1)? } else { m.pop_mark()? };
                let extents: Vec<Extent> = items.iter().map(|(_, e)| *e).collect();
                let Value::List(l) = m.top_grown_by(&extents)? else { return Err("APPEND outside a list".into()) };
                l.extend(items.into_iter().map(|(v, _)| v));
            }
            b'b' => {
                // BUILD sets object state (OrderedDict metadata, parameter hooks): not needed.
                m.pop()?;
            }
            other => return Err(format!("unsupported pickle opcode 0x{other:02x} at byte {}", p.r.position() - 1)),
        }
        if m.stack.len() > 1 << 20 {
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
        storages.insert(k.clone(), (at, len));
        at += len;
    }
    let mut out = StateDict::default();
    for (name, t) in &tensors {
        let &(start, len) = storages.get(&t.1).ok_or_else(|| format!("{name}: its storage is not in the file"))?;
        // The storage was read with one element type; another would reinterpret (and overrun)
        // its bytes.
        if dtype_of.get(t.1.as_str()) != Some(&t.0) {
            return Err(format!("{name}: storage {} is used with two element types", t.1));
        }
        out.insert(name.clone(), materialise(name, t, &bytes[start..start + len])?);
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
        out.insert(name.clone(), materialise(name, t, &cache[&t.1])?);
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

    fn text(s: &str) -> Vec<u8> {
        let mut out = vec![b'X'];
        out.extend((s.len() as u32).to_le_bytes());
        out.extend(s.as_bytes());
        out
    }

    #[test]
    fn a_memo_bomb_runs_out_of_budget_not_memory() {
        // [] then 40 times: (memo[0], memo[0]) becomes memo[0]: 2^40 nodes from 290 bytes.
        let mut bomb = b"\x80\x02]q\x00".to_vec();
        for _ in 0..40 {
            bomb.extend(b"(h\x00h\x00tq\x00");
        }
        bomb.push(b'.');
        let err = unpickle(&bomb, 0).unwrap_err();
        assert!(err.contains("too many values"), "{err}");
    }

    #[test]
    fn nesting_four_hundred_thousand_deep_is_refused_not_a_stack_overflow() {
        let mut deep = b"\x80\x02)".to_vec();
        deep.extend(std::iter::repeat_n(0x85u8, 400_000));
        deep.push(b'.');
        let err = unpickle(&deep, 0).unwrap_err();
        assert!(err.contains("deep"), "{err}");
        // A state dict's ordinary depth is fine.
        assert!(unpickle(b"\x80\x02)\x85\x85\x85.", 0).is_ok());
    }

    /// A legacy file whose tensors `a` (float) and `b` (double) share storage `k`.
    fn legacy_with_one_storage_of_two_types() -> Vec<u8> {
        let tensor = |dtype: &str| {
            let mut t = b"ctorch._utils\n_rebuild_tensor_v2\n(".to_vec();
            t.push(b'(');
            t.extend(text("storage"));
            t.extend(format!("ctorch\n{dtype}\n").as_bytes());
            t.extend(text("k"));
            t.extend(text("cpu"));
            t.extend(b"K\x02tQK\x00K\x02\x85K\x01\x85tR");
            t
        };
        let mut f = b"\x80\x02\x8a\x0a\x6c\xfc\x9c\x46\xf9\x20\x6a\xa8\x50\x19.".to_vec();
        f.extend(b"\x80\x02K\xe9."); // protocol version
        f.extend(b"\x80\x02N."); // system info
        f.extend(b"\x80\x02}(");
        f.extend(text("a"));
        f.extend(tensor("FloatStorage"));
        f.extend(text("b"));
        f.extend(tensor("DoubleStorage"));
        f.extend(b"u.");
        f.extend(b"\x80\x02](");
        f.extend(text("k"));
        f.extend(b"e.");
        f.extend(2i64.to_le_bytes());
        f.extend([0u8; 16]);
        f
    }

    #[test]
    fn one_storage_used_with_two_element_types_is_an_error_not_a_panic() {
        let err = read_legacy(&legacy_with_one_storage_of_two_types()).unwrap_err();
        assert!(err.contains("two element types"), "{err}");
    }
}
