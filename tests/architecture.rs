//! The import order of `src/` holds: no folder imports one above it. The order is the one
//! docs/architecture.md draws (its `layers` block, read here, so the picture and the test
//! cannot drift apart); every `crate::FOLDER` path outside comments must name a folder on a
//! lower layer than the file's own.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Each top folder of `src/` and its layer (0 the lowest), from the lines `N  folder folder`
/// of the fenced block that follows the `<!-- layers -->` mark in docs/architecture.md.
fn layers_of(doc: &str) -> BTreeMap<String, usize> {
    let after = doc.split("<!-- layers -->").nth(1).expect("docs/architecture.md has no `<!-- layers -->` block");
    let block = after.split("```").nth(1).expect("the layers mark is followed by a fenced block");
    let mut layers = BTreeMap::new();
    for line in block.lines() {
        let mut words = line.split_whitespace();
        let Some(Ok(layer)) = words.next().map(str::parse::<usize>) else { continue };
        for folder in words {
            layers.insert(folder.to_string(), layer);
        }
    }
    layers
}

/// The folders a source text names through `crate::FOLDER` (also inside `crate::{a::.., b}`),
/// with their 1-based line, outside `//` comments.
fn crate_paths(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    let mut in_braces = false;
    for (i, line) in text.lines().enumerate() {
        let code = line.split("//").next().unwrap_or("");
        let mut rest = code;
        if in_braces {
            out.extend(brace_items(rest).into_iter().map(|f| (i + 1, f)));
            in_braces = !rest.contains('}');
            continue;
        }
        while let Some(at) = rest.find("crate::") {
            let before_ok = at == 0 || !rest[..at].ends_with(|c: char| c.is_alphanumeric() || c == '_' || c == '$');
            rest = &rest[at + "crate::".len()..];
            if !before_ok {
                continue;
            }
            if let Some(inside) = rest.strip_prefix('{') {
                out.extend(brace_items(inside).into_iter().map(|f| (i + 1, f)));
                in_braces = !inside.contains('}');
                break;
            }
            let name: String = rest.chars().take_while(|c| c.is_alphanumeric() || *c == '_').collect();
            if !name.is_empty() {
                out.push((i + 1, name));
            }
        }
    }
    out
}

/// The first path segment of each item of a `{a::b, c, d::{e}}` list (up to its `}`).
fn brace_items(text: &str) -> Vec<String> {
    let mut depth = 0;
    let mut items = Vec::new();
    let mut current = String::new();
    for c in text.chars() {
        match c {
            '{' => depth += 1,
            '}' if depth == 0 => break,
            '}' => depth -= 1,
            ',' if depth == 0 => items.push(std::mem::take(&mut current)),
            _ if depth == 0 => current.push(c),
            _ => {}
        }
    }
    items.push(current);
    items.iter().filter_map(|s| s.trim().split("::").next().map(str::to_string)).filter(|s| !s.is_empty() && s != "self").collect()
}

/// The imports of `text` (the file `rel` under src/, e.g. `train/trainer.rs`) that go up or
/// sideways, and folders the order does not place.
fn upward_imports(layers: &BTreeMap<String, usize>, rel: &Path, text: &str) -> Vec<String> {
    let Some(own) = rel.components().next().filter(|_| rel.components().count() > 1) else { return Vec::new() };
    let own = own.as_os_str().to_string_lossy().to_string();
    let Some(&own_layer) = layers.get(&own) else {
        return vec![format!("src/{}: the folder src/{own} has no layer in docs/architecture.md's layers block: add it there", rel.display())];
    };
    let mut errors = Vec::new();
    for (line, target) in crate_paths(text) {
        if target == own {
            continue;
        }
        match layers.get(&target) {
            Some(&layer) if layer < own_layer => {}
            Some(&layer) => errors.push(format!(
                "src/{}:{line}: src/{own} (layer {own_layer}) imports crate::{target} (layer {layer}), which is not below it: hand the data up instead (docs/architecture.md)",
                rel.display()
            )),
            None => errors.push(format!("src/{}:{line}: crate::{target} is no folder of the layers block in docs/architecture.md", rel.display())),
        }
    }
    errors
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        if p.is_dir() {
            rust_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

fn layers() -> BTreeMap<String, usize> {
    layers_of(&std::fs::read_to_string(repo_root().join("docs/architecture.md")).unwrap())
}

#[test]
fn no_folder_of_src_imports_one_above_it() {
    let layers = layers();
    let src = repo_root().join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    let mut errors = Vec::new();
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap();
        errors.extend(upward_imports(&layers, rel, &std::fs::read_to_string(f).unwrap()));
    }
    assert!(files.len() > 100, "only {} files under src/", files.len());
    assert!(errors.is_empty(), "{} import(s) against the order:\n{}", errors.len(), errors.join("\n"));
}

#[test]
fn the_order_places_every_folder_of_src() {
    let layers = layers();
    for e in std::fs::read_dir(repo_root().join("src")).unwrap().flatten() {
        if e.path().is_dir() {
            let name = e.file_name().to_string_lossy().to_string();
            assert!(layers.contains_key(&name), "src/{name} has no layer in docs/architecture.md");
        }
    }
}

#[test]
fn an_upward_import_is_caught_with_its_file_and_line() {
    let layers = layers();
    let text = "//! uses crate::plots in a comment only\nuse super::x;\nuse crate::data::Sequence;\nuse crate::plots::training::CurveMarks;\nfn f() { crate::cli::run; }\nuse crate::{util::rng::Rng, report::page};\n";
    let errors = upward_imports(&layers, Path::new("train/trainer.rs"), text);
    assert_eq!(errors.len(), 3, "{errors:?}");
    assert!(errors[0].starts_with("src/train/trainer.rs:4:") && errors[0].contains("crate::plots"), "{errors:?}");
    assert!(errors[1].starts_with("src/train/trainer.rs:5:") && errors[1].contains("crate::cli"), "{errors:?}");
    assert!(errors[2].starts_with("src/train/trainer.rs:6:") && errors[2].contains("crate::report"), "{errors:?}");
    // Downward imports and the folder's own are fine; a file directly in src/ is the crate root.
    assert!(upward_imports(&layers, Path::new("cli/train.rs"), "use crate::train::run::train;\nuse crate::cli::x;\n").is_empty());
    assert!(upward_imports(&layers, Path::new("lib.rs"), "pub mod cli;\n").is_empty());
    let multi = "use crate::{\n    data::X,\n    cli::Y,\n};\n";
    assert_eq!(upward_imports(&layers, Path::new("models/mod.rs"), multi).len(), 1);
}
