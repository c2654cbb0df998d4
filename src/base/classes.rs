//! Class sets: ids, names and display colours. Colours are for display only; labels on disk are ids.

use serde::{Deserialize, Serialize};

/// One semantic class.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Class {
    /// The id written into label PNGs.
    pub id: u8,
    /// Human-readable name.
    pub name: String,
    /// Display colour, RGB.
    pub color: [u8; 3],
}

/// An ordered set of classes with contiguous ids starting at 0 (id 0 is background / unlabelled).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClassSet {
    /// Name of the set, e.g. "pst900".
    pub name: String,
    /// Classes ordered by id.
    pub classes: Vec<Class>,
}

/// Errors in a class-set override file.
#[derive(Debug, thiserror::Error)]
pub enum ClassSetError {
    /// The file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// OS error.
        source: std::io::Error,
    },
    /// The JSON did not parse.
    #[error("malformed JSON in {path}: {source}")]
    Json {
        /// The file.
        path: std::path::PathBuf,
        /// Parser error with line and column.
        source: serde_json::Error,
    },
    /// The classes are not a valid set.
    #[error("invalid class set in {path}: {reason}")]
    Invalid {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong.
        reason: String,
    },
}

fn class(id: u8, name: &str, color: [u8; 3]) -> Class {
    Class { id, name: name.to_owned(), color }
}

impl ClassSet {
    /// PST900: background plus four artifact classes, with the toolkit's colours (as RGB).
    pub fn pst900() -> Self {
        Self {
            name: "pst900".into(),
            classes: vec![
                class(0, "background", [0, 0, 0]),
                class(1, "fire extinguisher", [255, 0, 0]),
                class(2, "backpack", [0, 255, 0]),
                class(3, "hand drill", [0, 0, 255]),
                class(4, "survivor", [255, 255, 255]),
            ],
        }
    }

    /// MFNet: nine classes with the palette of its `util/util.py`.
    pub fn mfnet() -> Self {
        Self {
            name: "mfnet".into(),
            classes: vec![
                class(0, "unlabelled", [0, 0, 0]),
                class(1, "car", [64, 0, 128]),
                class(2, "person", [64, 64, 0]),
                class(3, "bike", [0, 128, 192]),
                class(4, "curve", [0, 0, 192]),
                class(5, "car_stop", [128, 128, 0]),
                class(6, "guardrail", [64, 64, 128]),
                class(7, "color_cone", [192, 128, 128]),
                class(8, "bump", [192, 64, 0]),
            ],
        }
    }

    /// Largest id in the set.
    pub fn max_id(&self) -> u8 {
        self.classes.last().map_or(0, |c| c.id)
    }

    /// Number of classes.
    pub fn len(&self) -> usize {
        self.classes.len()
    }

    /// True when the set has no classes (never true for a validated set).
    pub fn is_empty(&self) -> bool {
        self.classes.is_empty()
    }

    /// The class with this id.
    pub fn get(&self, id: u8) -> Option<&Class> {
        self.classes.get(id as usize)
    }

    /// Display name of an id, or "class N" for ids outside the set.
    pub fn name_of(&self, id: u8) -> String {
        self.get(id).map_or_else(|| format!("class {id}"), |c| c.name.clone())
    }

    /// Colours indexed by id for all 256 possible ids (unknown ids are magenta so they stand out).
    pub fn color_table(&self) -> [[u8; 3]; 256] {
        let mut table = [[255, 0, 255]; 256];
        for c in &self.classes {
            table[c.id as usize] = c.color;
        }
        table
    }

    /// A validated set from `classes` in any order: ids must run 0, 1, 2, ... without gaps or
    /// repeats. The error says what is wrong.
    pub fn from_classes(name: String, mut classes: Vec<Class>) -> Result<Self, String> {
        classes.sort_by_key(|c| c.id);
        if classes.is_empty() {
            return Err("no classes".into());
        }
        for (i, c) in classes.iter().enumerate() {
            if c.id as usize != i {
                return Err(format!(
                    "class ids must run 0, 1, 2, ... without gaps or repeats; found {} at position {i}",
                    c.id
                ));
            }
        }
        Ok(Self { name, classes })
    }

    /// Checks that a model trained on `model_classes` classes can label this set: the counts must
    /// agree. The error names both counts and `what` (the model file, say).
    pub fn check_model_classes(&self, model_classes: usize, what: &str) -> Result<(), String> {
        if model_classes == self.len() {
            Ok(())
        } else {
            Err(format!("{what} predicts {model_classes} classes, this dataset has {}", self.len()))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn builtin_sets_have_contiguous_ids() {
        for set in [ClassSet::pst900(), ClassSet::mfnet()] {
            for (i, c) in set.classes.iter().enumerate() {
                assert_eq!(c.id as usize, i);
            }
        }
        assert_eq!(ClassSet::pst900().max_id(), 4);
        assert_eq!(ClassSet::mfnet().max_id(), 8);
        assert_eq!(ClassSet::mfnet().color_table()[1], [64, 0, 128]);
    }
}
