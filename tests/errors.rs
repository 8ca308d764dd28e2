//! Typed errors: a parameter fault names its section and key wherever it is found (the registry
//! supplies the section, the family only the field), a malformed map stays a typed
//! [`MapError`] with its origin, and the families hold no section names and no hand-written
//! copies of the shared checks.

use urlab::Error;
use urlab::env::{GridWorld, MapError};
use urlab::profile::Profile;
use urlab::registry;

/// The quick profile with the sections that are left out at their defaults (`cfb`, `data`)
/// forced in, so every section's keys are listed.
fn base() -> Profile {
    let mut p = Profile::quick();
    p.set("cfb.alpha=0.2").unwrap();
    p.set("data.epsilon=0.3").unwrap();
    p
}

/// Every `(section, key, value)` of the resolved profile, nested tables one level down
/// (`dqn`, `q.steps`).
fn keys(p: &Profile) -> Vec<(String, String, toml::Value)> {
    let mut out = Vec::new();
    for (section, table) in registry::resolve_profile(p).unwrap() {
        for (k, v) in &table {
            match v {
                toml::Value::Table(t) => {
                    for (k2, v2) in t {
                        out.push((section.to_string(), format!("{k}.{k2}"), v2.clone()));
                    }
                }
                v => out.push((section.to_string(), k.clone(), v.clone())),
            }
        }
    }
    out
}

/// Sets `section.key` to `bad` and checks the profile; `Some(message)` when it is refused,
/// after asserting that the refusal is a parameter error at exactly that section and key,
/// given by that `--set`.
fn refusal(base: &Profile, section: &str, key: &str, bad: &str) -> Option<String> {
    let mut p = base.clone();
    let set = format!("{section}.{key}={bad}");
    p.set(&set).unwrap();
    let e = registry::check_profile(&p).err()?;
    let msg = e.to_string();
    match &e {
        Error::Param {
            origin,
            section: s,
            field,
            ..
        } => {
            assert_eq!((s.as_str(), field.as_str()), (section, key), "{set}: {msg}");
            assert_eq!(origin, &format!("--set {set}"), "{set}: {msg}");
            assert!(
                msg.contains(&format!("[{section}] {key}: ")),
                "{set}: {msg}"
            );
        }
        other => panic!("{set}: not a parameter error: {other}"),
    }
    Some(msg)
}

#[test]
fn every_bad_count_and_rate_is_reported_at_its_own_key() {
    let base = base();
    let keys = keys(&base);
    let mut counts = 0;
    let mut reals = 0;
    for (section, key, value) in &keys {
        match value {
            toml::Value::Integer(_) => {
                if let Some(msg) = refusal(&base, section, key, "0") {
                    counts += 1;
                    assert!(msg.contains("got 0") || msg.contains("0"), "{msg}");
                }
            }
            toml::Value::Float(_) => {
                for bad in ["-1.0", "nan"] {
                    if refusal(&base, section, key, bad).is_some() {
                        reals += 1;
                    }
                }
            }
            _ => {}
        }
    }
    // Sizes, steps and batches of every trained family refuse zero; rates refuse -1 and NaN.
    assert!(counts >= 40, "only {counts} integer keys refuse 0");
    assert!(reals >= 40, "only {reals} real-valued refusals");
    // The keys that issue 19 found misreported are reported at their own key.
    for section in ["acro", "csf", "hilp"] {
        let msg = refusal(&base, section, "batch", "0").expect("batch = 0 is refused");
        assert!(msg.contains("must be at least 1, got 0"), "{msg}");
        let msg = refusal(&base, section, "hidden", "[0]").expect("a zero width is refused");
        assert!(msg.contains("every width must be at least 1"), "{msg}");
    }
    // A nested table's key is found at its `--set` and named with its table.
    let msg = refusal(&base, "dqn", "q.steps", "0").unwrap();
    assert!(msg.contains("[dqn] q.steps: must be at least 1"), "{msg}");
}

#[test]
fn a_profile_file_fault_names_its_file_and_line() {
    let dir = std::env::temp_dir().join(format!("urlab-errors-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.toml");
    std::fs::write(&path, "base = \"quick\"\n\n[hilp]\nexpectile = 1.5\n").unwrap();
    let p = Profile::by_name(path.to_str().unwrap()).unwrap();
    let e = registry::check_profile(&p).unwrap_err();
    let msg = e.to_string();
    assert!(
        msg.contains(&format!(
            "{} line 4: [hilp] expectile: must lie in (0, 1), got 1.5",
            path.display()
        )),
        "{msg}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sections_outside_the_registry_place_their_own_faults() {
    let mut p = Profile::quick();
    p.set("morl.alpha=0").unwrap();
    let e = p
        .checked::<urlab::morl::gpi_ls::MorlParams>("morl")
        .unwrap_err();
    assert!(
        matches!(&e, Error::Param { section, field, .. } if section == "morl" && field == "alpha"),
        "{e}"
    );
    let e = urlab::error::check_gamma(1.0).unwrap_err();
    assert_eq!(
        e.to_string(),
        "invalid parameter mdp.gamma: must lie in (0, 1), got 1"
    );
}

#[test]
fn a_bad_map_stays_a_typed_map_error_with_its_origin() {
    let dir = std::env::temp_dir().join(format!("urlab-map-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("bad.map");
    std::fs::write(&path, "###\n#x#\n###\n").unwrap();
    let e = GridWorld::from_map_file(&path).unwrap_err();
    match &e {
        Error::Map { origin, error } => {
            assert_eq!(origin, &path.display().to_string());
            assert!(matches!(
                error,
                MapError::UnknownChar {
                    row: 2,
                    col: 2,
                    ch: 'x'
                }
            ));
        }
        other => panic!("not a map error: {other}"),
    }
    assert!(e.is_bad_input());
    let e = GridWorld::from_spec(path.to_str().unwrap()).unwrap_err();
    assert!(
        matches!(&e, Error::Map { origin, .. } if origin.starts_with("--map ")),
        "{e}"
    );
    assert!(e.to_string().contains("row 2, column 2"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Source files under `dir`, recursively.
fn sources(dir: &str) -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut stack = vec![std::path::PathBuf::from(dir)];
    while let Some(p) = stack.pop() {
        if p.is_dir() {
            for e in std::fs::read_dir(&p).unwrap() {
                stack.push(e.unwrap().path());
            }
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push((
                p.display().to_string(),
                std::fs::read_to_string(&p).unwrap(),
            ));
        }
    }
    assert!(!out.is_empty(), "{dir}: no sources");
    out
}

/// The families, the phases and the shared numerics name no profile section in their errors
/// (the registry places them) and write no copy of a shared check.
#[test]
fn families_hold_no_section_names_and_no_copied_checks() {
    let mut bad = Vec::new();
    for dir in ["src/learn", "src/infer", "src/numerics"] {
        for (path, text) in sources(dir) {
            for (i, line) in text.lines().enumerate() {
                for needle in [
                    "Error::param(",
                    "must be at least",
                    "must be >= 1",
                    "must lie in",
                ] {
                    if line.contains(needle) {
                        bad.push(format!("{path}:{}: {}", i + 1, line.trim()));
                    }
                }
            }
        }
    }
    assert!(
        bad.is_empty(),
        "hand-written parameter checks:\n{}",
        bad.join("\n")
    );
    // The one check that words a minimum.
    let hits: usize = sources("src")
        .iter()
        .map(|(_, t)| t.matches("\"must be at least {min}").count())
        .sum();
    assert_eq!(hits, 1);
}

/// A fault that only the data reveals (PSM's fixed-point tables too large for the map) is found
/// while training; the registry still names the family's section.
#[test]
fn a_fault_found_while_training_names_the_section() {
    let env = GridWorld::from_spec("four-room:39").unwrap();
    let data = urlab::data::Dataset::full_coverage(&env);
    let ctx = urlab::contract::Context {
        env: &env,
        data: &data,
        gamma: 0.99,
        seed: 0,
    };
    let mut p = Profile::quick();
    p.set("psm.codes=128").unwrap();
    let learner = registry::learner("psm").unwrap().build(&p).unwrap();
    let e = learner
        .train(&ctx)
        .err()
        .expect("128 codes on a 39x39 four-room");
    assert!(
        matches!(&e, Error::Param { section, field, .. } if section == "psm" && field == "codes"),
        "{e}"
    );
    assert!(
        e.to_string()
            .starts_with("invalid parameter psm.codes: 128 codes"),
        "{e}"
    );
}
