//! The import graph obeys the layers (DESIGN.md): the families (`src/learn/`) never import an
//! inference phase (`crate::infer`), and the shared numerics (`src/numerics/`) import neither
//! the families, nor the phases, nor the lab. (The rule that `infer/` imports no family module
//! is not held yet: `infer/sf.rs` builds on FB's forward network.)

use std::path::Path;

fn sources(dir: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for e in std::fs::read_dir(Path::new(dir)).unwrap() {
        let p = e.unwrap().path();
        if p.extension().is_some_and(|x| x == "rs") {
            out.push((
                p.display().to_string(),
                std::fs::read_to_string(&p).unwrap(),
            ));
        }
    }
    assert!(!out.is_empty(), "{dir}: no sources");
    out
}

fn upward(dir: &str, forbidden: &[&str]) -> Vec<String> {
    let mut bad = Vec::new();
    for (path, text) in sources(dir) {
        for (i, line) in text.lines().enumerate() {
            for f in forbidden {
                if line.contains(f) {
                    bad.push(format!("{path}:{}: {}", i + 1, line.trim()));
                }
            }
        }
    }
    bad
}

#[test]
fn families_never_import_inference_phases() {
    let bad = upward("src/learn", &["crate::infer"]);
    assert!(bad.is_empty(), "learn imports infer:\n{}", bad.join("\n"));
}

#[test]
fn shared_numerics_import_no_upper_layer() {
    let bad = upward(
        "src/numerics",
        &[
            "crate::learn",
            "crate::infer",
            "crate::lab",
            "crate::registry",
        ],
    );
    assert!(
        bad.is_empty(),
        "numerics imports upward:\n{}",
        bad.join("\n")
    );
}
