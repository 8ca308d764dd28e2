//! The import graph obeys the layers (the README's Conventions): `env -> exact -> data, tasks -> contract,
//! numerics -> learn, infer -> score -> lab`. Each rule scans the sources of a layer (every
//! line, comments and doc links included) for paths into a layer it must not reach:
//!
//! * the families (`src/learn/`) never import an inference phase (`crate::infer`);
//! * the inference phases (`src/infer/`) never import a family (`crate::learn`): what they
//!   share with a family lives in the contract or the numerics;
//! * a family never imports another family (`crate::learn::<other>`, `super::<other>`):
//!   shared helpers live in a lower layer;
//! * the contract (`src/contract.rs`) and the shared numerics (`src/numerics/`) import neither
//!   the families, nor the phases, nor the registry, the scores or the lab (they may use the
//!   profile's serde helpers and `FromParams`: `src/profile.rs` imports only the error, the
//!   params checks and `io`);
//! * nothing below the lab (every source outside `src/lab/` and `src/main.rs`) imports the lab;
//! * no import circle: the graph of modules (one node per file, `crate::` and `super::` paths
//!   in code, doc comments left out since a doc link is not an import) has no cycle. Every file is
//!   a node, the lab's submodules included.

use std::path::{Path, PathBuf};

/// `(path, text)` of every `.rs` file under `dir` (recursively), or of `dir` itself if it is a
/// file.
fn sources(dir: &str) -> Vec<(String, String)> {
    fn walk(p: &Path, out: &mut Vec<PathBuf>) {
        if p.is_dir() {
            for e in std::fs::read_dir(p).unwrap() {
                walk(&e.unwrap().path(), out);
            }
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p.to_path_buf());
        }
    }
    let mut paths = Vec::new();
    walk(Path::new(dir), &mut paths);
    paths.sort();
    assert!(!paths.is_empty(), "{dir}: no sources");
    paths
        .into_iter()
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap();
            (p.display().to_string(), text)
        })
        .collect()
}

/// Whether `line` contains the path `f` as a whole (not as the prefix of a longer name:
/// `crate::learn::psm` does not match `crate::learn::psm_exact`).
fn mentions(line: &str, f: &str) -> bool {
    line.match_indices(f).any(|(i, _)| {
        !line[i + f.len()..]
            .chars()
            .next()
            .is_some_and(|c| c.is_ascii_alphanumeric() || c == '_')
    })
}

/// Lines of `files` mentioning any of `forbidden`, as `path:line: text`.
fn offending(files: &[(String, String)], forbidden: &[String]) -> Vec<String> {
    let mut bad = Vec::new();
    for (path, text) in files {
        for (i, line) in text.lines().enumerate() {
            for f in forbidden {
                if mentions(line, f) {
                    bad.push(format!("{path}:{}: {}", i + 1, line.trim()));
                }
            }
        }
    }
    bad
}

fn upward(dir: &str, forbidden: &[&str]) -> Vec<String> {
    let forbidden: Vec<String> = forbidden.iter().map(|s| s.to_string()).collect();
    offending(&sources(dir), &forbidden)
}

/// The family modules declared in `src/learn/mod.rs`.
fn families() -> Vec<String> {
    let text = std::fs::read_to_string("src/learn/mod.rs").unwrap();
    let fams: Vec<String> = text
        .lines()
        .filter_map(|l| l.trim().strip_prefix("pub mod "))
        .map(|l| l.trim_end_matches(';').to_string())
        .collect();
    assert!(fams.len() >= 10, "src/learn/mod.rs: families not found");
    fams
}

#[test]
fn learn_mod_holds_only_the_family_modules() {
    let text = std::fs::read_to_string("src/learn/mod.rs").unwrap();
    let code: Vec<&str> = text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with("//"))
        .collect();
    for l in &code {
        assert!(
            l.starts_with("pub mod ") && l.ends_with(';'),
            "src/learn/mod.rs holds more than family modules: {l}"
        );
    }
    for f in families() {
        assert!(
            Path::new(&format!("src/learn/{f}.rs")).exists(),
            "learn::{f}: no src/learn/{f}.rs"
        );
    }
}

#[test]
fn families_never_import_inference_phases() {
    let bad = upward("src/learn", &["crate::infer"]);
    assert!(bad.is_empty(), "learn imports infer:\n{}", bad.join("\n"));
}

#[test]
fn inference_phases_never_import_a_family() {
    let bad = upward("src/infer", &["crate::learn"]);
    assert!(
        bad.is_empty(),
        "infer imports a family:\n{}",
        bad.join("\n")
    );
}

#[test]
fn families_never_import_each_other() {
    let fams = families();
    let mut bad = Vec::new();
    for f in &fams {
        let file = format!("src/learn/{f}.rs");
        let text = std::fs::read_to_string(&file).unwrap();
        let mut forbidden: Vec<String> = fams
            .iter()
            .filter(|g| *g != f)
            .flat_map(|g| [format!("crate::learn::{g}"), format!("super::{g}")])
            .collect();
        // `crate::learn` alone (e.g. `use crate::learn;` then `learn::<other>::..`).
        forbidden.push("crate::learn;".into());
        forbidden.push("crate::learn::{".into());
        bad.extend(offending(&[(file, text)], &forbidden));
    }
    assert!(
        bad.is_empty(),
        "a family imports another family:\n{}",
        bad.join("\n")
    );
}

/// The layers above the contract and the shared numerics: the families, the phases, the
/// registry, scoring and the lab.
const UPPER_LAYERS: [&str; 5] = [
    "crate::learn",
    "crate::infer",
    "crate::lab",
    "crate::registry",
    "crate::score",
];

#[test]
fn shared_numerics_import_no_upper_layer() {
    let bad = upward("src/numerics", &UPPER_LAYERS);
    assert!(
        bad.is_empty(),
        "numerics imports upward:\n{}",
        bad.join("\n")
    );
}

#[test]
fn contract_imports_no_upper_layer() {
    let bad = upward("src/contract.rs", &UPPER_LAYERS);
    assert!(
        bad.is_empty(),
        "contract imports upward:\n{}",
        bad.join("\n")
    );
}

#[test]
fn nothing_below_the_lab_imports_the_lab() {
    let files: Vec<(String, String)> = sources("src")
        .into_iter()
        .filter(|(p, _)| {
            let p = Path::new(p);
            !p.starts_with("src/lab") && p != Path::new("src/main.rs")
        })
        .collect();
    assert!(files.iter().any(|(p, _)| p.ends_with("registry.rs")));
    let bad = offending(&files, &["crate::lab".to_string()]);
    assert!(
        bad.is_empty(),
        "a module below the lab imports it:\n{}",
        bad.join("\n")
    );
}

/// The rules above catch what they are meant to catch (a scan that never matches proves
/// nothing).
#[test]
fn the_scans_see_real_imports() {
    let fams = families();
    assert!(fams.iter().any(|f| f == "fb") && fams.iter().any(|f| f == "diayn"));
    let probe = vec![(
        "probe.rs".to_string(),
        "use crate::learn::diayn::{all_cells, to_f64};\nuse super::fb::ForwardNet;\n".to_string(),
    )];
    let forbidden = vec!["crate::learn::diayn".to_string(), "super::fb".to_string()];
    assert_eq!(offending(&probe, &forbidden).len(), 2);
    assert!(!mentions(
        "use crate::learn::psm_exact;",
        "crate::learn::psm"
    ));
    assert!(mentions(
        "use crate::learn::psm::PsmRep;",
        "crate::learn::psm"
    ));
    assert!(!upward("src/lab", &["crate::registry"]).is_empty());
}

/// Profiles sit at the contract's level: `src/profile.rs` (the TOML sections, `FromParams`,
/// the `Option` serde helper) imports nothing of the crate but the error type, the params
/// checks and `io`, so the families' params types, the numerics and the contract may use it.
#[test]
fn profiles_import_only_the_error_type() {
    let mut upper = UPPER_LAYERS.to_vec();
    upper.extend(["crate::numerics", "crate::contract", "crate::exact"]);
    let bad = upward("src/profile.rs", &upper);
    assert!(
        bad.is_empty(),
        "profile imports upward:\n{}",
        bad.join("\n")
    );
}

/// The module path of a source file (`src/a/b.rs` is `a::b`, `src/a/mod.rs` is `a`); `None`
/// for the crate root and `main.rs`.
fn module_of(path: &str) -> Option<String> {
    let rel = path.strip_prefix("src/")?.strip_suffix(".rs")?;
    let rel = rel.strip_suffix("/mod").unwrap_or(rel);
    if rel == "lib" || rel == "main" {
        return None;
    }
    Some(rel.replace('/', "::"))
}

/// The path segments that follow `at` in `code` (`a::b::{c, d::e}` gives `a::b::c` and
/// `a::b::d::e`).
fn paths_after(code: &str, at: &str) -> Vec<String> {
    fn read(code: &str, i: usize, prefix: &str, out: &mut Vec<String>) {
        let b = code.as_bytes();
        let mut j = i;
        while j < b.len() && (b[j].is_ascii_alphanumeric() || b[j] == b'_' || b[j] == b':') {
            j += 1;
        }
        let head = format!("{prefix}{}", &code[i..j]);
        if j < b.len() && b[j] == b'{' && head.ends_with("::") {
            // Split the braces at depth 0 and read each item under `head`.
            let (mut depth, mut start) = (0, j + 1);
            for k in j..b.len() {
                match b[k] {
                    b'{' => depth += 1,
                    b'}' | b',' if depth == 1 => {
                        let raw = &code[start..k];
                        let item = raw.trim_start();
                        if !item.is_empty() && !item.starts_with("self") {
                            read(code, start + raw.len() - item.len(), &head, out);
                        }
                        start = k + 1;
                        if b[k] == b'}' {
                            break;
                        }
                    }
                    b'}' => depth -= 1,
                    _ => {}
                }
            }
        } else {
            out.push(head.trim_end_matches(':').to_string());
        }
    }
    let mut out = Vec::new();
    for (i, _) in code.match_indices(at) {
        let before = code[..i].chars().next_back();
        if before.is_some_and(|c| c.is_ascii_alphanumeric() || c == '_' || c == ':') {
            continue;
        }
        read(code, i + at.len(), "", &mut out);
    }
    out
}

/// The module graph: for each module, the modules it imports (`crate::` and `super::` paths
/// in code, resolved to the longest module prefix; parents and children left out).
fn import_graph(files: &[(String, String)]) -> std::collections::BTreeMap<String, Vec<String>> {
    use std::collections::{BTreeMap, BTreeSet};
    let mods: BTreeSet<String> = files.iter().filter_map(|(p, _)| module_of(p)).collect();
    let resolve = |path: &str| -> Option<String> {
        let parts: Vec<&str> = path.split("::").collect();
        (1..=parts.len()).rev().find_map(|k| {
            let m = parts[..k].join("::");
            mods.contains(&m).then_some(m)
        })
    };
    let related = |a: &str, b: &str| {
        a == b || a.starts_with(&format!("{b}::")) || b.starts_with(&format!("{a}::"))
    };
    let mut graph: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for (path, text) in files {
        let Some(m) = module_of(path) else { continue };
        let code: String = text
            .lines()
            .map(|l| l.split("//").next().unwrap_or(""))
            .collect::<Vec<_>>()
            .join("\n");
        // `super` of `a::b` (file `a/b.rs`) is `a`; of `a` (file `a/mod.rs` or `a.rs`), the root.
        let file_mod = path
            .strip_prefix("src/")
            .and_then(|r| r.strip_suffix(".rs"))
            .map(|r| r.strip_suffix("/mod").unwrap_or(r).replace('/', "::"))
            .unwrap_or_default();
        let parent = file_mod.rsplit_once("::").map(|(p, _)| p.to_string());
        let mut targets: Vec<String> = paths_after(&code, "crate::");
        for p in paths_after(&code, "super::") {
            // `super::super::x` climbs once more per `super`.
            let (mut base, mut rest) = (parent.clone(), p.as_str());
            while let Some(r) = rest.strip_prefix("super::") {
                base = base.and_then(|b| b.rsplit_once("::").map(|(q, _)| q.to_string()));
                rest = r;
            }
            targets.push(match base {
                Some(b) => format!("{b}::{rest}"),
                None => rest.to_string(),
            });
        }
        let entry = graph.entry(m.clone()).or_default();
        for t in targets {
            if let Some(r) = resolve(&t)
                && !related(&m, &r)
            {
                entry.insert(r);
            }
        }
    }
    graph
        .into_iter()
        .map(|(k, v)| (k, v.into_iter().collect()))
        .collect()
}

/// A cycle of `graph`, as the modules along it, if there is one.
fn find_cycle(graph: &std::collections::BTreeMap<String, Vec<String>>) -> Option<Vec<String>> {
    fn visit(
        v: &str,
        graph: &std::collections::BTreeMap<String, Vec<String>>,
        state: &mut std::collections::BTreeMap<String, u8>,
        stack: &mut Vec<String>,
    ) -> Option<Vec<String>> {
        state.insert(v.to_string(), 1);
        stack.push(v.to_string());
        for w in graph.get(v).into_iter().flatten() {
            match state.get(w.as_str()).copied().unwrap_or(0) {
                0 => {
                    if let Some(c) = visit(w, graph, state, stack) {
                        return Some(c);
                    }
                }
                1 => {
                    let at = stack.iter().position(|s| s == w).unwrap();
                    let mut cycle = stack[at..].to_vec();
                    cycle.push(w.clone());
                    return Some(cycle);
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(v.to_string(), 2);
        None
    }
    let mut state = std::collections::BTreeMap::new();
    for v in graph.keys() {
        if state.get(v.as_str()).copied().unwrap_or(0) == 0
            && let Some(c) = visit(v, graph, &mut state, &mut Vec::new())
        {
            return Some(c);
        }
    }
    None
}

#[test]
fn no_import_circle() {
    let graph = import_graph(&sources("src"));
    assert!(graph.len() > 30, "modules not found: {}", graph.len());
    assert!(
        graph["io"].contains(&"error".to_string()),
        "the scan misses `io -> error`"
    );
    if let Some(c) = find_cycle(&graph) {
        panic!("import circle: {}", c.join(" -> "));
    }
}

/// The circle scan sees `crate::` paths, braces, `super::` siblings and a real circle.
#[test]
fn the_circle_scan_sees_circles() {
    let files = vec![
        (
            "src/a.rs".to_string(),
            "use crate::b::{self, x};\n// crate::c in a comment\n".to_string(),
        ),
        (
            "src/b.rs".to_string(),
            "use crate::d::{e::f, G};\n".to_string(),
        ),
        ("src/d/mod.rs".to_string(), "pub mod e;\n".to_string()),
        (
            "src/d/e.rs".to_string(),
            "use super::super::a;\nfn g() { crate::a::h() }".to_string(),
        ),
        ("src/c.rs".to_string(), "use crate::a;".to_string()),
    ];
    let graph = import_graph(&files);
    assert_eq!(graph["a"], vec!["b".to_string()]);
    assert!(graph["b"].contains(&"d::e".to_string()), "{:?}", graph["b"]);
    let cycle = find_cycle(&graph).expect("a -> b -> d::e -> a");
    assert_eq!(cycle.first(), cycle.last());
    assert!(cycle.len() == 4, "{cycle:?}");
    let acyclic: Vec<(String, String)> = files
        .into_iter()
        .filter(|(p, _)| p != "src/d/e.rs")
        .collect();
    assert!(find_cycle(&import_graph(&acyclic)).is_none());
}

/// The longest function body the lab, `main.rs` and the families may hold.
const MAX_FN_LINES: usize = 80;

/// `(name, first line, lines)` of every function in `text` outside its `#[cfg(test)]` module:
/// a line opening `fn name(` (after `pub`, `pub(crate)`, `const`) up to the `}` at the same
/// indentation.
fn function_lengths(text: &str) -> Vec<(String, usize, usize)> {
    let lines: Vec<&str> = text.lines().collect();
    let end = lines
        .iter()
        .position(|l| l.trim() == "#[cfg(test)]")
        .unwrap_or(lines.len());
    let mut out = Vec::new();
    for i in 0..end {
        let line = lines[i];
        let body = line.trim_start();
        let indent = line.len() - body.len();
        let rest = ["pub(crate) ", "pub(super) ", "pub ", "const "]
            .iter()
            .fold(body, |b, p| b.strip_prefix(p).unwrap_or(b));
        let Some(sig) = rest.strip_prefix("fn ") else {
            continue;
        };
        let name: String = sig
            .chars()
            .take_while(|c| c.is_ascii_alphanumeric() || *c == '_')
            .collect();
        if name.is_empty() || line.trim_end().ends_with(';') {
            continue;
        }
        let close = (i..end).find(|&j| {
            let l = lines[j];
            l.len() > indent && l[..indent].trim().is_empty() && l[indent..].starts_with('}')
        });
        if let Some(j) = close {
            out.push((name, i + 1, j - i + 1));
        }
    }
    out
}

#[test]
fn no_long_function_in_the_lab_main_or_the_families() {
    let mut files = sources("src/lab");
    files.extend(sources("src/learn"));
    files.extend(sources("src/main.rs"));
    let mut seen = 0;
    let mut long = Vec::new();
    for (path, text) in &files {
        for (name, line, n) in function_lengths(text) {
            seen += 1;
            if n > MAX_FN_LINES {
                long.push(format!("{path}:{line}: fn {name} has {n} lines"));
            }
        }
    }
    assert!(seen > 300, "the scan found only {seen} functions");
    assert!(
        long.is_empty(),
        "functions over {MAX_FN_LINES} lines:\n{}",
        long.join("\n")
    );
}

/// The length scan counts a body to its own closing brace and skips the test module.
#[test]
fn the_length_scan_measures_bodies() {
    let text = "pub fn a(x: u8) -> u8 {\n    x\n}\n    pub(crate) fn b() {\n        if true {\n        }\n    }\nfn decl();\n#[cfg(test)]\nfn c() {\n}\n";
    let got = function_lengths(text);
    assert_eq!(
        got,
        vec![("a".to_string(), 1, 3), ("b".to_string(), 4, 4)],
        "{got:?}"
    );
}
