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
//!   profile's serde helpers: `src/profile.rs` itself imports only the error type);
//! * nothing below the lab (every source outside `src/lab/` and `src/main.rs`) imports the lab.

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
/// the `Option` serde helper) imports nothing of the crate but its error type, so the
/// families' params types, the numerics and the contract may use it.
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
