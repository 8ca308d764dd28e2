//! The committed default-profile results are complete and accounted for: every row of Tables 3
//! and 4 ran on every seed (no "not implemented", no failure), and `results/NOTES.md` has a
//! line `**<row> <Goal|RNI|Overall>**` for every cell more than 0.05 from the paper.

use std::collections::BTreeMap;
use urlab::lab::tables;

const FAR: f64 = 0.05;

/// (row, suite) -> (status, accuracy mean) from a committed summary CSV.
fn summary(table: u8) -> BTreeMap<(String, String), (String, Option<f64>)> {
    let path = format!("results/table{table}_summary.csv");
    let mut reader = csv::Reader::from_path(&path)
        .unwrap_or_else(|e| panic!("{path}: {e} (run `urlab reproduce`)"));
    let headers = reader.headers().unwrap().clone();
    let col = |name: &str| {
        headers
            .iter()
            .position(|h| h == name)
            .unwrap_or_else(|| panic!("{path}: no column {name}"))
    };
    let (row, suite, status, acc) = (
        col("row"),
        col("suite"),
        col("status"),
        col("accuracy_mean"),
    );
    reader
        .records()
        .map(|r| {
            let r = r.unwrap();
            let a = r[acc].parse::<f64>().ok();
            (
                (r[row].to_string(), r[suite].to_string()),
                (r[status].to_string(), a),
            )
        })
        .collect()
}

#[test]
fn committed_results_fill_every_row_and_notes_explain_every_far_cell() {
    let notes = std::fs::read_to_string("results/NOTES.md").expect("results/NOTES.md");
    let mut missing = Vec::new();
    for t in [3u8, 4] {
        let s = summary(t);
        for row in tables::table(t).unwrap() {
            let mut acc = Vec::new();
            for suite in ["goal", "rni"] {
                let (status, mean) = s
                    .get(&(row.label.to_string(), suite.to_string()))
                    .unwrap_or_else(|| {
                        panic!("table {t}: row {} suite {suite} missing", row.label)
                    });
                let value = if status.starts_with("outside task class") {
                    0.0
                } else {
                    assert_eq!(
                        status, "ok",
                        "table {t} row {} suite {suite}: {status}",
                        row.label
                    );
                    mean.unwrap()
                };
                acc.push(value);
            }
            let Some(p) = row.paper else { continue };
            let overall = (acc[0] + acc[1]) / 2.0;
            for (cell, ours, paper) in [
                ("Goal", acc[0], p.goal),
                ("RNI", acc[1], p.rni),
                ("Overall", overall, p.overall),
            ] {
                let key = format!("**{} {cell}**", row.label);
                if (ours - paper).abs() > FAR && !notes.contains(&key) {
                    missing.push(format!("{key} ours {ours:.3} paper {paper:.3} (table {t})"));
                }
            }
        }
    }
    assert!(
        missing.is_empty(),
        "results/NOTES.md does not account for:\n{}",
        missing.join("\n")
    );
}
