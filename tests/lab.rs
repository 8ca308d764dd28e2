//! The lab runner: one plan for every table (each learner trains once, each pair is evaluated
//! once), sharded runs merge into exactly the unsharded run, runs are deterministic for a seed,
//! interrupted runs resume, and resume and merge check the records' provenance.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;
use urlab::lab::report::{Record, Status};
use urlab::lab::tables::TableId;
use urlab::lab::{self, Plan, RepCache, RunSpec, report};
use urlab::profile::Profile;

/// The quick profile with shorter trainings: these tests check the runner's plumbing (one
/// training per learner, shards, resume, determinism), which holds at any training length.
fn lab_profile() -> Profile {
    let mut p = Profile::quick();
    for set in ["sf.steps=40", "psm.codes=60", "diayn.rounds=3"] {
        p.set(set).unwrap();
    }
    p
}

/// Cheap rows of both tables; `PVF+SF` is in both, `pvf` serves three rows, `psm` one.
fn spec(out: PathBuf, shard: Option<(usize, usize)>) -> RunSpec {
    RunSpec {
        tables: vec![TableId::Three, TableId::Four],
        seeds: 2,
        profile: lab_profile(),
        gamma: 0.99,
        out_dir: out,
        goal_csv: None,
        rni_csv: None,
        map: None,
        show_progress: false,
        shard,
        // Cheap rows keep this file fast; `urlab reproduce --check` (CI) covers every row.
        rows: Some(
            ["MISL", "PVF", "Oracle", "PVF+SF", "PSM+SF"]
                .map(String::from)
                .to_vec(),
        ),
        fresh: false,
    }
}

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("urlab-lab-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn run(spec: RunSpec) -> (Vec<Record>, RepCache) {
    let cache = RepCache::new();
    let out = lab::run(&Plan::build(spec).unwrap(), &cache).unwrap();
    (out.all(), cache)
}

/// The unsharded run of [`spec`], computed once per test binary and shared by the tests that
/// inspect it (deterministic for the spec, so sharing changes no assertion).
fn whole_run() -> &'static (Vec<Record>, RepCache) {
    static WHOLE: std::sync::OnceLock<(Vec<Record>, RepCache)> = std::sync::OnceLock::new();
    WHOLE.get_or_init(|| run(spec(scratch("whole"), None)))
}

/// (learner, seed) -> the distinct train_s values its records carry.
fn trainings(records: &[Record]) -> BTreeMap<(String, usize), BTreeSet<u64>> {
    let mut m: BTreeMap<(String, usize), BTreeSet<u64>> = BTreeMap::new();
    for r in records
        .iter()
        .filter(|r| r.status != Status::NotImplemented)
    {
        if let Some(t) = r.train_s {
            m.entry((r.learner.clone(), r.seed))
                .or_default()
                .insert(t.to_bits());
        }
    }
    m
}

#[test]
fn one_plan_trains_each_learner_once_and_evaluates_each_pair_once() {
    let (records, cache) = whole_run();
    // Each (learner, seed) trained exactly once: pvf serves PVF, PVF+SF (twice), diayn MISL...
    let keys = cache.trainings();
    let distinct: BTreeSet<String> = keys.iter().map(|k| format!("{k:?}")).collect();
    assert_eq!(
        distinct.len(),
        keys.len(),
        "a learner trained twice: {keys:?}"
    );
    let learners: BTreeSet<&str> = keys.iter().map(|k| k.learner).collect();
    assert_eq!(
        learners,
        ["diayn", "oracle", "psm", "pvf"].into_iter().collect(),
        "the learners of the selected rows"
    );
    assert_eq!(keys.len(), 4 * 2, "4 learners x 2 seeds");
    // Every (learner, seed) carries one train_s value over both tables.
    for (k, v) in trainings(records) {
        assert_eq!(v.len(), 1, "{k:?} has {} train_s values", v.len());
    }
    // PVF+SF is in both tables and was evaluated once: even its measured times agree.
    let pvf_sf = |t: TableId| -> Vec<Record> {
        records
            .iter()
            .filter(|r| r.table == t && r.row == "PVF+SF")
            .map(|r| Record {
                table: TableId::Three,
                ..r.clone()
            })
            .collect()
    };
    let (a, b) = (pvf_sf(TableId::Three), pvf_sf(TableId::Four));
    assert_eq!(a.len(), 2 * 2, "2 seeds x 2 suites");
    assert_eq!(a, b, "the shared pair's records differ between tables");
    assert!(a.iter().all(|r| r.inference_seconds_per_task.is_some()));
}

#[test]
fn two_shards_merged_equal_one_unsharded_run_and_a_learner_trains_in_one_shard() {
    let whole = &whole_run().0;
    let mut trained_in: BTreeMap<String, usize> = BTreeMap::new();
    let dirs: Vec<PathBuf> = (0..2)
        .map(|i| {
            let d = scratch(&format!("shard-{i}"));
            let (part, cache) = run(spec(d.clone(), Some((i, 2))));
            let done: Vec<&Record> = part.iter().filter(|r| r.is_ok()).collect();
            assert!(done.len() < whole.len(), "a shard ran everything");
            assert!(!done.is_empty(), "a shard ran nothing");
            for k in cache.trainings() {
                *trained_in.entry(format!("{k:?}")).or_default() += 1;
            }
            d
        })
        .collect();
    assert!(trained_in.values().all(|&n| n == 1), "{trained_in:?}");
    assert_eq!(trained_in.len(), 4 * 2);
    let merged_plan = Plan::build(spec(scratch("merged"), None)).unwrap();
    let merged = lab::merge(&merged_plan, &dirs).unwrap().all();
    urlab::lab::check::compare_deterministic(whole, &merged, "merged shards").unwrap();
}

#[test]
fn a_rerun_from_scratch_is_identical_outside_measured_times() {
    let one = |name: &str| {
        let mut s = spec(scratch(name), None);
        s.tables = vec![TableId::Three];
        s.rows = Some(vec!["MISL".into(), "Oracle".into()]);
        run(s).0
    };
    let (a, b) = (one("det-a"), one("det-b"));
    urlab::lab::check::compare_deterministic(&a, &b, "rerun").unwrap();
    // And the comparison can fail: a changed accuracy is caught.
    let mut c = b.clone();
    let r = c.iter_mut().find(|r| r.accuracy.is_some()).unwrap();
    r.accuracy = r.accuracy.map(|x| x - 0.5);
    assert!(urlab::lab::check::compare_deterministic(&a, &c, "tampered").is_err());
}

#[test]
fn bad_shards_are_rejected() {
    assert!(Plan::build(spec(scratch("bad"), Some((2, 2)))).is_err());
    assert!(Plan::build(spec(scratch("bad0"), Some((0, 0)))).is_err());
}

#[test]
fn rows_that_are_not_registered_are_reported_not_implemented() {
    static FAKE: urlab::lab::tables::TableRow = urlab::lab::tables::TableRow {
        label: "Fake",
        learner: "no-such-learner",
        inference: "native",
        paper: None,
    };
    let mut s = spec(scratch("fake"), None);
    s.tables = vec![TableId::Three];
    s.rows = Some(vec!["Oracle".into()]);
    let mut plan = Plan::build(s).unwrap();
    plan.spec.rows = Some(vec!["Fake".into(), "Oracle".into()]);
    plan.tables[0].rows.push(lab::PlannedRow {
        row: FAKE,
        entries: None,
    });
    let records = lab::run(&plan, &RepCache::new()).unwrap().all();
    let fake: Vec<_> = records.iter().filter(|r| r.row == "Fake").collect();
    assert_eq!(fake.len(), 2 * plan.suites.len());
    assert!(
        fake.iter()
            .all(|r| r.status == Status::NotImplemented && r.accuracy.is_none())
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
    let mut s = spec(scratch("unknown"), None);
    s.rows = Some(vec!["NoSuchRow".into()]);
    let e = Plan::build(s).err().unwrap().to_string();
    assert!(e.contains("NoSuchRow") && e.contains("Oracle"), "{e}");
}

#[test]
fn rows_of_different_tables_run_in_one_plan() {
    // The `--help` example: SF is a Table 3 row, PSM+FF a Table 4 row.
    let mut s = spec(scratch("mixed"), None);
    s.rows = Some(vec!["SF".into(), "PSM+FF".into()]);
    assert!(Plan::build(s).is_ok());
}

#[test]
fn the_beyond_table_is_written_with_the_same_columns() {
    let mut s = spec(scratch("beyond"), None);
    s.tables = vec![TableId::Beyond];
    s.rows = Some(Vec::new());
    let plan = Plan::build(s).unwrap();
    lab::run(&plan, &RepCache::new()).unwrap();
    let md = std::fs::read_to_string(plan.spec.out_dir.join("beyond.md")).unwrap();
    assert!(md.starts_with("# Beyond the paper"), "{md}");
    assert!(md.contains("| Row | Pair | Goal | RNI | Overall |"), "{md}");
    for row in urlab::lab::tables::BEYOND {
        assert!(md.contains(&format!("| {} |", row.label)), "{md}");
    }
    assert!(plan.spec.out_dir.join("beyond.csv").exists());
    assert!(plan.spec.out_dir.join("beyond_summary.csv").exists());
}

/// Issue 13, case 4: resuming with another gamma (or map, suite, profile, seed count) is an
/// error naming the field.
#[test]
fn resume_with_another_gamma_or_seed_count_is_an_error_naming_the_field() {
    let dir = scratch("prov");
    let mut s = spec(dir.clone(), None);
    s.tables = vec![TableId::Three];
    s.rows = Some(vec!["Oracle".into()]);
    run(s.clone());
    let mut other = s.clone();
    other.gamma = 0.9;
    let e = lab::run(&Plan::build(other).unwrap(), &RepCache::new())
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("field gamma") && e.contains("table3.csv") && e.contains("--fresh"),
        "{e}"
    );
    let mut fewer = s.clone();
    fewer.seeds = 1;
    let e = lab::run(&Plan::build(fewer).unwrap(), &RepCache::new())
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("field n_seeds"), "{e}");
    // --fresh regenerates over it.
    let mut fresh = s.clone();
    fresh.gamma = 0.9;
    fresh.fresh = true;
    let (records, _) = run(fresh);
    assert!(records.iter().all(|r| r.gamma == Some(0.9)));
    let md = std::fs::read_to_string(dir.join("table3.md")).unwrap();
    assert!(
        md.contains("gamma 0.9)"),
        "the header reports the records: {md}"
    );
}

/// Issue 13, case 4: merging shards run at different gammas is an error naming the field.
#[test]
fn merging_shards_of_different_gammas_is_an_error_naming_the_field() {
    let mut s = spec(scratch("mg-a"), None);
    s.tables = vec![TableId::Three];
    s.rows = Some(vec!["Oracle".into()]);
    run(s.clone());
    let mut t = s.clone();
    t.out_dir = scratch("mg-b");
    t.gamma = 0.95;
    run(t.clone());
    let mut m = s.clone();
    m.out_dir = scratch("mg-out");
    let e = lab::merge(&Plan::build(m).unwrap(), &[s.out_dir, t.out_dir])
        .err()
        .unwrap()
        .to_string();
    assert!(e.contains("field gamma") && e.contains("mg-b"), "{e}");
}

/// Issue 13, case 5: a finished table is not recomputed because another was interrupted.
#[test]
fn resume_keeps_a_finished_table_when_the_other_was_interrupted() {
    let dir = scratch("resume-tables");
    let mut s = spec(dir.clone(), None);
    s.rows = Some(vec!["PVF".into(), "PVF+SF".into(), "PSM+SF".into()]);
    s.seeds = 1;
    let (first, _) = run(s.clone());
    // "Interrupt" Table 4: drop its PSM+SF records from disk.
    let t4 = dir.join("table4.csv");
    let kept: Vec<Record> = report::read_raw(&t4)
        .unwrap()
        .into_iter()
        .filter(|r| r.row != "PSM+SF")
        .collect();
    report::write_raw(&t4, &kept).unwrap();
    let cache = RepCache::new();
    let second = lab::run(&Plan::build(s).unwrap(), &cache).unwrap();
    // Only psm trained again; Table 3 is untouched, measured times included.
    let learners: Vec<&str> = cache.trainings().iter().map(|k| k.learner).collect();
    assert_eq!(learners, vec!["psm"]);
    let t3 = |rs: &[Record]| -> Vec<Record> {
        rs.iter()
            .filter(|r| r.table == TableId::Three && r.status != Status::NotImplemented)
            .map(|r| Record {
                task_seconds: Vec::new(),
                task_accuracy: Vec::new(),
                task_return: Vec::new(),
                ..r.clone()
            })
            .collect()
    };
    assert_eq!(t3(&first), t3(second.records(TableId::Three)));
    assert!(
        second
            .records(TableId::Four)
            .iter()
            .any(|r| r.row == "PSM+SF" && r.is_ok())
    );
}

/// Issue 10: in the committed CSVs every (learner, seed) carries exactly one training. Files
/// written before `train_s` had its own column (it sat in the diagnostics) are reported and
/// skipped; the lead regenerates them with this runner.
#[test]
fn committed_csvs_carry_one_training_per_learner_and_seed() {
    for dir in ["results", "results/quick"] {
        let mut records = Vec::new();
        for stem in ["table3", "table4", "beyond"] {
            records
                .extend(report::read_raw(&PathBuf::from(dir).join(format!("{stem}.csv"))).unwrap());
        }
        let trained: Vec<Record> = records
            .into_iter()
            .filter(|r| r.status != Status::NotImplemented)
            .collect();
        if trained.iter().all(|r| r.train_s.is_none()) {
            eprintln!("{dir}: written before the train_s column; not checked");
            continue;
        }
        for (k, v) in trainings(&trained) {
            assert_eq!(v.len(), 1, "{dir}: {k:?} has {} trainings", v.len());
        }
    }
}

/// Typed records meet strings only at the CSV boundary: every committed raw CSV, read into
/// records (typed suite, curve points, diagnostics) and written back, is the same file byte
/// for byte, and a record read back equals the one written.
#[test]
fn committed_raw_csvs_round_trip_byte_for_byte_through_typed_records() {
    let mut files = 0;
    for path in [
        "results/table3.csv",
        "results/table4.csv",
        "results/beyond.csv",
        "results/quick/table3.csv",
        "results/quick/table4.csv",
        "results/byo/beyond.csv",
    ] {
        let path = PathBuf::from(path);
        if !path.is_file() {
            continue;
        }
        files += 1;
        let bytes = std::fs::read(&path).unwrap();
        let records = report::parse_raw(&bytes, &path.display().to_string()).unwrap();
        let curves = records.iter().filter(|r| !r.curve.is_empty()).count();
        let diagnostics = records.iter().filter(|r| !r.diagnostics.is_empty()).count();
        let out = scratch("round-trip").join("raw.csv");
        report::write_raw(&out, &records).unwrap();
        let back = std::fs::read(&out).unwrap();
        assert!(
            back == bytes,
            "{}: written back differs ({} records, {curves} with a curve, {diagnostics} with diagnostics)",
            path.display(),
            records.len()
        );
        let again = report::parse_raw(&back, "again").unwrap();
        assert_eq!(again, records, "{}", path.display());
    }
    assert!(files >= 4, "the committed raw CSVs are missing");
}

/// A curve or diagnostics cell that is not in the column's format is an error naming the
/// file, line and column, not a panic and not a silently dropped value.
#[test]
fn malformed_curve_and_diagnostics_cells_are_errors_naming_the_column() {
    let bytes = std::fs::read("results/quick/table3.csv").unwrap();
    let text = String::from_utf8(bytes).unwrap();
    let records = report::parse_raw(text.as_bytes(), "committed").unwrap();
    let with_curve = records.iter().find(|r| !r.curve.is_empty()).unwrap();
    let with_diag = records.iter().find(|r| !r.diagnostics.is_empty()).unwrap();
    for (mut r, what) in [
        (with_curve.clone(), "curve"),
        (with_diag.clone(), "diagnostics"),
    ] {
        let out = scratch("malformed").join("raw.csv");
        report::write_raw(&out, std::slice::from_ref(&r)).unwrap();
        let good = std::fs::read_to_string(&out).unwrap();
        let cell = match what {
            "curve" => {
                let c = good
                    .split(',')
                    .find(|f| f.contains('|') || f.matches(':').count() == 2);
                c.unwrap().to_string()
            }
            _ => {
                r.curve.clear();
                let c = good.split(',').find(|f| f.contains('=')).unwrap();
                c.to_string()
            }
        };
        let bad = good.replacen(&cell, "oops", 1);
        let e = report::parse_raw(bad.as_bytes(), "bad.csv")
            .unwrap_err()
            .to_string();
        assert!(e.contains("bad.csv") && e.contains("line 2"), "{what}: {e}");
        assert!(
            e.contains(&format!("column {what}")) && e.contains("oops"),
            "{what}: {e}"
        );
    }
}
