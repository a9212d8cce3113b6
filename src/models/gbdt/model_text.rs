//! Checking a LightGBM model text before it reaches the C library: LightGBM's parser
//! trusts its input (`lightgbm3` unwraps a C string, so a NUL byte panics; the tree parser
//! scans for `=` past the end of a line without one; `tree_sizes` offsets and the arrays'
//! lengths are not bounds-checked; a child index pointing back up a tree loops forever in
//! prediction). A model file without its checksum may hold anything, so every text is
//! checked here first and damage is an error saying what is wrong, never a crash.
//!
//! What passes is the shape odegrud's boosters have: one class, numeric splits only (no
//! categorical or linear trees), `max_feature_idx` matching the model's features, every
//! tree's arrays of the length its `num_leaves` gives, children inside the tree and below
//! their parent, split features inside the feature range, and `end of trees` after them.

/// The most leaves a LightGBM tree may have (its own limit on `num_leaves`).
pub const MAX_LEAVES: usize = 131_072;

/// Checks `text` is a model text LightGBM can load safely for a model of `features`
/// features; the error says what is wrong (the caller names the file).
pub fn check_model_text(text: &str, features: usize) -> Result<(), String> {
    if text.is_empty() {
        return Err("the model text is empty".into());
    }
    if let Some(at) = text.bytes().position(|b| b == 0) {
        return Err(format!("the model text holds a NUL byte at byte {at}"));
    }
    // LightGBM's tree parser ends a line at `\r` too and then scans the next for `=`.
    if let Some(at) = text.bytes().position(|b| b == b'\r') {
        return Err(format!("the model text holds a carriage return at byte {at}"));
    }
    if !text.starts_with("tree\n") {
        return Err("the model text does not begin with LightGBM's `tree` line".into());
    }
    let trees_at = text.find("\nTree=").map(|i| i + 1).ok_or("the model text holds no tree (`Tree=0` is missing): it is truncated")?;
    let header = check_header(&text[..trees_at], features)?;
    let end = text[trees_at..]
        .find("\nend of trees\n")
        .map(|i| trees_at + i + 1)
        .ok_or("the model text has no `end of trees` line: it is truncated")?;
    let blocks = tree_blocks(&text[trees_at..end]);
    if let Some(sizes) = &header.tree_sizes {
        let got: Vec<usize> = blocks.iter().map(|b| b.len()).collect();
        if *sizes != got {
            return Err(format!("`tree_sizes` gives {} tree(s) of {sizes:?} bytes, the text holds {} of {got:?}", sizes.len(), got.len()));
        }
    }
    for (i, block) in blocks.iter().enumerate() {
        check_tree(block, i, features).map_err(|e| format!("tree {i}: {e}"))?;
    }
    if text[end..].lines().any(|l| l.trim() == "[linear_tree: 1]") {
        return Err("the model is a linear-tree model, which odegrud never trains".into());
    }
    Ok(())
}

/// What the header gives the rest of the check.
struct Header {
    tree_sizes: Option<Vec<usize>>,
}

/// The lines before the first tree: `key=value` (or a bare key), one class, the features.
fn check_header(header: &str, features: usize) -> Result<Header, String> {
    let mut keys = std::collections::HashMap::new();
    for line in header.lines().filter(|l| !l.is_empty()) {
        let (key, value) = line.split_once('=').unwrap_or((line, ""));
        if value.contains('=') && !matches!(key, "feature_names" | "monotone_constraints") {
            return Err(format!("header line `{}` is not `key=value`", shorten(line)));
        }
        keys.insert(key, value);
    }
    let get = |k: &str| keys.get(k).copied().ok_or_else(|| format!("the header has no `{k}`"));
    if get("num_class")? != "1" || keys.get("num_tree_per_iteration").is_some_and(|v| *v != "1") {
        return Err("the model is not a binary (one-class) model".into());
    }
    get("label_index")?;
    let max_feature: usize = get("max_feature_idx")?.parse().map_err(|_| "`max_feature_idx` is not a number".to_string())?;
    if max_feature + 1 != features {
        return Err(format!("the model reads {} features (`max_feature_idx`), the channels give {features}", max_feature + 1));
    }
    for k in ["feature_names", "feature_infos"] {
        let n = get(k)?.split(' ').count();
        if n != features {
            return Err(format!("`{k}` lists {n} features, the model reads {features}"));
        }
    }
    let tree_sizes = match keys.get("tree_sizes") {
        None => None,
        Some(v) => Some(numbers::<usize>(v, "tree_sizes")?),
    };
    Ok(Header { tree_sizes })
}

/// The text from the first `Tree=` line to `end of trees`, cut before each `Tree=` line.
fn tree_blocks(trees: &str) -> Vec<&str> {
    let mut starts: Vec<usize> = vec![0];
    starts.extend(trees.match_indices("\nTree=").map(|(i, _)| i + 1));
    starts.push(trees.len());
    starts.windows(2).map(|w| &trees[w[0]..w[1]]).collect()
}

/// One tree: `Tree=i`, its `key=value` lines up to a blank line, arrays of the right
/// length, and a structure prediction can walk (children inside and below their parent).
fn check_tree(block: &str, index: usize, features: usize) -> Result<(), String> {
    let mut lines = block.split('\n');
    if lines.next() != Some(format!("Tree={index}").as_str()) {
        return Err(format!("does not begin with `Tree={index}`"));
    }
    let mut keys = std::collections::HashMap::new();
    let mut ended = false;
    for line in lines {
        if line.is_empty() {
            ended = true;
            break;
        }
        let (key, value) = line.split_once('=').ok_or_else(|| format!("line `{}` is not `key=value`", shorten(line)))?;
        keys.insert(key, value);
    }
    if !ended {
        return Err("has no blank line after it".into());
    }
    let get = |k: &str| keys.get(k).copied().ok_or_else(|| format!("has no `{k}`"));
    let leaves: usize = get("num_leaves")?.parse().map_err(|_| "`num_leaves` is not a number".to_string())?;
    if !(1..=MAX_LEAVES).contains(&leaves) {
        return Err(format!("`num_leaves` = {leaves} is not in 1 to {MAX_LEAVES}"));
    }
    if get("num_cat")? != "0" {
        return Err("has categorical splits, which odegrud never trains".into());
    }
    if keys.get("is_linear").is_some_and(|v| *v != "0") {
        return Err("is a linear tree, which odegrud never trains".into());
    }
    let array = |k: &str, n: usize, required: bool| -> Result<Option<Vec<f64>>, String> {
        match keys.get(k) {
            None if required => Err(format!("has no `{k}`")),
            None => Ok(None),
            Some(v) => {
                let values = numbers::<f64>(v, k)?;
                if values.len() != n {
                    return Err(format!("`{k}` has {} values, `num_leaves` = {leaves} needs {n}", values.len()));
                }
                Ok(Some(values))
            }
        }
    };
    array("leaf_value", leaves, true)?;
    array("leaf_weight", leaves, false)?;
    if let Some(v) = keys.get("leaf_count") {
        if numbers::<i64>(v, "leaf_count")?.len() != leaves {
            return Err(format!("`leaf_count` does not have {leaves} values"));
        }
    }
    if leaves == 1 {
        return Ok(());
    }
    let internal = leaves - 1;
    for k in ["threshold", "split_gain", "internal_value", "internal_weight"] {
        array(k, internal, k == "threshold")?;
    }
    let ints = |k: &str, required: bool| -> Result<Option<Vec<i64>>, String> {
        match keys.get(k) {
            None if required => Err(format!("has no `{k}`")),
            None => Ok(None),
            Some(v) => {
                let values = numbers::<i64>(v, k)?;
                if values.len() != internal {
                    return Err(format!("`{k}` has {} values, `num_leaves` = {leaves} needs {internal}", values.len()));
                }
                Ok(Some(values))
            }
        }
    };
    ints("internal_count", false)?;
    let split_feature = ints("split_feature", true)?.expect("required");
    if let Some(f) = split_feature.iter().find(|&&f| f < 0 || f as usize >= features) {
        return Err(format!("splits on feature {f}, the model reads features 0 to {}", features - 1));
    }
    if let Some(d) = ints("decision_type", false)?.and_then(|d| d.into_iter().find(|&d| !(0..=127).contains(&d) || d & 1 == 1)) {
        return Err(format!("has decision type {d}, not a numeric split"));
    }
    for side in ["left_child", "right_child"] {
        let children = ints(side, true)?.expect("required");
        for (node, &child) in children.iter().enumerate() {
            let inside = if child >= 0 { child as usize > node && (child as usize) < internal } else { ((!child) as usize) < leaves };
            if !inside {
                return Err(format!("node {node}'s `{side}` is {child}, outside the tree or above the node"));
            }
        }
    }
    Ok(())
}

/// Space-separated numbers of `key`'s value.
fn numbers<T: std::str::FromStr>(value: &str, key: &str) -> Result<Vec<T>, String> {
    value
        .split(' ')
        .map(|s| s.parse::<T>().map_err(|_| format!("`{key}` holds `{}`, not a number", shorten(s))))
        .collect()
}

/// A line cut to 60 characters, for messages.
fn shorten(s: &str) -> String {
    let cut: String = s.chars().take(60).collect();
    if cut.len() < s.len() {
        format!("{cut}...")
    } else {
        cut
    }
}
