//! The hostile probe's findings (issue 21, findings 2-17): each a clear error naming the input,
//! no panic, nothing lost. Each test names its finding. Also `reproduce`'s run journal, its
//! comparison with committed results and its one-line "nothing to do".

mod common;
use common::urlab;

use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};
use std::time::{Duration, Instant};
use urlab::lab::report;

fn tmp(name: &str) -> PathBuf {
    common::tmp("probe", name)
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn run(args: &[&str]) -> Output {
    urlab().args(args).output().unwrap()
}

fn stdout(o: &Output) -> String {
    String::from_utf8_lossy(&o.stdout).to_string()
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).to_string()
}

/// Fails with exit code `code`, stderr naming `needle`, and no panic.
fn expect_error(args: &[&str], code: i32, needle: &str) -> String {
    let out = run(args);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(code), "{args:?}: {err}");
    assert!(
        err.contains(needle),
        "{args:?}: stderr {err:?} lacks {needle:?}"
    );
    assert!(!err.contains("panicked"), "{args:?} panicked: {err}");
    err
}

/// The cheapest run: Table 3's Oracle row, quick profile (2 seeds, 8 + 8 tasks).
fn oracle_args(out: &Path) -> Vec<String> {
    [
        "reproduce",
        "--profile",
        "quick",
        "--table",
        "3",
        "--rows",
        "Oracle",
        "--out",
        s(out),
    ]
    .map(String::from)
    .to_vec()
}

fn run_oracle(out: &Path) -> Output {
    let o = urlab().args(oracle_args(out)).output().unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    o
}

fn fresh_dir(name: &str) -> PathBuf {
    let d = tmp(name);
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn reproduce_compares_with_the_committed_results_then_has_nothing_to_do() {
    let dir = fresh_dir("compare");
    let first = run_oracle(&dir);
    let text = stdout(&first);
    assert!(
        text.contains(
            "4 of 4 records equal outside measured times (committed results/quick/table3.csv)"
        ),
        "{text}"
    );
    assert!(text.contains("where the time went"), "{text}");
    let cost = std::fs::read_to_string(dir.join("cost.csv")).unwrap();
    assert!(
        cost.starts_with("part,rows,learner,inference,seed,train_s"),
        "{cost}"
    );
    assert!(cost.contains("\npair,Oracle,oracle,native,1,"), "{cost}");
    assert!(cost.contains("\nrun,"), "{cost}");
    assert!(!dir.join(".journal").exists() && !dir.join(".lock").exists());
    // Nothing to do: one line naming --fresh, quickly, nothing rewritten.
    let before = std::fs::read(dir.join("table3.csv")).unwrap();
    let t0 = Instant::now();
    let again = run_oracle(&dir);
    let line = stdout(&again);
    assert!(t0.elapsed() < Duration::from_secs(5), "{:?}", t0.elapsed());
    assert_eq!(line.lines().count(), 1, "{line}");
    assert!(
        line.contains("nothing to do") && line.contains("--fresh"),
        "{line}"
    );
    assert_eq!(before, std::fs::read(dir.join("table3.csv")).unwrap());
    // A changed record is reported (and written to differences.csv), exit 0.
    let mut recs = report::read_raw(&dir.join("table3.csv")).unwrap();
    let committed = PathBuf::from("results/quick/table3.csv");
    let mut expected: Vec<report::Record> = report::read_raw(&committed)
        .unwrap()
        .into_iter()
        .filter(|r| r.row == "Oracle")
        .collect();
    expected.sort_by_key(|r| (r.seed, r.suite.clone()));
    recs.sort_by_key(|r| (r.seed, r.suite.clone()));
    let c = urlab::lab::check::compare(&expected, &recs).unwrap();
    assert_eq!((c.equal, c.records), (4, 4));
    recs[0].accuracy = Some(0.5);
    let c = urlab::lab::check::compare(&expected, &recs).unwrap();
    assert_eq!((c.equal, c.records, c.differences.len()), (3, 4, 1));
    assert_eq!(c.differences[0].field, "accuracy");
}

#[test]
fn an_interrupted_run_leaves_a_journal_and_the_next_run_resumes_it() {
    let dir = fresh_dir("journal");
    run_oracle(&dir);
    // What a killed run leaves: its journal (and a stale lock of a process that is gone).
    let rec = &report::read_raw(&dir.join("table3.csv")).unwrap()[0];
    let journal = format!(
        "started_unix = 1\ntables = 3\nprofile = {}\ngamma = {}\nmap_fingerprint = {}\n\
         goal_fingerprint = {}\nrni_fingerprint = {}\nprofile_fingerprint = {}\nn_seeds = {}\n\
         urlab_version = {}\n",
        rec.profile,
        rec.gamma.unwrap(),
        rec.map_fingerprint,
        rec.goal_fingerprint,
        rec.rni_fingerprint,
        rec.profile_fingerprint,
        rec.n_seeds.unwrap(),
        rec.urlab_version
    );
    std::fs::write(dir.join(".journal"), &journal).unwrap();
    let mut gone = std::process::Command::new("true").spawn().unwrap();
    let pid = gone.id();
    gone.wait().unwrap();
    std::fs::write(dir.join(".lock"), format!("{pid}\n")).unwrap();
    let o = run_oracle(&dir);
    assert!(
        stderr(&o).contains("resuming the interrupted run"),
        "{}",
        stderr(&o)
    );
    assert!(
        stdout(&o).contains("4 of 4 records equal"),
        "{}",
        stdout(&o)
    );
    assert!(!dir.join(".journal").exists() && !dir.join(".lock").exists());
    // A journal of another run (another gamma) is refused, naming the field and --fresh.
    std::fs::write(
        dir.join(".journal"),
        journal.replace("gamma = 0.99", "gamma = 0.95"),
    )
    .unwrap();
    let args = oracle_args(&dir);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let err = expect_error(&args, 2, "field gamma");
    assert!(err.contains(".journal") && err.contains("--fresh"), "{err}");
}

#[test]
fn finding2_a_second_run_into_a_locked_directory_is_refused() {
    let dir = fresh_dir("locked");
    std::fs::create_dir_all(&dir).unwrap();
    let mut alive = std::process::Command::new("sleep")
        .arg("30")
        .spawn()
        .unwrap();
    std::fs::write(dir.join(".lock"), format!("{}\n", alive.id())).unwrap();
    let args = oracle_args(&dir);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    let err = expect_error(&args, 2, "another urlab run");
    assert!(err.contains(&alive.id().to_string()), "{err}");
    assert!(
        !dir.join("table3.csv").exists(),
        "the refused run wrote results"
    );
    alive.kill().unwrap();
    alive.wait().unwrap();
    // Its process gone, the lock is stale and taken over.
    run_oracle(&dir);
    assert!(dir.join("table3.csv").exists());
}

#[test]
fn finding3_edited_raw_csvs_are_refused_naming_line_and_column() {
    let dir = fresh_dir("edited");
    run_oracle(&dir);
    let text = std::fs::read_to_string(dir.join("table3.csv")).unwrap();
    let origin = "t.csv";
    let parse = |t: &str| {
        report::parse_raw(t.as_bytes(), origin)
            .err()
            .map(|e| e.to_string())
            .unwrap_or_default()
    };
    assert_eq!(parse(&text), "", "the file itself parses");
    let renamed = text.replacen(",accuracy,", ",acc,", 1);
    assert!(
        parse(&renamed).contains("unknown column \"acc\""),
        "{}",
        parse(&renamed)
    );
    let lines: Vec<&str> = text.lines().collect();
    let deleted: String = lines
        .iter()
        .map(|l| {
            let mut f: Vec<&str> = l.split(',').collect();
            f.remove(9);
            f.join(",") + "\n"
        })
        .collect();
    assert!(
        parse(&deleted).contains("no column \"accuracy\""),
        "{}",
        parse(&deleted)
    );
    let oracle_line = lines.iter().find(|l| l.contains(",Oracle,")).unwrap();
    let duplicated = format!("{text}{oracle_line}\n");
    assert!(
        parse(&duplicated).contains("appears twice"),
        "{}",
        parse(&duplicated)
    );
    let acc_of = |l: &str| l.split(',').nth(9).unwrap().to_string();
    for bad in ["NaN", "1.7", "-3", ""] {
        let line = oracle_line.replacen(
            &format!(",{},", acc_of(oracle_line)),
            &format!(",{bad},"),
            1,
        );
        let edited = text.replacen(oracle_line, &line, 1);
        let e = parse(&edited);
        assert!(e.contains("column accuracy"), "accuracy {bad:?}: {e}");
    }
    // Resume reads the file through the same validation.
    std::fs::write(dir.join("table3.csv"), &duplicated).unwrap();
    let args = oracle_args(&dir);
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    expect_error(&args, 2, "appears twice");
}

#[test]
fn finding3_and_11_merge_refuses_unknown_rows_empty_shards_and_another_runs_results() {
    let shard = fresh_dir("m-shard");
    run_oracle(&shard);
    let merge = |out: &Path, shards: &[&Path]| -> Vec<String> {
        let mut a: Vec<String> = ["merge", "--profile", "quick", "--table", "3", "--out"]
            .map(String::from)
            .to_vec();
        a.push(s(out).into());
        a.extend(shards.iter().map(|p| s(p).to_string()));
        a
    };
    let call = |a: &[String]| {
        let a: Vec<&str> = a.iter().map(String::as_str).collect();
        a.iter().map(|x| x.to_string()).collect::<Vec<_>>()
    };
    // An unknown row.
    let odd = fresh_dir("m-odd");
    std::fs::create_dir_all(&odd).unwrap();
    let text = std::fs::read_to_string(shard.join("table3.csv")).unwrap();
    std::fs::write(odd.join("table3.csv"), text.replace(",Oracle,", ",NOPE,")).unwrap();
    let out = fresh_dir("m-out");
    let a = call(&merge(&out, &[&odd]));
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    expect_error(&a, 2, "\"NOPE\" is not a row of table 3");
    // An empty (0-byte) shard.
    let empty = fresh_dir("m-empty");
    std::fs::create_dir_all(&empty).unwrap();
    std::fs::write(empty.join("table3.csv"), "").unwrap();
    let a = call(&merge(&out, &[&shard, &empty]));
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    expect_error(&a, 2, "holds no records");
    assert!(!out.join("table3.csv").exists(), "a failed merge wrote");
    // Shards lacking table4.csv: nothing is written.
    let mut both = merge(&out, &[&shard]);
    both[4] = "3,4".into();
    let a: Vec<&str> = both.iter().map(String::as_str).collect();
    expect_error(&a, 2, "table4.csv: no such shard output");
    assert!(
        !out.join("table3.csv").exists(),
        "a failed merge wrote table 3"
    );
    // Onto another run's results (another gamma): refused, left alone.
    let other = fresh_dir("m-other");
    let mut o = oracle_args(&other);
    o.extend(["--gamma".to_string(), "0.95".to_string()]);
    assert!(urlab().args(&o).status().unwrap().success());
    let before = std::fs::read(other.join("table3.csv")).unwrap();
    let a = call(&merge(&other, &[&shard]));
    let a: Vec<&str> = a.iter().map(String::as_str).collect();
    expect_error(&a, 2, "field gamma");
    assert_eq!(before, std::fs::read(other.join("table3.csv")).unwrap());
    // A good merge works.
    let a = call(&merge(&out, &[&shard]));
    assert!(urlab().args(&a).status().unwrap().success());
    assert!(out.join("table3.csv").exists());
}

#[test]
fn finding5_endless_devices_are_read_only_up_to_the_limit() {
    let out = tmp("zero.csv");
    let t0 = Instant::now();
    expect_error(
        &["measure", "--map", "/dev/zero", "--out", s(&out)],
        2,
        "larger than the limit",
    );
    expect_error(
        &["oracle", "--tasks", "/dev/zero", "--out", s(&out)],
        2,
        "larger than the limit",
    );
    assert!(t0.elapsed() < Duration::from_secs(60));
}

#[test]
fn finding6_sizes_are_bounded_at_validation_naming_the_key() {
    for (set, key) in [
        ("fb.d=100000000", "[fb] d"),
        ("fb.hidden=100000000", "[fb] hidden"),
        ("psm.codes=1000000000", "[psm] codes"),
        ("psm.d=100000000", "[psm] d"),
    ] {
        expect_error(&["reproduce", "--set", set, "--dry-run"], 2, key);
    }
    expect_error(&["--jobs", "100000", "list"], 2, "jobs");
    // Finding 17: the key that was set is the one blamed.
    expect_error(
        &["reproduce", "--set", "ff.population=1", "--dry-run"],
        2,
        "[ff] population",
    );
}

/// Finding 4: PSM's `d` is checked against the codebook (at validation) and against the rank
/// the codes' measures span on the map (at training): the record names `psm.d` and the rank,
/// instead of a silent near-zero score.
#[test]
fn finding4_psm_d_above_the_codebook_or_the_maps_rank_is_refused() {
    expect_error(
        &["reproduce", "--set", "psm.d=600", "--dry-run"],
        2,
        "[psm] d",
    );
    let dir = tmp("finding4");
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    let map = dir.join("four_cells.map");
    std::fs::write(&map, "####\n#..#\n#..#\n####\n").unwrap();
    let out = dir.join("out");
    let o = run(&[
        "reproduce",
        "--map",
        s(&map),
        "--profile",
        "quick",
        "--seeds",
        "1",
        "--rows",
        "PSM",
        "--out",
        s(&out),
    ]);
    let said = format!("{}{}", stdout(&o), stderr(&o));
    assert!(!said.contains("panicked"), "{said}");
    // The figure step does not train the failed learner again.
    assert!(!said.contains("to draw"), "{said}");
    assert!(
        said.contains("training psm seed 0 failed in this run"),
        "{said}"
    );
    let raw = std::fs::read_to_string(out.join("table3.csv")).unwrap();
    let psm: Vec<&str> = raw.lines().filter(|l| l.starts_with("3,PSM,")).collect();
    assert_eq!(psm.len(), 2, "{raw}");
    for line in psm {
        assert!(
            line.contains("failed: training psm: invalid parameter psm.d: d = 50 exceeds the rank"),
            "{line}"
        );
    }
}

#[test]
fn finding7_a_full_stdout_is_an_error_not_a_panic_or_a_silent_success() {
    let Ok(full) = std::fs::OpenOptions::new().write(true).open("/dev/full") else {
        eprintln!("no /dev/full here; not checked");
        return;
    };
    for args in [&["list"][..], &["reproduce", "--dry-run"][..]] {
        let o = urlab()
            .args(args)
            .stdout(full.try_clone().unwrap())
            .output()
            .unwrap();
        let err = stderr(&o);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(err.contains("writing to stdout"), "{args:?}: {err}");
        assert!(!err.contains("panicked"), "{args:?}: {err}");
    }
}

/// A 3 x `width` map file and a two-objective task file for `ccs`.
fn mo_files(name: &str, row: &str, reward: impl Fn(char) -> (f64, f64)) -> (PathBuf, PathBuf) {
    let width = row.len();
    let map_text = format!("{}\n{row}\n{}\n", "#".repeat(width), "#".repeat(width));
    let map = tmp(&format!("{name}.map"));
    std::fs::write(&map, &map_text).unwrap();
    let mut tasks = String::from("s,a,b\n");
    for (i, c) in map_text.lines().flat_map(|l| l.chars()).enumerate() {
        let (x, y) = reward(c);
        tasks.push_str(&format!("{i},{x},{y}\n"));
    }
    let t = tmp(&format!("{name}.csv"));
    std::fs::write(&t, tasks).unwrap();
    (map, t)
}

#[test]
fn finding8_ccs_at_gamma_1_refuses_unreachable_terminals_and_unbounded_returns() {
    let out = tmp("front.csv");
    let _ = std::fs::remove_file(&out);
    let (map, tasks) = mo_files("cut", "#S#.T#", |c| {
        if c == 'T' { (1.0, 0.0) } else { (0.0, 0.0) }
    });
    expect_error(
        &[
            "ccs",
            "--map",
            s(&map),
            "--tasks",
            s(&tasks),
            "--gamma",
            "1",
            "--out",
            s(&out),
        ],
        2,
        "no terminal cell 'T' is reachable",
    );
    // A free cell that pays on every visit: returns are unbounded at gamma 1.
    let (map, tasks) = mo_files("loop", "#S.T#", |c| match c {
        '.' => (1.0, 0.0),
        'T' => (0.0, 1.0),
        _ => (0.0, 0.0),
    });
    expect_error(
        &[
            "ccs",
            "--map",
            s(&map),
            "--tasks",
            s(&tasks),
            "--gamma",
            "1",
            "--out",
            s(&out),
        ],
        2,
        "does not settle",
    );
    assert!(!out.exists(), "a refused front was written");
}

/// Runs `command --map map --tasks tasks --out <tmp out>` successfully and returns the output file.
fn on_map(command: &str, map: &Path, tasks: &Path, out: &str) -> String {
    let out = tmp(out);
    let o = run(&[
        command,
        "--map",
        s(map),
        "--tasks",
        s(tasks),
        "--out",
        s(&out),
    ]);
    assert!(o.status.success(), "{command}: {}", stderr(&o));
    std::fs::read_to_string(&out).unwrap()
}

/// Finding 9: a reward on a terminal cell means the same everywhere, received once on arrival:
/// on `#S.T#` with reward 1 on `T`, `oracle`'s Q*(S, right) and `ccs`'s V(S) are both gamma
/// (two steps to `T`, the reward on the second), not gamma / (1 - gamma).
#[test]
fn finding9_a_terminal_reward_is_received_once_by_oracle_and_ccs_alike() {
    let (map, mo_tasks) = mo_files("terminal", "#S.T#", |c| {
        if c == 'T' { (1.0, 0.0) } else { (0.0, 0.0) }
    });
    let n = 15;
    let t = 5 + 3;
    let mut suite = format!(
        "task,{}\nt,",
        (0..n).map(|i| i.to_string()).collect::<Vec<_>>().join(",")
    );
    suite.push_str(
        &(0..n)
            .map(|i| if i == t { "1" } else { "0" })
            .collect::<Vec<_>>()
            .join(","),
    );
    suite.push('\n');
    let tasks = tmp("terminal_task.csv");
    std::fs::write(&tasks, suite).unwrap();
    let text = on_map("oracle", &map, &tasks, "terminal_oracle.csv");
    // S is cell 6 (row 1, col 1); right is action 4.
    let q: f64 = text
        .lines()
        .find(|l| l.starts_with("t,6,4,"))
        .and_then(|l| l.split(',').nth(3))
        .unwrap()
        .parse()
        .unwrap();
    assert!((q - 0.99).abs() < 1e-9, "oracle Q*(S, right) = {q}");
    let text = on_map("ccs", &map, &mo_tasks, "terminal_ccs.csv");
    let header: Vec<&str> = text.lines().next().unwrap().split(',').collect();
    let col = header.iter().position(|h| *h == "v_a").unwrap();
    let v = text
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(col).unwrap().parse::<f64>().unwrap())
        .fold(f64::NEG_INFINITY, f64::max);
    assert!(
        (v - q).abs() < 1e-9,
        "ccs V(S) = {v}, oracle Q*(S, right) = {q}"
    );
}

#[test]
fn finding10_task_headers_named_task_are_headers() {
    let n = 121;
    let row = |name: &str| {
        let mut r = vec!["0".to_string(); n];
        r[12] = "1".into();
        format!("{name},{}\n", r.join(","))
    };
    let out = tmp("o10.csv");
    for (what, header) in [
        (
            "shifted",
            (1..=n).map(|j| j.to_string()).collect::<Vec<_>>(),
        ),
        ("reversed", (0..n).rev().map(|j| j.to_string()).collect()),
    ] {
        let path = tmp(&format!("h10-{what}.csv"));
        std::fs::write(&path, format!("task,{}\n{}", header.join(","), row("g"))).unwrap();
        expect_error(
            &["oracle", "--tasks", s(&path), "--out", s(&out)],
            2,
            "header label",
        );
    }
    let good_header: Vec<String> = (0..n).map(|j| j.to_string()).collect();
    let path = tmp("h10-repeated.csv");
    let h = format!("task,{}\n", good_header.join(","));
    std::fs::write(&path, format!("{h}{}{h}", row("g"))).unwrap();
    expect_error(
        &["oracle", "--tasks", s(&path), "--out", s(&out)],
        2,
        "line 3: a header line again",
    );
}

#[test]
fn finding12_and_13_morl_seed_limit_and_flags_that_would_be_ignored() {
    expect_error(
        &[
            "morl",
            "--seeds",
            "1000000",
            "--env",
            "dst",
            "--out",
            s(&tmp("m12")),
        ],
        2,
        "morl.seeds",
    );
    expect_error(&["ablate", "--rows", "PVF"], 2, "ablate.rows");
}

#[test]
fn finding16_a_fifo_in_place_of_results_is_refused_without_hanging() {
    let dir = fresh_dir("fifo");
    std::fs::create_dir_all(&dir).unwrap();
    let fifo = dir.join("table3.csv");
    let ok = std::process::Command::new("mkfifo")
        .arg(&fifo)
        .status()
        .is_ok_and(|s| s.success());
    if !ok {
        eprintln!("no mkfifo here; not checked");
        return;
    }
    let mut child = urlab()
        .args(oracle_args(&dir))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while child.try_wait().unwrap().is_none() {
        if t0.elapsed() > Duration::from_secs(30) {
            child.kill().unwrap();
            panic!("reproduce hangs on a FIFO named table3.csv");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
    let o = child.wait_with_output().unwrap();
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert!(stderr(&o).contains("not a regular file"), "{}", stderr(&o));
}

#[test]
fn finding15_a_write_sweeps_the_temp_files_a_killed_writer_left() {
    let dir = fresh_dir("temps");
    std::fs::create_dir_all(&dir).unwrap();
    let mut gone = std::process::Command::new("true").spawn().unwrap();
    let pid = gone.id();
    gone.wait().unwrap();
    let stale = dir.join(format!(".m.csv.{pid}.tmp"));
    std::fs::write(&stale, "half").unwrap();
    let out = dir.join("m.csv");
    let o = run(&["measure", "--out", s(&out)]);
    assert!(o.status.success(), "{}", stderr(&o));
    assert!(!stale.exists(), "the stale temp file stayed");
}

#[test]
fn finding17_profiles_figures_and_read_only_outputs() {
    // A base path is resolved beside the profile, from any working directory.
    let dir = fresh_dir("prof");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("base.toml"), "base = \"quick\"\n").unwrap();
    std::fs::write(dir.join("child.toml"), "base = \"base.toml\"\n").unwrap();
    let o = urlab()
        .args([
            "reproduce",
            "--profile",
            s(&dir.join("child.toml")),
            "--dry-run",
        ])
        .current_dir(std::env::temp_dir())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    std::fs::write(dir.join("lost.toml"), "\n\nbase = \"nowhere.toml\"\n").unwrap();
    let e = expect_error(
        &[
            "reproduce",
            "--profile",
            s(&dir.join("lost.toml")),
            "--dry-run",
        ],
        2,
        "line 3",
    );
    assert!(e.contains("lost.toml") && e.contains("nowhere.toml"), "{e}");
    // A non-UTF-8 profile and a directory: exit 2 naming the file.
    std::fs::write(dir.join("bin.toml"), b"seeds = \xff\n").unwrap();
    expect_error(
        &[
            "reproduce",
            "--profile",
            s(&dir.join("bin.toml")),
            "--dry-run",
        ],
        2,
        "not UTF-8",
    );
    expect_error(
        &["reproduce", "--profile", s(&dir), "--dry-run"],
        2,
        "is a directory",
    );
    // figures on an empty directory.
    let empty = fresh_dir("fig-empty");
    std::fs::create_dir_all(&empty).unwrap();
    expect_error(
        &["figures", "--profile", "quick", "--out", s(&empty)],
        2,
        "no results to draw",
    );
}

#[test]
fn finding17_leading_blank_map_lines_and_duplicate_objective_names() {
    let map = tmp("blank-first.map");
    std::fs::write(&map, "\n#####\n#   #\n#####\n").unwrap();
    expect_error(
        &["measure", "--map", s(&map), "--out", s(&tmp("b.csv"))],
        2,
        "map row 1 is blank",
    );
    let (map, tasks) = mo_files("dup", "#S.T#", |c| {
        if c == 'T' { (1.0, 1.0) } else { (0.0, 0.0) }
    });
    let text = std::fs::read_to_string(&tasks)
        .unwrap()
        .replacen("s,a,b", "s,a,a", 1);
    std::fs::write(&tasks, text).unwrap();
    expect_error(
        &[
            "ccs",
            "--map",
            s(&map),
            "--tasks",
            s(&tasks),
            "--out",
            s(&tmp("d.csv")),
        ],
        2,
        "named twice",
    );
}
