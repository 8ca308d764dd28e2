//! The command line: output formats and clear errors on bad input.

mod common;
use common::urlab;

use std::path::PathBuf;

fn tmp(name: &str) -> PathBuf {
    common::tmp("cli", name)
}

#[test]
fn measure_writes_the_documented_format() {
    let out = tmp("m.csv");
    let st = urlab()
        .args(["measure", "--policy", "uniform", "--gamma", "0.9", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let text = std::fs::read_to_string(&out).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), 1 + 121 * 5);
    assert!(lines[0].starts_with("s,a,0,1,2,") && lines[0].ends_with(",120"));
    // Row for state 12 = (1,1), action 4 (right): index 12*5+4 + header.
    let row: Vec<f64> = lines[1 + 12 * 5 + 4]
        .split(',')
        .map(|f| f.parse().unwrap())
        .collect();
    assert_eq!((row[0], row[1]), (12.0, 4.0));
    let sum: f64 = row[2..].iter().sum();
    assert!(
        (sum - 10.0).abs() < 1e-9,
        "row sums to {sum}, expected 1/(1-0.9)"
    );
}

#[test]
fn oracle_writes_q_star_and_optimal_flags() {
    let out = tmp("o.csv");
    let st = urlab()
        .args(["oracle", "--tasks", "tasks/goal.csv", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let text = std::fs::read_to_string(&out).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next().unwrap(), "task,s,a,q_star,optimal");
    assert_eq!(text.lines().count(), 1 + 68 * 68 * 5);
    // At the goal of the first task, staying is optimal.
    let first = text.lines().nth(1).unwrap();
    assert!(first.starts_with("goal_r1_c1,12,0,"), "{first}");
    assert!(first.ends_with(",1"));
}

fn expect_error(args: &[&str], needle: &str) {
    // Errors come before any output: `--out` names a file that must stay unwritten.
    let sink = tmp("never-written.csv");
    let args: Vec<&str> = args
        .iter()
        .map(|a| {
            if *a == "/dev/null" {
                sink.to_str().unwrap()
            } else {
                *a
            }
        })
        .collect();
    let out = urlab().args(&args).output().unwrap();
    assert!(!sink.exists(), "{args:?} wrote its output");
    assert!(!out.status.success(), "{args:?} should fail");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains(needle),
        "{args:?}: stderr {err:?} lacks {needle:?}"
    );
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
}

#[test]
fn bad_inputs_get_clear_errors() {
    let bad = tmp("bad.csv");
    std::fs::write(
        &bad,
        format!(
            "task{}\nt1,1,2\n",
            (0..121).map(|s| format!(",{s}")).collect::<String>()
        ),
    )
    .unwrap();
    expect_error(
        &[
            "oracle",
            "--tasks",
            bad.to_str().unwrap(),
            "--out",
            "/dev/null",
        ],
        "line 2",
    );
    let empty = tmp("empty.csv");
    std::fs::write(&empty, "").unwrap();
    expect_error(
        &[
            "oracle",
            "--tasks",
            empty.to_str().unwrap(),
            "--out",
            "/dev/null",
        ],
        "no tasks",
    );
    expect_error(
        &["measure", "--gamma", "1.0", "--out", "/dev/null"],
        "gamma",
    );
    expect_error(
        &[
            "measure",
            "--policy",
            "/nonexistent/p.csv",
            "--out",
            "/dev/null",
        ],
        "/nonexistent/p.csv",
    );
    let pol = tmp("pol.csv");
    let mut text = String::from("s,0,1,2,3,4\n");
    for s in 0..121 {
        text.push_str(&format!("{s},0.5,0.5,0.5,0,0\n"));
    }
    std::fs::write(&pol, text).unwrap();
    expect_error(
        &[
            "measure",
            "--policy",
            pol.to_str().unwrap(),
            "--out",
            "/dev/null",
        ],
        "sum to",
    );
    expect_error(&["reproduce", "--table", "5", "--dry-run"], "table");
    expect_error(&["reproduce", "--profile", "huge", "--dry-run"], "profile");
}

#[test]
fn reproduce_quick_writes_the_selected_rows_and_marks_the_rest() {
    let dir = tmp("results");
    let args = [
        "reproduce",
        "--table",
        "3",
        "--profile",
        "quick",
        "--seeds",
        "1",
        "--rows",
        "Oracle,MISL",
        "--out",
    ];
    let st = urlab().args(args).arg(&dir).status().unwrap();
    assert!(st.success());
    let md = std::fs::read_to_string(dir.join("table3.md")).unwrap();
    assert!(
        md.contains("| Oracle |") && md.contains("1.000 ± 0.000"),
        "{md}"
    );
    let raw = std::fs::read_to_string(dir.join("table3.csv")).unwrap();
    for row in urlab::lab::tables::TABLE3 {
        let selected = row.label == "Oracle" || row.label == "MISL";
        assert_eq!(
            raw.contains(&format!(",{},", row.label)),
            selected,
            "row {} in the raw CSV",
            row.label
        );
        if !selected {
            let registered = urlab::registry::learner(row.learner).is_some()
                && urlab::registry::inference(row.inference).is_some();
            let status = if registered {
                "not run"
            } else {
                "not implemented"
            };
            let cell = format!(
                "| {} | `{}` + `{}` | {status}",
                row.label, row.learner, row.inference
            );
            assert!(md.contains(&cell), "{md}");
        }
    }
    // Running a finished run again resumes: nothing is recomputed (measured times included).
    let before = urlab::lab::report::read_raw(&dir.join("table3.csv")).unwrap();
    let st = urlab().args(args).arg(&dir).status().unwrap();
    assert!(st.success());
    let after = urlab::lab::report::read_raw(&dir.join("table3.csv")).unwrap();
    assert_eq!(before, after);
    // --fresh regenerates it: identical outside measured times.
    let st = urlab()
        .args(args)
        .arg(&dir)
        .arg("--fresh")
        .status()
        .unwrap();
    assert!(st.success());
    let fresh = urlab::lab::report::read_raw(&dir.join("table3.csv")).unwrap();
    urlab::lab::check::compare_deterministic(&before, &fresh, "fresh").unwrap();
    assert_ne!(
        before.iter().map(|r| r.train_s).collect::<Vec<_>>(),
        fresh.iter().map(|r| r.train_s).collect::<Vec<_>>(),
        "--fresh retrained"
    );
    assert!(
        std::fs::read_dir(&dir).unwrap().all(|e| !e
            .unwrap()
            .file_name()
            .to_string_lossy()
            .ends_with(".tmp"))
    );
}

#[test]
fn an_interrupted_run_resumes_from_what_is_on_disk() {
    let dir = tmp("resume");
    let _ = std::fs::remove_dir_all(&dir);
    let run = |rows: &str| {
        let args = [
            "reproduce",
            "--table",
            "3",
            "--profile",
            "quick",
            "--seeds",
            "1",
            "--rows",
            rows,
            "--out",
        ];
        assert!(urlab().args(args).arg(&dir).status().unwrap().success());
        urlab::lab::report::read_raw(&dir.join("table3.csv")).unwrap()
    };
    let first = run("Oracle");
    // A larger run over the same directory keeps the Oracle records (its measured times are
    // unchanged, so they were not recomputed) and adds MISL.
    let second = run("Oracle,MISL");
    let oracle = |rs: &[urlab::lab::report::Record]| {
        rs.iter()
            .filter(|r| r.row == "Oracle")
            .cloned()
            .collect::<Vec<_>>()
    };
    assert_eq!(oracle(&first), oracle(&second));
    assert!(
        second
            .iter()
            .any(|r| r.row == "MISL" && r.accuracy.is_some())
    );
}

#[test]
fn custom_maps_are_used_and_malformed_maps_are_named() {
    let good = tmp("small.map");
    std::fs::write(&good, "#####\n#   #\n# # #\n#   #\n#####\n").unwrap();
    let out = tmp("small_m.csv");
    let st = urlab()
        .args(["measure", "--map", good.to_str().unwrap(), "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let text = std::fs::read_to_string(&out).unwrap();
    assert_eq!(
        text.lines().count(),
        1 + 25 * 5,
        "5x5 map: 25 states x 5 actions"
    );
    let bad = tmp("bad.map");
    std::fs::write(&bad, "#####\n#  x#\n#####\n").unwrap();
    expect_error(
        &[
            "measure",
            "--map",
            bad.to_str().unwrap(),
            "--out",
            "/dev/null",
        ],
        "row 2, column 4",
    );
    expect_error(
        &["reproduce", "--map", "/nonexistent.map", "--dry-run"],
        "/nonexistent.map",
    );
}

#[test]
fn jobs_sets_the_thread_count_without_changing_results() {
    expect_error(&["--jobs", "0", "list"], "jobs");
    let run = |jobs: &str| {
        let dir = tmp(&format!("jobs{jobs}"));
        let _ = std::fs::remove_dir_all(&dir);
        let st = urlab()
            .args([
                "--jobs",
                jobs,
                "reproduce",
                "--profile",
                "quick",
                "--seeds",
                "2",
            ])
            // A short sf phase: the parallel split (groups, seeds, tasks) does not depend on
            // the training length.
            .args(["--set", "sf.steps=50"])
            .args(["--rows", "Oracle,PVF+SF", "--out"])
            .arg(&dir)
            .output()
            .unwrap();
        assert!(st.status.success());
        // No learner outside the run's rows trains only to draw its measure figure.
        let said = format!(
            "{}{}",
            String::from_utf8_lossy(&st.stdout),
            String::from_utf8_lossy(&st.stderr)
        );
        assert!(!said.contains("to draw"), "{said}");
        assert!(
            said.contains("measure_fb.svg (fb has no row in this run"),
            "{said}"
        );
        let mut all = urlab::lab::report::read_raw(&dir.join("table3.csv")).unwrap();
        all.extend(urlab::lab::report::read_raw(&dir.join("table4.csv")).unwrap());
        all
    };
    let (one, two) = (run("1"), run("2"));
    assert!(one.iter().any(|r| r.row == "PVF+SF" && r.is_ok()));
    urlab::lab::check::compare_deterministic(&one, &two, "--jobs 1 vs 2").unwrap();
}

/// Profiles as data: a bad `--set` or profile file exits 2 before anything runs, naming the
/// origin (the `--set`, or the file and line), the section and the key; a user profile file
/// resolves on top of its base; `--dry-run` prints the resolved TOML.
#[test]
fn profile_errors_name_the_key_and_user_profiles_resolve() {
    let code = |args: &[&str]| {
        let out = urlab().args(args).output().unwrap();
        (
            out.status.code(),
            String::from_utf8_lossy(&out.stdout).to_string(),
            String::from_utf8_lossy(&out.stderr).to_string(),
        )
    };
    for (args, needle) in [
        (
            vec!["reproduce", "--set", "fb.steps=abc", "--dry-run"],
            "--set fb.steps=abc: [fb] steps: invalid type",
        ),
        (
            vec!["reproduce", "--set", "fb.nope=1", "--dry-run"],
            "[fb] nope: unknown field `nope`",
        ),
        (
            vec!["reproduce", "--set", "fb.steps=0", "--dry-run"],
            "[fb] steps: must be at least 1",
        ),
        (
            vec!["reproduce", "--set", "nosuch.key=1", "--dry-run"],
            "[nosuch] is not a learner",
        ),
    ] {
        let (c, _, err) = code(&args);
        assert_eq!(c, Some(2), "{args:?}: {err}");
        assert!(err.contains(needle), "{args:?}: {err:?} lacks {needle:?}");
    }
    let bad = tmp("bad_profile.toml");
    std::fs::write(&bad, "base = \"quick\"\n\n[fb]\nsteps = 10\nhiden = 3\n").unwrap();
    let (c, _, err) = code(&["reproduce", "--profile", bad.to_str().unwrap(), "--dry-run"]);
    assert_eq!(c, Some(2), "{err}");
    assert!(err.contains("line 5: [fb] hiden: unknown field"), "{err}");
    let good = tmp("my_profile.toml");
    std::fs::write(&good, "base = \"quick\"\nseeds = 1\n\n[fb]\nsteps = 7\n").unwrap();
    let (c, out, err) = code(&[
        "reproduce",
        "--profile",
        good.to_str().unwrap(),
        "--set",
        "sf.train_gamma=none",
        "--dry-run",
    ]);
    assert_eq!(c, Some(0), "{err}");
    let resolved: toml::Table = out.parse().expect("dry-run prints TOML");
    assert_eq!(resolved["seeds"].as_integer(), Some(1));
    assert_eq!(resolved["fb"]["steps"].as_integer(), Some(7));
    assert_eq!(
        resolved["fb"]["hidden"].as_integer(),
        Some(128),
        "from quick"
    );
    assert_eq!(resolved["sf"]["train_gamma"].as_str(), Some("none"));
    assert_eq!(
        resolved["sf"]["steps"].as_integer(),
        Some(250),
        "from quick"
    );
}
