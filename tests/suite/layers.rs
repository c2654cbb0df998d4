//! The layering of docs/ARCHITECTURE.md, checked on the source: each layer of the core uses only the
//! layers before it, and no core file names egui. A new `use` that points the wrong way fails here.

use std::path::Path;

/// The layers in order; each may use the ones before it.
const ORDER: [&str; 13] = [
    "base",
    "thermal",
    "render",
    "dataset",
    "align",
    "workflow",
    "interchange",
    "eval",
    "predict",
    "train",
    "edit",
    "cli",
    "app",
];

/// The code of a file without its test module and without comments (doc links are not uses).
fn code_of(text: &str) -> String {
    let before_tests = text.split("#[cfg(test)]").next().unwrap_or("");
    before_tests
        .lines()
        .filter(|l| {
            let t = l.trim_start();
            !t.starts_with("//")
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn rust_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn each_layer_uses_only_the_layers_before_it_and_the_core_never_names_egui() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut violations = Vec::new();
    for (rank, layer) in ORDER.iter().enumerate() {
        let mut files = Vec::new();
        rust_files(&src.join(layer), &mut files);
        assert!(!files.is_empty(), "layer {layer} has no files");
        for file in files {
            let code = code_of(&std::fs::read_to_string(&file).unwrap());
            for later in &ORDER[rank + 1..] {
                if code.contains(&format!("crate::{later}::")) || code.contains(&format!("crate::{later};")) {
                    violations.push(format!("{} (layer {layer}) uses the later layer {later}", file.display()));
                }
            }
            let core = !matches!(*layer, "cli" | "app");
            if core && (code.contains("egui::") || code.contains("eframe::")) {
                violations.push(format!("{} is core but names egui", file.display()));
            }
        }
    }
    assert!(violations.is_empty(), "{}", violations.join("\n"));
}

#[test]
fn the_checker_sees_a_wrong_way_use() {
    let wrong = "use crate::app::Command;\n#[cfg(test)]\nmod tests { use crate::cli::run; }";
    let code = code_of(wrong);
    assert!(code.contains("crate::app::"), "a use in code is seen");
    assert!(!code.contains("crate::cli::"), "a use in tests is not");
    assert!(!code_of("//! see [`crate::app::Command`]").contains("crate::app"), "doc links are not uses");
}
