//! The integration tests as one binary: each `tests/<name>.rs` is a module here (its own
//! `mod common;` resolves to `tests/common/`), so every test of the suite runs in one
//! parallel pool (cargo runs test binaries one after another) and the crate is linked once.
//! Run one file's tests with `cargo test --release --test suite <name>::`.
//!
//! `autotests = false` in Cargo.toml: a file in `tests/` runs only if it is listed below, and
//! [`every_test_file_is_a_module_of_the_suite`] holds the list to the directory.

#[path = "ceilings.rs"]
mod ceilings;
#[path = "cfb.rs"]
mod cfb;
#[path = "cli.rs"]
mod cli;
#[path = "contract.rs"]
mod contract;
#[path = "datasets.rs"]
mod datasets;
#[path = "docs.rs"]
mod docs;
#[path = "errors.rs"]
mod errors;
#[path = "exact_core.rs"]
mod exact_core;
#[path = "exact_maps.rs"]
mod exact_maps;
#[path = "exact_props.rs"]
mod exact_props;
#[path = "exact_tol.rs"]
mod exact_tol;
#[path = "fb_sf.rs"]
mod fb_sf;
#[path = "gpi.rs"]
mod gpi;
#[path = "hostile_inputs.rs"]
mod hostile_inputs;
#[path = "lab.rs"]
mod lab;
#[path = "layers.rs"]
mod layers;
#[path = "morl.rs"]
mod morl;
#[path = "notes.rs"]
mod notes;
#[path = "one_step_fb.rs"]
mod one_step_fb;
#[path = "parser_fuzz.rs"]
mod parser_fuzz;
#[path = "probe.rs"]
mod probe;
#[path = "readme.rs"]
mod readme;
#[path = "settings.rs"]
mod settings;
#[path = "skill_families.rs"]
mod skill_families;
#[path = "slip.rs"]
mod slip;
#[path = "sm_families.rs"]
mod sm_families;
#[path = "tuning.rs"]
mod tuning;
#[path = "value_based.rs"]
mod value_based;

/// Every `tests/*.rs` file is a module of this binary (a file missing here would never run).
#[test]
fn every_test_file_is_a_module_of_the_suite() {
    let this = include_str!("suite.rs");
    for entry in std::fs::read_dir("tests").unwrap() {
        let name = entry.unwrap().file_name().to_string_lossy().to_string();
        let Some(stem) = name.strip_suffix(".rs") else {
            continue;
        };
        if stem == "suite" {
            continue;
        }
        assert!(
            this.contains(&format!("#[path = \"{name}\"]\nmod {stem};")),
            "tests/{name} is not a module of tests/suite.rs: add `#[path = \"{name}\"] mod {stem};`"
        );
    }
}
