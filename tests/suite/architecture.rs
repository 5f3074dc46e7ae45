//! The house rules of `src/` that the compiler does not keep, kept by reading the source
//! (docs/architecture.md, "Rules"): no import cycle between modules, no file over 800 lines,
//! no function over 150 lines (100 in `calibrate/` and `scenario/`), and TOML spans turned
//! into file:line:field only through `toml_input.rs` (and `error.rs`'s JSON reader).
//!
//! The module graph: each file is a module (`a/mod.rs` is `a`); a path `crate::x::y` or
//! `super::...` outside `#[cfg(test)]` code is an edge to the longest module it names. An
//! edge between two modules counts between the children of their nearest common ancestor
//! that contain them (so `run::engine -> table::schema` is `run -> table`); a module's use of
//! its own descendants or ancestors is not an edge. The graph of every parent's children
//! must be acyclic.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

type Module = Vec<String>;

fn src() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

fn rust_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            rust_files(&path, out);
        } else if path.extension().is_some_and(|e| e == "rs") {
            out.push(path);
        }
    }
}

/// Every source file with its module path and text.
fn modules() -> Vec<(PathBuf, Module, String)> {
    let mut files = Vec::new();
    rust_files(&src(), &mut files);
    files.sort();
    files
        .into_iter()
        .map(|f| {
            let rel = f.strip_prefix(src()).unwrap().with_extension("");
            let mut m: Module = rel
                .iter()
                .map(|s| s.to_string_lossy().into_owned())
                .collect();
            if m.last().is_some_and(|s| s == "mod") || m == ["lib"] || m == ["main"] {
                m.pop();
            }
            let text = std::fs::read_to_string(&f).unwrap();
            (f, m, text)
        })
        .collect()
}

/// The code of a file without its comments and its `#[cfg(test)]` modules (which come last
/// in every file of this crate).
fn code(text: &str) -> String {
    let lines: Vec<&str> = text.lines().collect();
    let end = (1..lines.len())
        .find(|&i| {
            lines[i - 1] == "#[cfg(test)]"
                && ["mod ", "pub(super) mod ", "pub(crate) mod "]
                    .iter()
                    .any(|p| lines[i].starts_with(p))
        })
        .map_or(lines.len(), |i| i - 1);
    lines[..end]
        .iter()
        .map(|l| match l.find("//") {
            Some(i) if !l[..i].contains('"') => &l[..i],
            _ => l,
        })
        .collect::<Vec<_>>()
        .join("\n")
}

fn is_ident(c: char) -> bool {
    c.is_ascii_alphanumeric() || c == '_'
}

/// The module paths a file's code names: `crate::a::b...` and `super::...`, with one level
/// of `{a, b::c}` groups expanded.
fn paths_named(code: &str, me: &Module) -> Vec<Module> {
    let mut out = Vec::new();
    for (start, _) in code
        .match_indices("crate::")
        .chain(code.match_indices("super::"))
    {
        if start > 0 && is_ident(code[..start].chars().last().unwrap()) {
            continue;
        }
        let mut base: Module = if code[start..].starts_with("crate::") {
            Vec::new()
        } else {
            me[..me.len().saturating_sub(1)].to_vec() // `super`: the parent module
        };
        let mut rest = &code[start + "crate::".len()..];
        while let Some(r) = rest.strip_prefix("super::") {
            base.pop();
            rest = r;
        }
        let segments = |s: &str| -> Module {
            let end = s
                .find(|c: char| !(is_ident(c) || c == ':'))
                .unwrap_or(s.len());
            s[..end]
                .split("::")
                .filter(|x| !x.is_empty())
                .map(String::from)
                .collect()
        };
        let head = segments(rest);
        let after = &rest[rest
            .find(|c: char| !(is_ident(c) || c == ':'))
            .unwrap_or(rest.len())..];
        if after.starts_with('{') {
            let group = &after[1..after.find('}').unwrap_or(after.len())];
            for item in group.split(',') {
                let mut p = base.clone();
                p.extend(head.iter().cloned());
                p.extend(segments(item.trim()));
                out.push(p);
            }
        } else {
            let mut p = base;
            p.extend(head);
            out.push(p);
        }
    }
    out
}

#[test]
fn no_import_cycle_between_modules() {
    let mods = modules();
    let known: BTreeSet<Module> = mods.iter().map(|(_, m, _)| m.clone()).collect();
    let mut edges: BTreeMap<Module, BTreeSet<Module>> = BTreeMap::new();
    for (_, me, text) in &mods {
        for mut target in paths_named(&code(text), me) {
            while !target.is_empty() && !known.contains(&target) {
                target.pop();
            }
            let common = me.iter().zip(&target).take_while(|(a, b)| a == b).count();
            if common == me.len() || common == target.len() {
                continue; // an ancestor or a descendant
            }
            edges
                .entry(me[..=common].to_vec())
                .or_default()
                .insert(target[..=common].to_vec());
        }
    }
    // Depth-first search for a back edge.
    fn visit(
        m: &Module,
        edges: &BTreeMap<Module, BTreeSet<Module>>,
        state: &mut BTreeMap<Module, bool>,
        path: &mut Vec<Module>,
    ) -> Option<Vec<Module>> {
        match state.get(m) {
            Some(true) => return None,
            Some(false) => {
                let i = path.iter().position(|p| p == m).unwrap();
                return Some(path[i..].to_vec());
            }
            None => {}
        }
        state.insert(m.clone(), false);
        path.push(m.clone());
        for n in edges.get(m).into_iter().flatten() {
            if let Some(cycle) = visit(n, edges, state, path) {
                return Some(cycle);
            }
        }
        path.pop();
        state.insert(m.clone(), true);
        None
    }
    let mut state = BTreeMap::new();
    for m in edges.keys() {
        if let Some(cycle) = visit(m, &edges, &mut state, &mut Vec::new()) {
            let names: Vec<String> = cycle.iter().map(|m| m.join("::")).collect();
            panic!("import cycle: {}", names.join(" -> "));
        }
    }
    // The check sees edges at all (a parser that found none would pass any tree).
    assert!(edges.len() > 20, "{} modules with edges", edges.len());
}

#[test]
fn no_file_over_800_lines() {
    let long: Vec<String> = modules()
        .iter()
        .filter(|(_, _, text)| text.lines().count() > 800)
        .map(|(f, _, text)| format!("{} ({} lines)", f.display(), text.lines().count()))
        .collect();
    assert!(long.is_empty(), "{long:#?}");
}

/// Each function's length in lines, from its `fn` line to the closing brace at the same
/// indentation (rustfmt's layout).
fn functions(text: &str) -> Vec<(String, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let mut out = Vec::new();
    for (i, line) in lines.iter().enumerate() {
        let trimmed = line.trim_start();
        let indent = &line[..line.len() - trimmed.len()];
        let signature = [
            "fn ",
            "pub fn ",
            "pub(crate) fn ",
            "pub(super) fn ",
            "const fn ",
        ]
        .iter()
        .chain(&["pub const fn ", "pub(crate) const fn ", "unsafe fn "])
        .find_map(|p| trimmed.strip_prefix(p));
        let Some(rest) = signature else { continue };
        if trimmed.ends_with(';') {
            continue; // a trait's declaration
        }
        let name: String = rest.chars().take_while(|&c| is_ident(c)).collect();
        let close = format!("{indent}}}");
        if let Some(end) = lines[i..].iter().position(|l| *l == close) {
            out.push((name, end + 1));
        }
    }
    out
}

#[test]
fn no_function_over_150_lines_nor_over_100_in_calibrate_and_scenario() {
    let mut long = Vec::new();
    for (f, m, text) in modules() {
        let limit = if matches!(
            m.first().map(String::as_str),
            Some("calibrate" | "scenario")
        ) {
            100
        } else {
            150
        };
        for (name, n) in functions(&text) {
            if n > limit {
                long.push(format!(
                    "{}::{name}: {n} lines (limit {limit})",
                    f.display()
                ));
            }
        }
    }
    assert!(long.is_empty(), "{long:#?}");
    // The counter finds functions at all.
    let lib = std::fs::read_to_string(src().join("run/engine.rs")).unwrap();
    assert!(functions(&lib).len() >= 5);
}

#[test]
fn byte_offsets_become_line_and_column_only_in_error_and_toml_input() {
    // `error::line_column` turns a byte offset into line:column; the loaders reach it only
    // through `TomlSource` (toml_input.rs) and `parse_json` (error.rs).
    let offenders: Vec<String> = modules()
        .iter()
        .filter(|(f, _, text)| {
            !(f.ends_with("toml_input.rs") || f.ends_with("error.rs"))
                && code(text).contains("line_column(")
        })
        .map(|(f, _, _)| f.display().to_string())
        .collect();
    assert!(offenders.is_empty(), "{offenders:?}");
}
