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
        show_progress: false,
        shard,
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
                assert!(
                    part.len() < whole.len() || whole.is_empty(),
                    "a shard ran everything"
                );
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
