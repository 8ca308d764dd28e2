//! The README stays in step with the code: its family table is the one `urlab list
//! --markdown` renders from the registry (between the `registry-table` markers), every module
//! that table names exists, and the README refers to no file outside the repository.

mod common;

use urlab::registry;

const BEGIN: &str = "<!-- registry-table:begin -->";
const END: &str = "<!-- registry-table:end -->";

fn readme() -> String {
    std::fs::read_to_string("README.md").expect("README.md")
}

/// The text between the markers, without the blank lines that frame it.
fn readme_table(text: &str) -> &str {
    let start = text
        .find(BEGIN)
        .expect("README lacks the registry-table begin marker")
        + BEGIN.len();
    let end = text
        .find(END)
        .expect("README lacks the registry-table end marker");
    assert!(start <= end, "registry-table markers out of order");
    text[start..end].trim_matches('\n')
}

#[test]
fn readme_family_table_is_the_generated_one() {
    let text = readme();
    let expected = registry::markdown_table();
    assert_eq!(
        readme_table(&text),
        expected.trim_end_matches('\n'),
        "README.md's family table drifted from the registry: replace the text between the \
         registry-table markers with the output of `urlab list --markdown`"
    );
}

#[test]
fn list_markdown_prints_the_generated_table() {
    let out = common::urlab()
        .args(["list", "--markdown"])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        String::from_utf8(out.stdout).unwrap(),
        registry::markdown_table()
    );
}

#[test]
fn every_module_the_table_names_exists() {
    for l in registry::LEARNERS {
        let path = format!("src/learn/{}.rs", l.name.replace('-', "_"));
        assert!(
            std::path::Path::new(&path).is_file(),
            "{}: no {path}",
            l.name
        );
    }
    for i in registry::INFERENCES {
        let path = format!("src/infer/{}.rs", i.name.replace('-', "_"));
        assert!(
            std::path::Path::new(&path).is_file(),
            "{}: no {path}",
            i.name
        );
    }
}

#[test]
fn readme_refers_to_no_file_outside_the_repository() {
    let text = readme();
    for (n, line) in text.lines().enumerate() {
        for bad in [
            "../", "shared/", "/work/", "/home/", "/tmp/", "/Users/", "file://",
        ] {
            assert!(
                !line.contains(bad),
                "README.md line {}: {bad:?} points outside the repository: {line}",
                n + 1
            );
        }
    }
}
