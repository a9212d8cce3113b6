//! The docs hold: every relative link and `#anchor` in README.md, docs/ and experiments/
//! resolves (anchors as GitHub makes them from headings), every `odegrud SUBCOMMAND` and
//! every `--flag` they write exists in the command line (read from clap's own parser,
//! `odegrud::cli::Cli`), every `scripts/...` or `experiments/...` path they name exists
//! (and, when it is a program, is executable), and README.md stays a front door of at most
//! [`README_MAX_LINES`] lines. Each check is a function of the text, tested below on a
//! broken example, so the test shows what it catches.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

use clap::CommandFactory;
use odegrud::cli::Cli;

/// The front door's budget (issue 37): what a newcomer reads in five minutes.
const README_MAX_LINES: usize = 250;

fn repo_root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The subcommands and their long flags (`--help` and `--version` count everywhere).
struct CliFlags {
    by_command: BTreeMap<String, BTreeSet<String>>,
}

impl CliFlags {
    fn of_odegrud() -> CliFlags {
        let mut cli = Cli::command();
        cli.build();
        let global: BTreeSet<String> = long_flags(&cli).into_iter().chain(["help".to_string(), "version".to_string()]).collect();
        let by_command = cli
            .get_subcommands()
            .map(|sub| (sub.get_name().to_string(), long_flags(sub).into_iter().chain(global.iter().cloned()).collect()))
            .collect();
        CliFlags { by_command }
    }

    fn anywhere(&self, flag: &str) -> bool {
        self.by_command.values().any(|f| f.contains(flag))
    }
}

fn long_flags(cmd: &clap::Command) -> Vec<String> {
    cmd.get_arguments().flat_map(|a| a.get_long().into_iter().map(str::to_string).chain(a.get_all_aliases().unwrap_or_default().into_iter().map(str::to_string))).collect()
}

/// One markdown file's lines, with whether each is inside a fenced code block.
fn lines_with_fences(text: &str) -> Vec<(usize, &str, bool)> {
    let mut in_fence = false;
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim_start().starts_with("```") {
            in_fence = !in_fence;
            continue;
        }
        out.push((i + 1, line, in_fence));
    }
    out
}

/// The inline code spans of a prose line (single backticks).
fn code_spans(line: &str) -> Vec<&str> {
    line.split('`').enumerate().filter(|(i, _)| i % 2 == 1).map(|(_, s)| s).collect()
}

/// GitHub's anchor of a heading: lower case, letters, digits, `-` and `_` kept, spaces to `-`,
/// the rest dropped (links reduced to their text first).
fn github_slug(heading: &str) -> String {
    let mut text = String::new();
    let mut rest = heading;
    while let Some(open) = rest.find('[') {
        let Some(close) = rest[open..].find("](").map(|c| open + c) else { break };
        let Some(end) = rest[close..].find(')').map(|e| close + e) else { break };
        text.push_str(&rest[..open]);
        text.push_str(&rest[open + 1..close]);
        rest = &rest[end + 1..];
    }
    text.push_str(rest);
    text.trim()
        .to_lowercase()
        .chars()
        .filter_map(|c| match c {
            ' ' => Some('-'),
            c if c.is_alphanumeric() || c == '-' || c == '_' => Some(c),
            _ => None,
        })
        .collect()
}

/// Every anchor a markdown text's headings make, duplicates numbered as GitHub numbers them.
fn anchors(text: &str) -> BTreeSet<String> {
    let mut seen: BTreeMap<String, usize> = BTreeMap::new();
    let mut out = BTreeSet::new();
    for (_, line, in_fence) in lines_with_fences(text) {
        let hashes = line.chars().take_while(|&c| c == '#').count();
        if in_fence || hashes == 0 || hashes > 6 || !line[hashes..].starts_with(' ') {
            continue;
        }
        let slug = github_slug(&line[hashes..]);
        let n = seen.entry(slug.clone()).or_insert(0);
        out.insert(if *n == 0 { slug.clone() } else { format!("{slug}-{n}") });
        *n += 1;
    }
    out
}

/// The link targets `](target)` of a prose line outside its code spans.
fn link_targets(line: &str) -> Vec<String> {
    let mut out = Vec::new();
    for (i, part) in line.split('`').enumerate() {
        if i % 2 == 1 {
            continue;
        }
        let mut rest = part;
        while let Some(start) = rest.find("](") {
            let after = &rest[start + 2..];
            let Some(end) = after.find(')') else { break };
            out.push(after[..end].trim().to_string());
            rest = &after[end..];
        }
    }
    out
}

/// The broken relative links of `text` (the markdown file at `path`, relative to `root`).
fn broken_links(root: &Path, path: &Path, text: &str) -> Vec<String> {
    let mut errors = Vec::new();
    let dir = path.parent().unwrap_or(Path::new(""));
    for (n, line, in_fence) in lines_with_fences(text) {
        if in_fence {
            continue;
        }
        for target in link_targets(line) {
            if target.contains("://") || target.starts_with("mailto:") || target.is_empty() {
                continue;
            }
            let (file, anchor) = match target.split_once('#') {
                Some((f, a)) => (f, Some(a)),
                None => (target.as_str(), None),
            };
            let resolved = if file.is_empty() { path.to_path_buf() } else { dir.join(file) };
            let on_disk = root.join(&resolved);
            let place = format!("{}:{n}", path.display());
            if !file.is_empty() && !on_disk.exists() {
                errors.push(format!("{place}: the link `{target}` points at {}, which does not exist", resolved.display()));
                continue;
            }
            if let Some(anchor) = anchor {
                let heads = if file.is_empty() { anchors(text) } else { anchors(&std::fs::read_to_string(&on_disk).unwrap_or_default()) };
                if !heads.contains(anchor) {
                    errors.push(format!("{place}: the link `{target}` names #{anchor}, which no heading of {} makes", resolved.display()));
                }
            }
        }
    }
    errors
}

/// The pieces of code a markdown text shows: each fenced line and each inline span, with its line.
fn code_pieces(text: &str) -> Vec<(usize, String)> {
    let mut out = Vec::new();
    for (n, line, in_fence) in lines_with_fences(text) {
        if in_fence {
            // A shell comment is prose.
            let code = line.split(" # ").next().unwrap_or("");
            let code = if code.trim_start().starts_with('#') { "" } else { code };
            out.push((n, code.to_string()));
        } else {
            out.extend(code_spans(line).into_iter().map(|s| (n, s.to_string())));
        }
    }
    out
}

/// The words of a piece of code, `;`, `&&` and ` | ` separating commands.
fn commands(piece: &str) -> Vec<Vec<&str>> {
    piece.split(';').flat_map(|c| c.split("&&")).flat_map(|c| c.split(" | ")).map(|c| c.split_whitespace().collect()).collect()
}

/// The long flags in a word (`--set`, `[--fold`, `--trial K --rung R|--summarize`).
fn flags_in(word: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = word;
    while let Some(i) = rest.find("--") {
        let name: String = rest[i + 2..].chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '-').collect();
        let before_ok = i == 0 || !rest[..i].ends_with(|c: char| c.is_ascii_alphanumeric() || c == '-');
        if before_ok && name.starts_with(|c: char| c.is_ascii_lowercase()) {
            out.push(name.trim_end_matches('-').to_string());
        }
        rest = &rest[i + 2 + name.len()..];
    }
    out
}

/// The subcommands and flags a markdown text writes that the command line does not have.
/// A command is `odegrud SUB ...` (or `target/release/odegrud SUB ...`), or a code span that
/// starts with a subcommand's name (`evaluate --predictions FILE.csv`): its flags must be
/// that subcommand's. A span of flags alone (`--resume`) must be a flag of some subcommand;
/// the flags of other programs (`cargo test --test suite`, `scripts/study.sh --list`) are theirs.
fn unknown_commands_and_flags(cli: &CliFlags, path: &Path, text: &str) -> Vec<String> {
    let mut errors = Vec::new();
    for (n, piece) in code_pieces(text) {
        for words in commands(&piece) {
            let words: Vec<&str> = words.into_iter().skip_while(|w| w.contains('=') && !w.starts_with('-')).collect();
            let Some(&first) = words.first() else { continue };
            let place = format!("{}:{n}", path.display());
            let at = words.iter().position(|w| *w == "odegrud" || w.ends_with("/odegrud"));
            let (sub, flags_from) = if let Some(at) = at {
                match words.get(at + 1) {
                    Some(sub) if sub.starts_with(|c: char| c.is_ascii_lowercase()) => (Some(sub.trim_end_matches([':', ',', '.', ')'])), at + 2),
                    _ => (None, at + 1),
                }
            } else if cli.by_command.contains_key(first) && words.len() > 1 && words[1].starts_with("--") {
                (Some(first), 1)
            } else if first.starts_with("--") {
                (None, 0)
            } else {
                continue;
            };
            if let Some(sub) = sub {
                if !cli.by_command.contains_key(sub) {
                    errors.push(format!("{place}: `odegrud {sub}` is no subcommand (odegrud --help lists {})", cli.by_command.keys().cloned().collect::<Vec<_>>().join(", ")));
                    continue;
                }
            }
            for flag in words[flags_from..].iter().flat_map(|w| flags_in(w)) {
                match sub {
                    Some(sub) if !cli.by_command[sub].contains(&flag) => errors.push(format!("{place}: `odegrud {sub}` has no --{flag} (see odegrud {sub} --help)")),
                    None if !cli.anywhere(&flag) => errors.push(format!("{place}: no odegrud subcommand has --{flag}")),
                    _ => {}
                }
            }
        }
    }
    errors
}

/// The `scripts/...` and `experiments/...` paths a text names that are missing, or are
/// programs (a `#!` line) without the executable bit.
fn missing_scripts(root: &Path, path: &Path, text: &str) -> Vec<String> {
    let mut errors = Vec::new();
    for (n, line) in text.lines().enumerate() {
        for prefix in ["scripts/", "experiments/"] {
            let mut rest = line;
            while let Some(i) = rest.find(prefix) {
                let before = &rest[..i];
                // Globs and brace lists (`results/x_*.md`, `{a,b}.md`) are taken whole, then skipped.
                let tail: String = rest[i..].chars().take_while(|c| c.is_ascii_alphanumeric() || "_./-*{},".contains(*c)).collect();
                rest = &rest[i + tail.len()..];
                // `../scripts/` is a relative link (checked as a link); `my/scripts/` is not ours.
                if before.ends_with(|c: char| c.is_ascii_alphanumeric() || c == '/' || c == '.' || c == '_') {
                    continue;
                }
                let named = tail.trim_end_matches(['.', '/', ',']);
                if named.len() <= prefix.len() || named.contains(['*', '{']) || is_placeholder(named) {
                    continue;
                }
                let file = root.join(named);
                if !file.exists() {
                    errors.push(format!("{}:{}: {named} does not exist", path.display(), n + 1));
                } else if file.is_file() && is_program(&file) && !is_executable(&file) {
                    errors.push(format!("{}:{}: {named} is a program but not executable (chmod +x)", path.display(), n + 1));
                }
            }
        }
    }
    errors
}

/// A usage pattern such as `experiments/blend_ceiling/ESTIMATE_PROBLEM.md` (a capitalised word
/// stands for what the user puts there).
fn is_placeholder(named: &str) -> bool {
    named.split(|c: char| !c.is_ascii_alphabetic()).any(|w| w.len() >= 3 && w != "README" && w.chars().all(|c| c.is_ascii_uppercase()))
}

fn is_program(file: &Path) -> bool {
    std::fs::read(file).map(|b| b.starts_with(b"#!")).unwrap_or(false)
}

fn is_executable(file: &Path) -> bool {
    use std::os::unix::fs::PermissionsExt;
    std::fs::metadata(file).map(|m| m.permissions().mode() & 0o111 != 0).unwrap_or(false)
}

/// README.md, every markdown file under docs/ and experiments/, relative to the root.
fn doc_files(root: &Path) -> Vec<PathBuf> {
    fn walk(root: &Path, dir: &Path, out: &mut Vec<PathBuf>) {
        let Ok(entries) = std::fs::read_dir(root.join(dir)) else { return };
        for e in entries.flatten() {
            let rel = dir.join(e.file_name());
            if e.path().is_dir() {
                walk(root, &rel, out);
            } else if rel.extension().is_some_and(|x| x == "md") {
                out.push(rel);
            }
        }
    }
    let mut out = vec![PathBuf::from("README.md")];
    walk(root, Path::new("docs"), &mut out);
    walk(root, Path::new("experiments"), &mut out);
    out.sort();
    out
}

#[test]
fn every_link_command_flag_and_script_the_docs_name_exists() {
    let root = repo_root();
    let cli = CliFlags::of_odegrud();
    let mut errors = Vec::new();
    let files = doc_files(&root);
    assert!(files.iter().any(|f| f.starts_with("docs")) && files.iter().any(|f| f.starts_with("experiments")), "{files:?}");
    for path in &files {
        let text = std::fs::read_to_string(root.join(path)).unwrap();
        errors.extend(broken_links(&root, path, &text));
        errors.extend(unknown_commands_and_flags(&cli, path, &text));
        errors.extend(missing_scripts(&root, path, &text));
    }
    assert!(errors.is_empty(), "{} problem(s) in the docs:\n{}", errors.len(), errors.join("\n"));
}

#[test]
fn the_readme_is_a_front_door() {
    let lines = std::fs::read_to_string(repo_root().join("README.md")).unwrap().lines().count();
    assert!(lines <= README_MAX_LINES, "README.md has {lines} lines, at most {README_MAX_LINES}: move the detail into docs/");
}

#[test]
fn the_checks_catch_a_broken_link_an_unknown_command_or_flag_and_a_missing_script() {
    let root = repo_root();
    let cli = CliFlags::of_odegrud();
    let page = Path::new("docs/page.md");
    // Good text passes every check.
    let good = "# Title\n\n## Two words\n\nSee [the index](README.md), [a heading](#two-words), [ode](ode.md#step-policy-of-the-fixed-step-methods), \
                [out](https://example.org).\n\n```sh\nodegrud train --config C --resume   # --not-a-flag in a comment\ncargo test --test suite\n```\n\
                `--records`, `evaluate --predictions F.csv`, `scripts/reproduce.sh mortality grud`.\n";
    assert_eq!(broken_links(&root, page, good), Vec::<String>::new());
    assert_eq!(unknown_commands_and_flags(&cli, page, good), Vec::<String>::new());
    assert_eq!(missing_scripts(&root, page, good), Vec::<String>::new());

    let broken = broken_links(&root, page, "[x](nowhere.md) [y](#no-such-heading) [z](ode.md#no-such-heading)\n");
    assert_eq!(broken.len(), 3, "{broken:?}");
    assert!(broken[0].contains("docs/page.md:1") && broken[0].contains("nowhere.md"), "{broken:?}");

    let unknown = unknown_commands_and_flags(&cli, page, "`odegrud frobnicate --x`\n\n```sh\nodegrud train --config C --no-such-flag\n```\n`--bogus`\n");
    assert_eq!(unknown.len(), 3, "{unknown:?}");
    assert!(unknown[0].contains("frobnicate") && unknown[1].contains("--no-such-flag") && unknown[2].contains("--bogus"), "{unknown:?}");
    // A flag of another subcommand is not this one's.
    assert_eq!(unknown_commands_and_flags(&cli, page, "`odegrud prepare --resume`\n").len(), 1);

    let missing = missing_scripts(&root, page, "Run `scripts/no_such_script.sh` or experiments/nothing/here.sh.\n");
    assert_eq!(missing.len(), 2, "{missing:?}");
    assert!(missing[0].contains("scripts/no_such_script.sh"), "{missing:?}");
}

#[test]
fn anchors_are_githubs() {
    assert_eq!(github_slug(" Adjoint gradients (`adjoint: true`)"), "adjoint-gradients-adjoint-true");
    assert_eq!(github_slug(" The full picture: gradient-boosted trees beat every sequence model here"), "the-full-picture-gradient-boosted-trees-beat-every-sequence-model-here");
    assert_eq!(github_slug(" Witnesses: which rows a code change really touched"), "witnesses-which-rows-a-code-change-really-touched");
    let heads = anchors("# A\n## A\n```\n# not a heading\n```\n### [Linked](x.md) text\n");
    assert_eq!(heads, ["a", "a-1", "linked-text"].into_iter().map(String::from).collect());
}
