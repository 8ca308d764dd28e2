//! The committed default-profile results are complete and accounted for: every row of Tables 3
//! and 4 ran on every seed (no "not implemented", no failure), and `results/NOTES.md` has a
//! line `**<row> <Goal|RNI|Overall>**` for every cell more than 0.05 from the paper. That line
//! states our committed number (`ours X.XXX`) and says which kind of gap it is ("assumption (",
//! "training (", "training or assumption (", "the paper is below our learner (") against the
//! reference of the row's kind: its exact-learning limit or bound (the committed ceiling), the
//! tabular limit of a value-based head, or "no limit known" (`lab::report::value_based`,
//! `lab::report::ceiling_kind`).

use std::collections::BTreeMap;
use urlab::ceiling::CeilingKind;
use urlab::lab::report::{self, Status};
use urlab::lab::tables;

const FAR: f64 = 0.05;

/// (row, suite) -> (status, accuracy mean, ceiling mean) from a committed summary CSV.
type Summary = BTreeMap<(String, String), (String, Option<f64>, Option<f64>)>;

fn summary(table: u8) -> Summary {
    summary_at(&format!("results/table{table}_summary.csv"))
}

fn summary_at(path: &str) -> Summary {
    let mut reader = csv::Reader::from_path(&path)
        .unwrap_or_else(|e| panic!("{path}: {e} (run `urlab reproduce`)"));
    let path = path.to_string();
    let headers = reader.headers().unwrap();
    let col = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("{path}: no column {name}"))
    };
    let (row, suite, status, acc, ceil) = (
        col("row"),
        col("suite"),
        col("status"),
        col("accuracy_mean"),
        col("ceiling_mean"),
    );
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            let a = r[acc].parse::<f64>().ok();
            let c = r[ceil].parse::<f64>().ok();
            (
                (r[row].to_string(), r[suite].to_string()),
                (r[status].to_string(), a, c),
            )
        })
        .collect()
}

#[test]
fn committed_results_fill_every_row_and_notes_explain_every_far_cell() {
    let notes = std::fs::read_to_string("results/NOTES.md").expect("results/NOTES.md");
    let mut missing = Vec::new();
    let mut wrong = Vec::new();
    for t in [3u8, 4] {
        let s = summary(t);
        for row in tables::table(t).unwrap() {
            let mut acc = Vec::new();
            let mut ceilings = Vec::new();
            for suite in ["goal", "rni"] {
                let (status, mean, ceiling) = s
                    .get(&(row.label.to_string(), suite.to_string()))
                    .unwrap_or_else(|| {
                        panic!("table {t}: row {} suite {suite} missing", row.label)
                    });
                let parsed: Status = status
                    .parse()
                    .unwrap_or_else(|e| panic!("table {t} row {} suite {suite}: {e}", row.label));
                let value = match parsed {
                    Status::OutsideTaskClass(_) => 0.0,
                    Status::Ok => mean.unwrap(),
                    other => panic!("table {t} row {} suite {suite}: {other}", row.label),
                };
                acc.push(value);
                ceilings.push(*ceiling);
            }
            let Some(p) = row.paper else { continue };
            let overall = (acc[0] + acc[1]) / 2.0;
            for (cell, ours, paper) in [
                ("Goal", acc[0], p.goal),
                ("RNI", acc[1], p.rni),
                ("Overall", overall, p.overall),
            ] {
                let key = format!("**{} {cell}**", row.label);
                if (ours - paper).abs() <= FAR {
                    continue;
                }
                let Some(line) = notes.lines().find(|l| l.contains(&key)) else {
                    missing.push(format!("{key} ours {ours:.3} paper {paper:.3} (table {t})"));
                    continue;
                };
                if !line.contains(&format!("ours {ours:.3}")) {
                    wrong.push(format!("{key}: the committed value is {ours:.3}: {line}"));
                }
                let kinds = [
                    "assumption (",
                    "training (",
                    "training or assumption (",
                    "the paper is below our learner (",
                ];
                if !kinds.iter().any(|k| line.contains(k)) {
                    wrong.push(format!("{key}: says none of {kinds:?}: {line}"));
                }
                let ceiling = match cell {
                    "Goal" => ceilings[0],
                    "RNI" => ceilings[1],
                    _ => ceilings[0].zip(ceilings[1]).map(|(g, r)| (g + r) / 2.0),
                };
                // The reference it is read against, by kind (scripts/notes_bullets.py).
                let reference = match ceiling {
                    Some(c) => match report::ceiling_kind(row.learner, row.inference) {
                        CeilingKind::Bound => format!("bound {c:.3}"),
                        CeilingKind::Limit => format!("exact-learning limit {c:.3}"),
                    },
                    None if report::value_based(row.learner, row.inference) => {
                        "value-based: the tabular limit is 1.000".to_string()
                    }
                    None => "no limit known".to_string(),
                };
                if !line.contains(&reference) {
                    wrong.push(format!(
                        "{key}: the committed reference is {reference:?}: {line}"
                    ));
                }
            }
        }
    }
    let todo: Vec<&str> = notes
        .lines()
        .filter(|l| l.starts_with("- ") && l.contains(": TODO"))
        .collect();
    assert!(
        todo.is_empty(),
        "results/NOTES.md rows without their explanation (scripts/notes_bullets.py leaves TODO):\n{}",
        todo.join("\n")
    );
    assert!(
        missing.is_empty(),
        "results/NOTES.md does not account for:\n{}",
        missing.join("\n")
    );
    assert!(
        wrong.is_empty(),
        "results/NOTES.md lines do not hold to the committed results:\n{}",
        wrong.join("\n")
    );
}

/// The mean over the committed records of one table of a `;`-separated diagnostics key.
fn diagnostic_mean(table: u8, row: &str, suite: &str, key: &str) -> Option<f64> {
    let path = format!("results/table{table}.csv");
    let mut reader = csv::Reader::from_path(&path).unwrap();
    let headers = reader.headers().unwrap().clone();
    let col = |n: &str| headers.iter().position(|h| h == n).unwrap();
    let (r_row, r_suite, r_diag) = (col("row"), col("suite"), col("diagnostics"));
    let v: Vec<f64> = reader
        .records()
        .map(|r| r.unwrap())
        .filter(|r| &r[r_row] == row && &r[r_suite] == suite)
        .filter_map(|r| {
            r[r_diag].split(';').find_map(|kv| {
                kv.strip_prefix(&format!("{key}="))
                    .map(|v| v.parse::<f64>().unwrap())
            })
        })
        .collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Hand-written NOTES numbers that quote the committed tables are held to them: PSM's centre
/// (`psm_centre_acc`) and the 1-step (exact) row's accuracies.
#[test]
fn hand_written_numbers_follow_the_committed_tables() {
    let notes = std::fs::read_to_string("results/NOTES.md").unwrap();
    let mut wrong = Vec::new();
    if let (Some(g), Some(r)) = (
        diagnostic_mean(3, "PSM", "goal", "psm_centre_acc"),
        diagnostic_mean(3, "PSM", "rni", "psm_centre_acc"),
    ) {
        let phrase = format!("greedy on the centre alone scores {g:.3} goal / {r:.3} RNI");
        if !notes.contains(&phrase) {
            wrong.push(phrase);
        }
    }
    let s = summary(3);
    if let (Some((_, Some(g), _)), Some((_, Some(r), _))) = (
        s.get(&("1-step (exact)".to_string(), "goal".to_string())),
        s.get(&("1-step (exact)".to_string(), "rni".to_string())),
    ) {
        let phrase = format!("{g:.3} goal / {r:.3} RNI) is the baseline");
        if !notes.contains(&phrase) {
            wrong.push(phrase);
        }
    }
    assert!(
        wrong.is_empty(),
        "results/NOTES.md does not say (from the CSVs): {wrong:?}"
    );
}

/// Every decimal number (`d.dd` or `d.ddd`) a hand-written NOTES paragraph (`- ROW: ...`) or
/// the results narrative (`results/README.md`) quotes occurs, at its quoted precision, in a committed result file (the tables and
/// summaries, `results/quick/`, `results/ablations/`, `tuning.md`, `ablations.md`, ...): a
/// paragraph cannot keep a number that no committed result holds (e.g. one from before a rerun).
#[test]
fn hand_written_paragraph_numbers_occur_in_committed_results() {
    fn numbers(text: &str) -> Vec<String> {
        let mut out = Vec::new();
        for tok in text.split(|c: char| !(c.is_ascii_digit() || c == '.' || c == '-' || c == 'e')) {
            let tok = tok.trim_matches(|c: char| c == '.' || c == '-');
            if tok.contains('.') {
                if let Ok(v) = tok.parse::<f64>() {
                    out.push(format!("{v:.2}"));
                    out.push(format!("{v:.3}"));
                }
            }
        }
        out
    }
    let mut known = std::collections::HashSet::new();
    let mut dirs = vec![std::path::PathBuf::from("results")];
    while let Some(d) = dirs.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                dirs.push(p);
            } else if p
                .file_name()
                .is_some_and(|n| n != "NOTES.md" && n != "README.md")
                && p.extension().is_some_and(|x| x == "csv" || x == "md")
            {
                known.extend(numbers(&std::fs::read_to_string(&p).unwrap()));
            }
        }
    }
    let notes = std::fs::read_to_string("results/NOTES.md").unwrap();
    let narrative = std::fs::read_to_string("results/README.md").unwrap();
    let mut missing = Vec::new();
    let lines = notes
        .lines()
        .filter(|l| l.starts_with("- "))
        .chain(narrative.lines());
    for line in lines {
        for w in line.split(|c: char| {
            c.is_whitespace()
                || c == '('
                || c == ')'
                || c == ','
                || c == ';'
                || c == ':'
                || c == '/'
        }) {
            let w = w.trim_end_matches('.');
            let digits: Vec<&str> = w.split('.').collect();
            let quoted = digits.len() == 2
                && digits[0].len() == 1
                && digits[0].chars().all(|c| c.is_ascii_digit())
                && (2..=3).contains(&digits[1].len())
                && digits[1].chars().all(|c| c.is_ascii_digit());
            if quoted && !known.contains(w) {
                missing.push(format!("{w} in {:?}", &line[..line.len().min(40)]));
            }
        }
    }
    assert!(
        missing.is_empty(),
        "results/NOTES.md or results/README.md quotes numbers no committed result file holds: {missing:?}"
    );
}

/// The paper-profile paragraphs of NOTES (`- Paper-profile ...`) quote `results/paper/`: every
/// `ROW a / b` (goal / RNI) or `ROW a on goal tasks` they contain equals that row's committed
/// accuracy to three decimals.
#[test]
fn paper_profile_paragraphs_quote_results_paper() {
    let notes = std::fs::read_to_string("results/NOTES.md").unwrap();
    let mut acc: BTreeMap<(String, String), f64> = BTreeMap::new();
    for t in [3, 4] {
        for ((row, suite), (_, a, _)) in summary_at(&format!("results/paper/table{t}_summary.csv"))
        {
            if let Some(a) = a {
                acc.insert((row, suite), a);
            }
        }
    }
    let mut labels: Vec<&str> = acc.keys().map(|(r, _)| r.as_str()).collect();
    labels.sort_by_key(|l| std::cmp::Reverse(l.len()));
    labels.dedup();
    let paragraphs: Vec<&str> = notes
        .lines()
        .filter(|l| l.starts_with("- Paper-profile"))
        .collect();
    assert_eq!(
        paragraphs.len(),
        2,
        "the two paper-profile paragraphs of results/NOTES.md"
    );
    let (mut checked, mut wrong) = (0, Vec::new());
    for p in paragraphs {
        let mut taken = vec![false; p.len()];
        for label in &labels {
            for (i, _) in p.match_indices(&format!("{label} ")) {
                let before = p[..i].chars().next_back();
                if taken[i] || before.is_some_and(|c| c.is_alphanumeric() || c == '+') {
                    continue;
                }
                let rest = &p[i + label.len() + 1..];
                let nums: Vec<&str> = rest.split_whitespace().take(3).collect();
                let Some(goal) = nums
                    .first()
                    .and_then(|n| n.trim_end_matches(',').parse::<f64>().ok())
                else {
                    continue;
                };
                taken[i..i + label.len()].iter_mut().for_each(|t| *t = true);
                let mut quoted = vec![("goal", goal)];
                if nums.get(1) == Some(&"/")
                    && let Some(rni) = nums
                        .get(2)
                        .and_then(|n| n.trim_end_matches(',').parse::<f64>().ok())
                {
                    quoted.push(("rni", rni));
                }
                for (suite, v) in quoted {
                    checked += 1;
                    match acc.get(&(label.to_string(), suite.to_string())) {
                        Some(a) if format!("{a:.3}") == format!("{v:.3}") => {}
                        other => wrong.push(format!(
                            "{label} {suite}: NOTES {v:.3}, results/paper {other:?}"
                        )),
                    }
                }
            }
        }
    }
    assert!(checked >= 16, "only {checked} quoted numbers found");
    assert!(
        wrong.is_empty(),
        "paper-profile NOTES differ from results/paper: {wrong:?}"
    );
}

/// `(old, new)` CPU-seconds of `job` in `results/cost_side_by_side.csv`: the mean of its lines
/// for each binary (repeated side-by-side runs are one line each).
fn side_by_side(job: &str) -> (f64, f64) {
    let path = "results/cost_side_by_side.csv";
    let mut reader = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let (mut old, mut new) = (Vec::new(), Vec::new());
    for rec in reader.records() {
        let rec = rec.unwrap();
        if &rec[0] != job {
            continue;
        }
        let cpu: f64 = rec[4].parse().unwrap();
        match &rec[1] {
            "old" => old.push(cpu),
            "new" => new.push(cpu),
            other => panic!("{path}: binary {other}"),
        }
    }
    let mean = |v: &[f64], which: &str| {
        assert!(!v.is_empty(), "{path}: no {which} {job}");
        v.iter().sum::<f64>() / v.len() as f64
    };
    (mean(&old, "old"), mean(&new, "new"))
}

#[test]
fn readme_costs_follow_the_cost_files() {
    // Words joined by single spaces, so line breaks do not matter.
    let readme = std::fs::read_to_string("README.md").unwrap();
    let readme = readme.split_whitespace().collect::<Vec<_>>().join(" ");
    for job in ["main", "quick"] {
        let (old, new) = side_by_side(job);
        let line = format!(
            "{job}: {new:.0} against {old:.0} CPU-seconds, {:.2}x less",
            old / new
        );
        assert!(readme.contains(&line), "README.md lacks \"{line}\"");
    }
    let mut reader = csv::Reader::from_path("results/cost_main_job.csv").unwrap();
    let cpu: f64 = reader
        .records()
        .map(|r| r.unwrap())
        .find(|r| &r[0] == "run")
        .map(|r| r[15].parse().unwrap())
        .expect("results/cost_main_job.csv: no run line");
    let line = format!("The main job costs {cpu:.0} CPU-seconds");
    assert!(readme.contains(&line), "README.md lacks \"{line}\"");
}
