//! Issue 13: hostile and unusual inputs get a clear, located error or a correct result, never
//! a panic, and outputs never replace what they should not. Each test names its case.

mod common;
use common::urlab;
use urlab::profile::FromParams;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn tmp(name: &str) -> PathBuf {
    common::tmp("hostile", name)
}

fn run(args: &[&str]) -> Output {
    urlab().args(args).output().unwrap()
}

/// Fails with exit code `code`, stderr naming `needle`, and no panic.
fn expect_error(args: &[&str], code: i32, needle: &str) -> String {
    let out = run(args);
    let err = String::from_utf8_lossy(&out.stderr).to_string();
    assert_eq!(out.status.code(), Some(code), "{args:?}: {err}");
    assert!(
        err.contains(needle),
        "{args:?}: stderr {err:?} lacks {needle:?}"
    );
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    err
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn case2_out_onto_a_fifo_or_symlink_is_refused_and_left_alone() {
    let fifo = tmp("fifo");
    let _ = std::fs::remove_file(&fifo);
    assert!(
        Command::new("mkfifo")
            .arg(&fifo)
            .status()
            .unwrap()
            .success()
    );
    expect_error(&["measure", "--out", s(&fifo)], 2, "not a regular file");
    assert!(
        std::os::unix::fs::FileTypeExt::is_fifo(
            &std::fs::symlink_metadata(&fifo).unwrap().file_type()
        ),
        "the FIFO was replaced"
    );
    let target = tmp("target.csv");
    std::fs::write(&target, "keep").unwrap();
    let link = tmp("link.csv");
    let _ = std::fs::remove_file(&link);
    std::os::unix::fs::symlink(&target, &link).unwrap();
    expect_error(
        &["oracle", "--tasks", "tasks/goal.csv", "--out", s(&link)],
        2,
        "symbolic link",
    );
    assert!(std::fs::symlink_metadata(&link).unwrap().is_symlink());
    assert_eq!(std::fs::read_to_string(&target).unwrap(), "keep");
    expect_error(&["measure", "--out", "/dev/null"], 2, "not a regular file");
    // A results directory that is a file is refused too.
    let file = tmp("not-a-dir");
    std::fs::write(&file, "x").unwrap();
    expect_error(
        &[
            "reproduce",
            "--profile",
            "quick",
            "--rows",
            "Oracle",
            "--out",
            s(&file),
        ],
        2,
        "not a directory",
    );
}

#[test]
fn case3_a_policy_with_more_rows_than_the_map_has_states_is_an_error() {
    let map = tmp("9x9.map");
    let mut text = String::new();
    for r in 0..9 {
        let row: String = (0..9)
            .map(|c| {
                if r == 0 || c == 0 || r == 8 || c == 8 {
                    '#'
                } else {
                    ' '
                }
            })
            .collect();
        text.push_str(&row);
        text.push('\n');
    }
    std::fs::write(&map, text).unwrap();
    let pol = tmp("four_room_policy.csv");
    let mut p = String::from("s,0,1,2,3,4\n");
    for st in 0..121 {
        p.push_str(&format!("{st},0.2,0.2,0.2,0.2,0.2\n"));
    }
    std::fs::write(&pol, p).unwrap();
    let out = tmp("m.csv");
    expect_error(
        &[
            "measure",
            "--map",
            s(&map),
            "--policy",
            s(&pol),
            "--out",
            s(&out),
        ],
        2,
        "line 83, field 1: state 81, but the map has only 81 states",
    );
}

#[test]
fn case3_a_huge_map_is_refused_with_the_limit_before_allocating() {
    let map = tmp("300.map");
    let wall = "#".repeat(300);
    let mid = format!("#{}#", " ".repeat(298));
    let mut text = format!("{wall}\n");
    for _ in 0..298 {
        text.push_str(&mid);
        text.push('\n');
    }
    text.push_str(&wall);
    std::fs::write(&map, text).unwrap();
    let out = tmp("huge.csv");
    for args in [
        vec!["measure", "--map", s(&map), "--out", s(&out)],
        vec![
            "oracle",
            "--tasks",
            "tasks/goal.csv",
            "--map",
            s(&map),
            "--out",
            s(&out),
        ],
        vec!["reproduce", "--map", s(&map), "--dry-run"],
    ] {
        let err = expect_error(&args, 2, "limit of 1600 cells");
        assert!(err.contains("300.map") && err.contains("300x300"), "{err}");
    }
}

#[test]
fn case3_psm_on_a_three_cell_corridor_does_not_panic() {
    use urlab::contract::Learner;
    let fx =
        common::Fixture::on(urlab::env::GridWorld::from_map_str("#####\n#   #\n#####").unwrap());
    let (profile, ctx) = (&fx.profile, fx.ctx(1));
    let learner = urlab::learn::psm::PsmLearner::new(
        profile
            .section::<urlab::learn::psm::PsmParams>("psm")
            .unwrap(),
    )
    .unwrap();
    // A representation or an error; the process must not abort.
    let result = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        learner.train(&ctx).map(|_| ())
    }));
    assert!(result.is_ok(), "PSM panicked on a 3-cell corridor");
}

#[test]
fn case3_a_broken_pipe_exits_quietly() {
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = urlab()
        .arg("list")
        .stdout(writer)
        .stderr(std::process::Stdio::piped())
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "exit {:?}: {err}", out.status.code());
    assert!(err.is_empty(), "{err}");
}

#[test]
fn case6_task_csvs_with_bom_crlf_other_header_names_and_a_blank_first_line_parse() {
    let n = 121;
    let labels: String = (0..n).map(|s| format!(",{s}")).collect();
    let row = |name: &str, v: f64| format!("{name}{}", format!(",{v}").repeat(n));
    for header in ["task", "Task", "name"] {
        let text = format!(
            "\u{feff}\r\n{header}{labels}\r\n{}\r\n{}\r\n",
            row("a", 0.5),
            row("b", -1.0)
        );
        let path = tmp(&format!("bom_{header}.csv"));
        std::fs::write(&path, &text).unwrap();
        let suite = urlab::tasks::read_csv(&path, n).unwrap();
        assert_eq!(suite.tasks.len(), 2, "{header}: the header became a task");
        assert_eq!(suite.tasks[0].name, "a");
        assert!(suite.tasks[1].reward.iter().all(|&r| r == -1.0));
    }
    // A header whose labels are not 0..n-1 is an error naming the column.
    let bad = format!("task{}\n{}\n", labels.replace(",7,", ",x,"), row("a", 0.0));
    let e = urlab::tasks::parse_csv(&bad, n, "goal", "f.csv")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("f.csv, line 1, column 9") && e.contains("\"x\""),
        "{e}"
    );
}

#[test]
fn case6_task_names_are_csv_escaped_and_round_trip() {
    let env = urlab::env::GridWorld::four_room();
    let mut suite = urlab::tasks::goal_suite(&env);
    suite.tasks.truncate(2);
    suite.tasks[0].name = "a, \"quoted\" name".into();
    let text = urlab::tasks::to_csv(&suite, env.n_states());
    assert!(text.contains("\"a, \"\"quoted\"\" name\","), "{text}");
    let back = urlab::tasks::parse_csv(&text, env.n_states(), "goal", "mem").unwrap();
    assert_eq!(back, suite);
    // The oracle's output quotes it too.
    let path = tmp("named.csv");
    std::fs::write(&path, &text).unwrap();
    let out = tmp("named_oracle.csv");
    let st = urlab()
        .args(["oracle", "--tasks", s(&path), "--out", s(&out)])
        .status()
        .unwrap();
    assert!(st.success());
    let q = std::fs::read_to_string(&out).unwrap();
    assert!(
        q.lines()
            .nth(1)
            .unwrap()
            .starts_with("\"a, \"\"quoted\"\" name\",12,0,")
    );
}

#[test]
fn case7_rewards_beyond_the_bound_are_errors() {
    let labels: String = (0..121).map(|s| format!(",{s}")).collect();
    let text = format!(
        "task{labels}\nhuge{}\n",
        ",0".repeat(60) + ",1e308" + &",0".repeat(60)
    );
    let path = tmp("huge_reward.csv");
    std::fs::write(&path, text).unwrap();
    let out = tmp("o.csv");
    let err = expect_error(
        &["oracle", "--tasks", s(&path), "--out", s(&out)],
        2,
        "line 2, column 62 (state 60)",
    );
    assert!(err.contains("1e6"), "{err}");
    assert!(!out.exists());
}

#[test]
fn case8_check_without_committed_results_fails_before_running_and_leaves_nothing() {
    let empty = tmp("no-quick-results");
    std::fs::create_dir_all(&empty).unwrap();
    let before: Vec<_> = std::fs::read_dir(std::env::temp_dir())
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .filter(|n| n.to_string_lossy().starts_with("urlab-check-"))
        .collect();
    expect_error(
        &["reproduce", "--check", "--out", s(&empty)],
        2,
        "no committed quick results",
    );
    let after: Vec<_> = std::fs::read_dir(std::env::temp_dir())
        .unwrap()
        .flatten()
        .map(|e| e.file_name())
        .filter(|n| n.to_string_lossy().starts_with("urlab-check-"))
        .collect();
    // Running the profile first would have left (or at least created) a scratch directory.
    assert_eq!(before, after, "a scratch directory was left");
}

#[test]
fn case8_dry_run_prints_the_seed_count_in_force() {
    let out = run(&[
        "reproduce",
        "--profile",
        "quick",
        "--seeds",
        "7",
        "--dry-run",
    ]);
    assert!(out.status.success());
    // The plan goes to stderr; stdout is the resolved profile (TOML) alone.
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(text.contains("7 seeds"), "{text}");
}

#[test]
fn case8_partial_temp_files_of_dead_processes_are_swept_by_the_next_run() {
    let dir = tmp("sweep");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    // A pid far above any live one (Linux caps pids at 2^22).
    let stale = dir.join(".table3.csv.999999999.tmp");
    std::fs::write(&stale, "partial").unwrap();
    let live = dir.join(format!(".table3.csv.{}.tmp", std::process::id()));
    std::fs::write(&live, "a live writer's").unwrap();
    let st = urlab()
        .args([
            "reproduce",
            "--profile",
            "quick",
            "--table",
            "3",
            "--seeds",
            "1",
            "--rows",
            "Oracle",
            "--out",
            s(&dir),
        ])
        .status()
        .unwrap();
    assert!(st.success());
    assert!(!stale.exists(), "the stale temp file was not swept");
    assert!(live.exists(), "a live process's temp file was removed");
}

#[test]
fn case8_map_errors_name_the_file_and_input_faults_exit_2() {
    let bad = tmp("bad8.map");
    std::fs::write(&bad, "#####\n#  x#\n#####\n").unwrap();
    let out = tmp("m8.csv");
    let err = expect_error(
        &["measure", "--map", s(&bad), "--out", s(&out)],
        2,
        "row 2, column 4",
    );
    assert!(err.contains("bad8.map"), "{err}");
    // Policy and task read faults are input errors (exit 2), like map faults.
    expect_error(
        &[
            "measure",
            "--policy",
            "/nonexistent/p.csv",
            "--out",
            s(&out),
        ],
        2,
        "/nonexistent/p.csv",
    );
    let dir = tmp("a-directory");
    std::fs::create_dir_all(&dir).unwrap();
    expect_error(
        &["measure", "--policy", s(&dir), "--out", s(&out)],
        2,
        "is a directory",
    );
    expect_error(
        &["oracle", "--tasks", "/nonexistent/t.csv", "--out", s(&out)],
        2,
        "/nonexistent/t.csv",
    );
}
