//! Taking tensors out of a state dict by name and shape while building a graph, collecting every
//! problem (missing keys, wrong shapes, keys nothing used) so one error lists them all.

use std::collections::BTreeSet;

use super::checkpoint::StateDict;

/// Tracks which tensors a graph builder used.
pub struct Params<'a> {
    dict: &'a StateDict,
    used: BTreeSet<String>,
    missing: Vec<String>,
    mismatched: Vec<String>,
}

impl<'a> Params<'a> {
    /// Starts on a state dict.
    pub fn new(dict: &'a StateDict) -> Self {
        Self { dict, used: BTreeSet::new(), missing: Vec::new(), mismatched: Vec::new() }
    }

    /// The values of `name`, which must have `shape`; zeros (and a recorded problem) otherwise, so
    /// that building continues and every problem is found in one pass.
    pub fn tensor(&mut self, name: &str, shape: &[usize]) -> Vec<f32> {
        let numel = shape.iter().product();
        match self.dict.get(name) {
            None => {
                self.missing.push(format!("{name} {shape:?}"));
                vec![0.0; numel]
            }
            Some(t) if t.shape != shape => {
                self.mismatched.push(format!("{name}: file {:?}, model {shape:?}", t.shape));
                self.used.insert(name.to_owned());
                vec![0.0; numel]
            }
            Some(t) => {
                self.used.insert(name.to_owned());
                t.data.clone()
            }
        }
    }

    /// Ok when every tensor was found with its shape and every tensor of the file was used.
    pub fn finish(self) -> Result<(), String> {
        let unexpected: Vec<String> = self
            .dict
            .order
            .iter()
            .filter(|k| !self.used.contains(*k))
            .map(|k| format!("{k} {:?}", self.dict.get(k).map(|t| t.shape.clone()).unwrap_or_default()))
            .collect();
        if self.missing.is_empty() && self.mismatched.is_empty() && unexpected.is_empty() {
            return Ok(());
        }
        let list = |title: &str, v: &[String]| {
            if v.is_empty() {
                String::new()
            } else {
                let shown: Vec<&str> = v.iter().take(12).map(String::as_str).collect();
                let more = if v.len() > 12 { format!(" and {} more", v.len() - 12) } else { String::new() };
                format!("\n  {title} ({}): {}{more}", v.len(), shown.join(", "))
            }
        };
        Err(format!(
            "the checkpoint does not fit the architecture:{}{}{}",
            list("missing", &self.missing),
            list("shape mismatch", &self.mismatched),
            list("unexpected", &unexpected)
        ))
    }
}
