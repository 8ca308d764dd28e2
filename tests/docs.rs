//! Module docs are specifications (formula, conventions, deviations, references), not logs:
//! every comment line under `src/` is scanned for machine load figures, wall-clock timings,
//! issue numbers, session history and references to files outside the repository. Measured
//! numbers belong in generated files under `results/`.

use std::path::{Path, PathBuf};

/// `(path, line number, comment text)` of every comment line (`//`, `///`, `//!`) under `src/`.
fn comment_lines() -> Vec<(String, usize, String)> {
    fn walk(p: &Path, out: &mut Vec<PathBuf>) {
        if p.is_dir() {
            for e in std::fs::read_dir(p).unwrap() {
                walk(&e.unwrap().path(), out);
            }
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p.to_path_buf());
        }
    }
    let mut files = Vec::new();
    walk(Path::new("src"), &mut files);
    files.sort();
    assert!(files.len() > 20, "src/: sources not found");
    let mut out = Vec::new();
    for f in files {
        let text = std::fs::read_to_string(&f).unwrap();
        for (i, line) in text.lines().enumerate() {
            let t = line.trim();
            if t.starts_with("//") {
                out.push((f.display().to_string(), i + 1, t.to_string()));
            }
        }
    }
    out
}

/// Words of session history: how the code came to be, not what it is.
const HISTORY: [&str; 17] = [
    "previous version",
    "the previous default",
    "the old default",
    "earlier measurement",
    "this session",
    "last session",
    "previous session",
    "the second seed",
    "seed paper",
    "previously",
    "used to be",
    "we tried",
    "was changed",
    "the first version",
    "earlier version",
    "before this change",
    "previous committed",
];

/// Paths that point outside the repository (the machine, the lead's notes, the seed papers).
const OUTSIDE: [&str; 10] = [
    "/work/",
    "/tmp/",
    "/home/",
    "~/",
    "../",
    "shared/",
    "seeds/0",
    "design.md",
    "reference.md",
    "rules.md",
];

/// The repository's top-level directories: a path under one of them must exist.
const REPO_DIRS: [&str; 11] = [
    "src/",
    "tests/",
    "results/",
    "tasks/",
    "profiles/",
    "examples/",
    "benches/",
    "python/",
    "scripts/",
    "sweeps/",
    "assets/",
];

/// A wall-clock figure: a number followed by a time unit, flagged when the number has a
/// decimal point or the unit is not the bare `s` of a rate or tick (`1/100 s`).
fn timings(line: &str) -> Vec<String> {
    const UNITS: [&str; 7] = ["ms", "s", "sec", "seconds", "min", "minutes", "hours"];
    let b = line.as_bytes();
    let mut out = Vec::new();
    let mut i = 0;
    while i < b.len() {
        if b[i].is_ascii_digit()
            && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_'))
        {
            let start = i;
            while i < b.len() && (b[i].is_ascii_digit() || b[i] == b'.') {
                i += 1;
            }
            let number = line[start..i].trim_end_matches('.');
            let mut j = i;
            if j < b.len() && b[j] == b' ' {
                j += 1;
            }
            let word_end = (j..b.len())
                .find(|&k| !b[k].is_ascii_alphabetic())
                .unwrap_or(b.len());
            let unit = &line[j..word_end];
            let ends_word =
                word_end == b.len() || !(b[word_end].is_ascii_digit() || b[word_end] == b'_');
            if UNITS.contains(&unit) && ends_word && (number.contains('.') || unit != "s") {
                out.push(line[start..word_end].to_string());
            }
        } else {
            i += 1;
        }
    }
    out
}

/// Everything wrong with one comment line.
fn faults(line: &str) -> Vec<String> {
    let low = line.to_lowercase();
    let mut why = Vec::new();
    if low.contains("load average") || low.contains("load ~") || low.contains("load of ") {
        why.push("a machine load figure".to_string());
    }
    for t in timings(line) {
        why.push(format!("a timing ({t})"));
    }
    for (k, _) in low.match_indices("issue") {
        let rest = low[k + 5..].trim_start_matches('s').trim_start();
        if rest.starts_with(|c: char| c.is_ascii_digit() || c == '#') {
            why.push("an issue number".to_string());
        }
    }
    for (k, _) in low.match_indices('#') {
        let before_ok = k == 0 || low.as_bytes()[k - 1] == b' ';
        if before_ok && low[k + 1..].starts_with(|c: char| c.is_ascii_digit()) {
            why.push("an issue or PR number".to_string());
        }
    }
    for h in HISTORY {
        if low.contains(h) {
            why.push(format!("session history ({h:?})"));
        }
    }
    for o in OUTSIDE {
        if low.contains(o) {
            why.push(format!("a path outside the repository ({o:?})"));
        }
    }
    for tok in line.split(|c: char| c.is_whitespace() || "`()[],;:\"'".contains(c)) {
        let tok = tok.trim_end_matches('.');
        let file = tok.rsplit('/').next().unwrap_or("");
        if REPO_DIRS.iter().any(|d| tok.starts_with(d))
            && file.contains('.')
            && !tok.contains(['<', '{', '*'])
            && !Path::new(tok).exists()
        {
            why.push(format!("a repository path that does not exist ({tok})"));
        }
    }
    why
}

#[test]
fn src_docs_are_specifications_not_logs() {
    let mut bad = Vec::new();
    for (path, n, text) in comment_lines() {
        for why in faults(&text) {
            bad.push(format!("{path}:{n}: {why}: {text}"));
        }
    }
    assert!(bad.is_empty(), "src/ docs carry logs:\n{}", bad.join("\n"));
}

/// The scan catches each kind of log it is meant to (a scan that never matches proves nothing),
/// and lets specifications through.
#[test]
fn the_doc_scan_sees_logs() {
    for log in [
        "//! measured under load average ~10",
        "//! training takes 38.5 / 43.3 s here",
        "//! inference costs 12 ms per task",
        "//! (issue 10, item 3)",
        "//! see #12",
        "//! The previous version trained from a random start",
        "//! the GPI of the second seed",
        "//! the paper in `shared/seeds/001.txt`",
        "//! see /work/shared/DESIGN.md",
        "//! written by `tests/no_such_test.rs`",
    ] {
        assert!(!faults(log).is_empty(), "not caught: {log}");
    }
    for spec in [
        "//! `M^pi = P (I - gamma P_pi)^{-1}`, rows sum to `1/(1-gamma)` (paper, Section 3)",
        "//! CPU time in clock ticks of 1/100 s, the kernel's fixed `USER_HZ`",
        "//! the committed suites `tasks/goal.csv` and `tasks/rni.csv`",
        "//! a process that no longer runs is taken over",
        "//! 3000 steps of batch 512, lr 1e-3, 5 seeds",
    ] {
        assert!(faults(spec).is_empty(), "{spec}: {:?}", faults(spec));
    }
}

/// The measure convention is stated once (`exact`'s module doc) and linked, not restated as a
/// pointer into the README in every family.
#[test]
fn the_measure_convention_is_linked_once() {
    let exact = std::fs::read_to_string("src/exact.rs").unwrap();
    assert_eq!(exact.matches("//! # Measure convention").count(), 1);
    let lines = comment_lines();
    let restated: Vec<String> = lines
        .iter()
        .filter(|(_, _, t)| t.contains("README's (Conventions)"))
        .map(|(p, n, t)| format!("{p}:{n}: {t}"))
        .collect();
    assert!(restated.is_empty(), "{}", restated.join("\n"));
    let links = lines
        .iter()
        .filter(|(_, _, t)| t.contains("crate::exact#measure-convention"))
        .count();
    assert!(links >= 15, "only {links} links to the measure convention");
}
