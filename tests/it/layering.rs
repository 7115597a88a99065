//! The dependency rule of ARCHITECTURE.md, enforced: every `crate::<module>` a library file uses
//! (outside its `#[cfg(test)]` items and comments) must be on a lower floor than the file's own
//! top-level module. Tests may use anything (e.g. the sample generator).

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

/// The floors, lowest first; a module may import only modules of lower floors.
const FLOORS: &[&[&str]] = &[
    // pure values, no I/O policy
    &["types", "settings", "atomic", "series", "signal", "stats", "paper", "real"],
    // bytes <-> TimeSeries
    &["readers", "parquet_io"],
    // plain column tables (Parquet, CSV, Markdown)
    &["tables"],
    // the immutable Model
    &["model"],
    // algorithms over (Model, Data)
    &["dynamics"],
    // subject models and the measurement algorithms over TimeSeries
    &["anthro", "preprocess", "ik", "kinetics", "cycles"],
    // forward simulation; functional calibration (anthro + ik)
    &["sim", "calibration"],
    // searches and simulated-vs-measured metrics
    &["optim", "validation"],
    // the reports' building blocks
    &["report"],
    // the sample generator (nothing below it uses it)
    &["synth"],
    // pipeline.toml: composes the sections the modules above define
    &["config"],
    // thin stages: resolve paths, read, call, write, declare outputs
    &["stages"],
    // the binary's tools and benchmarks
    &["bench", "inspect", "dynamics_cli"],
    // the command line
    &["cli"],
];

fn floor(module: &str) -> Option<usize> {
    FLOORS.iter().position(|f| f.contains(&module))
}

/// The source with comments and `#[cfg(test)]` items removed (line based: a `#[cfg(test)]`
/// line drops the item after it, up to its closing brace at the same indentation, or the line
/// itself for a one-line item).
fn library_code(src: &str) -> String {
    let lines: Vec<&str> = src.lines().collect();
    let mut out = String::new();
    let mut i = 0;
    while i < lines.len() {
        let l = lines[i];
        let t = l.trim_start();
        if t.starts_with("#[cfg(test)]") {
            let indent = l.len() - t.len();
            i += 1;
            // Attributes of the item.
            while i < lines.len() && lines[i].trim_start().starts_with("#[") {
                i += 1;
            }
            if i < lines.len() && lines[i].trim_end().ends_with('{') {
                let close = format!("{}}}", " ".repeat(indent));
                while i < lines.len() && lines[i].trim_end() != close {
                    i += 1;
                }
            }
            i += 1;
            continue;
        }
        if !t.starts_with("//") {
            out.push_str(l.split(" //").next().unwrap_or(l));
            out.push('\n');
        }
        i += 1;
    }
    out
}

/// The top-level modules a piece of code names as `crate::<module>` (also inside
/// `use crate::{a::b, c}` groups).
fn crate_refs(code: &str) -> BTreeSet<String> {
    let mut out = BTreeSet::new();
    let mut rest = code;
    while let Some(p) = rest.find("crate::") {
        let after = &rest[p + "crate::".len()..];
        if let Some(group) = after.strip_prefix('{') {
            // Top-level names of the group: at brace depth 0, the first segment of each item.
            let mut depth = 0;
            let mut item = String::new();
            for c in group.chars() {
                match c {
                    '{' => depth += 1,
                    '}' if depth == 0 => break,
                    '}' => depth -= 1,
                    ',' if depth == 0 => {
                        out.extend(first_segment(&item));
                        item.clear();
                        continue;
                    }
                    _ => {}
                }
                if depth == 0 {
                    item.push(c);
                }
            }
            out.extend(first_segment(&item));
        } else {
            out.extend(first_segment(after));
        }
        rest = after;
    }
    out
}

fn first_segment(s: &str) -> Option<String> {
    let name: String = s.trim_start().chars().take_while(|c| c.is_ascii_alphanumeric() || *c == '_').collect();
    (!name.is_empty() && name != "self").then_some(name)
}

/// (file, its module, a module it must not use).
fn violations_in(file: &str, module: &str, src: &str) -> Vec<(String, String, String)> {
    let Some(own) = floor(module) else {
        return vec![(file.into(), module.into(), "(module missing from FLOORS)".into())];
    };
    crate_refs(&library_code(src))
        .into_iter()
        .filter(|m| m != module)
        .filter(|m| floor(m).is_none_or(|f| f >= own))
        .map(|m| (file.to_string(), module.to_string(), m))
        .collect()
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

#[test]
fn every_module_imports_only_lower_floors() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let mut files = Vec::new();
    rust_files(&src, &mut files);
    files.sort();
    let mut bad = Vec::new();
    let mut seen = BTreeSet::new();
    for f in &files {
        let rel = f.strip_prefix(&src).unwrap();
        let module = rel.components().next().unwrap().as_os_str().to_string_lossy().trim_end_matches(".rs").to_string();
        if module == "lib" || module == "main" {
            continue;
        }
        seen.insert(module.clone());
        let text = std::fs::read_to_string(f).unwrap();
        bad.extend(violations_in(&rel.display().to_string(), &module, &text));
    }
    assert!(seen.len() > 20, "only {} modules found under {}", seen.len(), src.display());
    let listed: BTreeSet<String> = FLOORS.iter().flat_map(|f| f.iter().map(|m| m.to_string())).collect();
    assert_eq!(seen, listed, "the modules under src/ and the floors of this test differ");
    let text: Vec<String> = bad.iter().map(|(f, m, u)| format!("{f} (module {m}) uses crate::{u}")).collect();
    assert!(bad.is_empty(), "imports against the layering (ARCHITECTURE.md):\n{}", text.join("\n"));
}

/// The checker itself: a forbidden import is found in every form it can take, comments and
/// test code are not counted.
#[test]
fn the_checker_finds_forbidden_imports() {
    let cases = [
        ("use crate::stages::StageCtx;\n", true),
        ("use crate::{dynamics::Data, stages::outputs};\n", true),
        ("use crate::{\n    dynamics::{Data, rnea},\n    synth,\n};\n", true),
        ("fn f() { let _ = crate::config::Config::default(); }\n", true),
        ("use crate::{dynamics::Data, model::Model};\n", false),
        ("//! See [`crate::stages`].\nuse crate::model::Model;\n", false),
        ("use crate::model::Model;\n#[cfg(test)]\nmod tests {\n    use crate::synth;\n}\n", false),
        ("use crate::model::Model; // crate::stages in a comment\n", false),
    ];
    for (src, forbidden) in cases {
        let v = violations_in("sim/x.rs", "sim", src);
        assert_eq!(!v.is_empty(), forbidden, "{src:?}: {v:?}");
    }
    // Same floor is forbidden too.
    assert!(!violations_in("ik/x.rs", "ik", "use crate::kinetics::IdConfig;\n").is_empty());
}
