//! The lab runner: sharded runs merge into exactly the unsharded run, runs are deterministic
//! for a seed, and interrupted runs resume.

use std::path::PathBuf;
use urlab::lab::{self, Plan, RunSpec, report};
use urlab::profile::Profile;

fn spec(table: u8, out: PathBuf, shard: Option<(usize, usize)>) -> RunSpec {
    RunSpec {
        table,
        seeds: 2,
        profile: Profile::quick(),
        gamma: 0.99,
        out_dir: out,
        goal_csv: None,
        rni_csv: None,
        map: None,
        show_progress: false,
        shard,
        // Cheap rows keep this file fast; `urlab reproduce --check` (CI) covers every row.
        rows: Some(match table {
            3 => vec!["MISL".into(), "PVF".into(), "Oracle".into()],
            _ => vec!["PVF+SF".into(), "FB+FF".into()],
        }),
    }
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("urlab-lab-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

#[test]
fn two_shards_merged_equal_one_unsharded_run() {
    for table in [3u8, 4] {
        let whole =
            lab::run(&Plan::build(spec(table, scratch(&format!("whole{table}")), None)).unwrap())
                .unwrap();
        let dirs: Vec<PathBuf> = (0..2)
            .map(|i| {
                let d = scratch(&format!("shard{table}-{i}"));
                let part =
                    lab::run(&Plan::build(spec(table, d.clone(), Some((i, 2)))).unwrap()).unwrap();
                assert!(part.len() < whole.len(), "a shard ran everything");
                assert!(!part.is_empty(), "a shard ran nothing");
                d
            })
            .collect();
        let merged_plan =
            Plan::build(spec(table, scratch(&format!("merged{table}")), None)).unwrap();
        let merged = lab::merge(&merged_plan, &dirs).unwrap();
        report::compare_deterministic(&whole, &merged, "merged shards").unwrap();
    }
}

#[test]
fn a_rerun_from_scratch_is_identical_outside_measured_times() {
    let a = lab::run(&Plan::build(spec(3, scratch("det-a"), None)).unwrap()).unwrap();
    let b = lab::run(&Plan::build(spec(3, scratch("det-b"), None)).unwrap()).unwrap();
    report::compare_deterministic(&a, &b, "rerun").unwrap();
    // And the comparison can fail: a changed accuracy is caught.
    let mut c = b.clone();
    if let Some(r) = c.iter_mut().find(|r| r.accuracy.is_some()) {
        r.accuracy = r.accuracy.map(|x| x - 0.5);
        assert!(report::compare_deterministic(&a, &c, "tampered").is_err());
    }
}

#[test]
fn bad_shards_are_rejected() {
    assert!(Plan::build(spec(3, scratch("bad"), Some((2, 2)))).is_err());
    assert!(Plan::build(spec(3, scratch("bad0"), Some((0, 0)))).is_err());
}

#[test]
fn rows_that_are_not_registered_are_reported_not_implemented() {
    static FAKE: urlab::lab::tables::TableRow = urlab::lab::tables::TableRow {
        label: "Fake",
        learner: "no-such-learner",
        inference: "native",
        paper: None,
    };
    let mut plan = Plan::build(spec(3, scratch("fake"), None)).unwrap();
    plan.spec.rows = Some(vec!["Fake".into(), "Oracle".into()]);
    plan.rows.push(lab::PlannedRow {
        row: FAKE,
        entries: None,
    });
    let records = lab::run(&plan).unwrap();
    let fake: Vec<_> = records.iter().filter(|r| r.row == "Fake").collect();
    assert_eq!(fake.len(), 2 * plan.suites.len());
    assert!(
        fake.iter()
            .all(|r| r.status == "not implemented" && r.accuracy.is_none())
    );
    let md = std::fs::read_to_string(plan.spec.out_dir.join("table3.md")).unwrap();
    assert!(
        md.contains("| Fake | `no-such-learner` + `native` | not implemented |"),
        "{md}"
    );
    // Rows not selected are reported as not run, never as numbers.
    assert!(md.contains("| PVF | `pvf` + `native` | not run |"), "{md}");
}

#[test]
fn unknown_row_names_are_rejected_with_the_table_rows() {
    let mut s = spec(3, scratch("unknown"), None);
    s.rows = Some(vec!["NoSuchRow".into()]);
    let e = Plan::build(s).err().unwrap().to_string();
    assert!(e.contains("NoSuchRow") && e.contains("Oracle"), "{e}");
}
