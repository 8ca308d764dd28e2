//! Result files: the raw CSV (one record per row, seed and suite), the summary CSV and the
//! Markdown table (mean +- standard error over seeds, the paper's number beside each cell).
//! Every file is written atomically.

use super::Plan;
use super::tables::TableRow;
use crate::error::{Error, Result};
use crate::io::write_atomic;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// One (row, seed, suite) result. Everything but `inference_seconds_per_task` and the
/// `train_s` diagnostic is deterministic for a given seed.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Record {
    pub table: u8,
    pub row: String,
    pub learner: String,
    pub inference: String,
    pub profile: String,
    pub seed: usize,
    pub suite: String,
    pub n_tasks: usize,
    pub status: String,
    pub accuracy: Option<f64>,
    pub normalised_return: Option<f64>,
    pub trainable_params: Option<u64>,
    pub inference_seconds_per_task: Option<f64>,
    /// Relative Frobenius error of the predicted successor measure of the acting policy
    /// against the exact one, over free states, where the family predicts one.
    pub sm_error: Option<f64>,
    /// Mean accuracy of the row's exact ceiling ([`crate::ceiling`]); empty where the row has
    /// none below the optimum.
    pub ceiling: Option<f64>,
    /// Probes ([`super::probes`]): predicted over optimal mean `Q`, the fraction of `(s, a)`
    /// whose predicted `Q` exceeds `Q*`, and goal-task accuracy by distance to the goal.
    pub pred_return_ratio: Option<f64>,
    pub overshoot_frac: Option<f64>,
    pub acc_goal_near: Option<f64>,
    pub acc_goal_mid: Option<f64>,
    pub acc_goal_far: Option<f64>,
    /// Learning curve of TD-trained rows ([`super::probes::curve`]): `step:accuracy:sm_error`
    /// per snapshot, `|`-separated, on the suite's curve subset of tasks.
    pub curve: String,
    pub diagnostics: String,
    /// Inference seconds of each task (kept in memory for `urlab bench`, not written).
    #[serde(skip)]
    pub task_seconds: Vec<f64>,
}

impl Record {
    pub fn empty(
        table: u8,
        row: &TableRow,
        seed: usize,
        suite: &str,
        n_tasks: usize,
        status: String,
        profile: &str,
    ) -> Self {
        Record {
            table,
            row: row.label.to_string(),
            learner: row.learner.to_string(),
            inference: row.inference.to_string(),
            profile: profile.to_string(),
            seed,
            suite: suite.to_string(),
            n_tasks,
            status,
            accuracy: None,
            normalised_return: None,
            trainable_params: None,
            inference_seconds_per_task: None,
            sm_error: None,
            ceiling: None,
            pred_return_ratio: None,
            overshoot_frac: None,
            acc_goal_near: None,
            acc_goal_mid: None,
            acc_goal_far: None,
            curve: String::new(),
            diagnostics: String::new(),
            task_seconds: Vec::new(),
        }
    }
    pub fn is_ok(&self) -> bool {
        self.status == "ok"
    }
}

/// Reads a raw CSV; a missing file is an empty list.
pub fn read_raw(path: &Path) -> Result<Vec<Record>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let mut reader = csv::Reader::from_path(path).map_err(|e| Error::io(path, e))?;
    let mut out = Vec::new();
    for (i, rec) in reader.deserialize().enumerate() {
        let rec: Record =
            rec.map_err(|e| Error::Input(format!("{}, line {}: {e}", path.display(), i + 2)))?;
        out.push(rec);
    }
    Ok(out)
}

fn to_csv_bytes<T: Serialize>(rows: &[T]) -> Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)
            .map_err(|e| Error::Failed(format!("csv: {e}")))?;
    }
    w.into_inner()
        .map_err(|e| Error::Failed(format!("csv: {e}")))
}

pub fn write_raw(path: &Path, records: &[Record]) -> Result<()> {
    write_atomic(path, &to_csv_bytes(records)?)
}

/// Table order, then seed, then suite order.
pub fn sort_records(records: &mut [Record], plan: &Plan) {
    let row_pos = |r: &Record| {
        plan.rows
            .iter()
            .position(|p| p.row.label == r.row)
            .unwrap_or(usize::MAX)
    };
    let suite_pos = |r: &Record| {
        plan.suites
            .iter()
            .position(|(s, _)| s.name == r.suite)
            .unwrap_or(usize::MAX)
    };
    records.sort_by_key(|r| (row_pos(r), r.seed, suite_pos(r)));
}

/// Mean and standard error (sample standard deviation / sqrt(n); 0 for one value).
pub fn mean_se(xs: &[f64]) -> (f64, f64) {
    let n = xs.len() as f64;
    let mean = xs.iter().sum::<f64>() / n;
    if xs.len() < 2 {
        return (mean, 0.0);
    }
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    (mean, (var / n).sqrt())
}

/// The progress line printed when a (row, seed) finishes.
pub fn one_line(label: &str, seed: usize, recs: &[Record]) -> String {
    let cells: Vec<String> = recs
        .iter()
        .map(|r| match r.accuracy {
            Some(a) => format!("{} {a:.3}", r.suite),
            None => format!("{} {}", r.suite, r.status),
        })
        .collect();
    format!("{label} seed {seed}: {}", cells.join(", "))
}

/// One line of the summary CSV.
#[derive(Serialize, Debug)]
pub struct SummaryRow {
    pub table: u8,
    pub row: String,
    pub learner: String,
    pub inference: String,
    pub suite: String,
    pub status: String,
    pub n_seeds: usize,
    pub accuracy_mean: Option<f64>,
    pub accuracy_se: Option<f64>,
    pub return_mean: Option<f64>,
    pub return_se: Option<f64>,
    pub trainable_params: Option<u64>,
    pub inference_seconds_per_task: Option<f64>,
    pub sm_error_mean: Option<f64>,
    /// Mean over seeds of the exact ceiling's accuracy ([`Record::ceiling`]).
    pub ceiling_mean: Option<f64>,
    pub paper_accuracy: Option<f64>,
}

fn fmt_cell(mean_se: Option<(f64, f64)>, paper: Option<f64>) -> String {
    let ours = match mean_se {
        Some((m, se)) => format!("{m:.3} ± {se:.3}"),
        None => "—".into(),
    };
    match paper {
        Some(p) => format!("{ours} ({p:.3})"),
        None => ours,
    }
}

/// Writes `table{N}_summary.csv` and `table{N}.md`.
pub fn write_summary(plan: &Plan, records: &[Record]) -> Result<()> {
    let table = plan.spec.table;
    let mut summary = Vec::new();
    let mut md = format!(
        "# Table {table} (profile `{}`, {} seeds, gamma {})\n\n\
         Each cell: our mean ± standard error over seeds (the paper's value). Accuracy is the fraction of \
         free states whose action is optimal; Overall is the mean of Goal and RNI. Trainable params and \
         inference seconds per task are for the reward-based phase.\n\n\
         | Row | Pair | Goal | RNI | Overall | Ceiling (goal / rni) | Trainable params | Inference s/task (paper wall s) | Normalised return (goal / rni) | SM error |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
        plan.spec.profile.name, plan.spec.seeds, plan.spec.gamma
    );
    let mut notes = Vec::new();
    for pr in &plan.rows {
        let row = &pr.row;
        let pair = format!("`{}` + `{}`", row.learner, row.inference);
        let of_row: Vec<&Record> = records.iter().filter(|r| r.row == row.label).collect();
        let implemented =
            pr.entries.is_some() && !of_row.iter().any(|r| r.status == "not implemented");
        if !implemented || of_row.is_empty() {
            let what = if implemented {
                "not run"
            } else {
                "not implemented"
            };
            md.push_str(&format!(
                "| {} | {pair} | {what} | {what} | {what} | — | — | — | — | — |\n",
                row.label
            ));
            for (s, _) in &plan.suites {
                summary.push(SummaryRow {
                    table,
                    row: row.label.into(),
                    learner: row.learner.into(),
                    inference: row.inference.into(),
                    suite: s.name.clone(),
                    status: what.into(),
                    n_seeds: 0,
                    accuracy_mean: None,
                    accuracy_se: None,
                    return_mean: None,
                    return_se: None,
                    trainable_params: None,
                    inference_seconds_per_task: None,
                    sm_error_mean: None,
                    ceiling_mean: None,
                    paper_accuracy: None,
                });
            }
            continue;
        }
        let mut suite_cells = Vec::new();
        let mut per_seed_acc: Vec<Vec<Option<f64>>> = Vec::new();
        let mut outside = false;
        let mut params = None;
        let mut seconds = Vec::new();
        let mut sm = Vec::new();
        let mut returns = Vec::new();
        let mut ceilings = Vec::new();
        for (si, (s, _)) in plan.suites.iter().enumerate() {
            let recs: Vec<&&Record> = of_row.iter().filter(|r| r.suite == s.name).collect();
            let ok: Vec<&&Record> = recs.iter().copied().filter(|r| r.is_ok()).collect();
            let status = if ok.len() == recs.len() && !recs.is_empty() {
                "ok".to_string()
            } else {
                recs.iter()
                    .find(|r| !r.is_ok())
                    .map(|r| r.status.clone())
                    .unwrap_or_else(|| "missing".into())
            };
            if status.starts_with("outside task class") {
                outside = true;
            }
            let acc: Vec<f64> = ok.iter().filter_map(|r| r.accuracy).collect();
            let ret: Vec<f64> = ok.iter().filter_map(|r| r.normalised_return).collect();
            let sm_vals: Vec<f64> = ok.iter().filter_map(|r| r.sm_error).collect();
            let ceil_vals: Vec<f64> = ok.iter().filter_map(|r| r.ceiling).collect();
            let ceiling_mean = (!ceil_vals.is_empty())
                .then(|| ceil_vals.iter().sum::<f64>() / ceil_vals.len() as f64);
            ceilings.push(
                ceiling_mean
                    .map(|c| format!("{c:.3}"))
                    .unwrap_or_else(|| "—".into()),
            );
            for r in &ok {
                params = params.max(r.trainable_params);
                seconds.extend(r.inference_seconds_per_task);
            }
            sm.extend(sm_vals.iter().copied());
            for r in recs.iter() {
                while per_seed_acc.len() <= r.seed {
                    per_seed_acc.push(vec![None; plan.suites.len()]);
                }
                per_seed_acc[r.seed][si] = if r.is_ok() {
                    r.accuracy
                } else if r.status.starts_with("outside task class") {
                    Some(0.0)
                } else {
                    None
                };
            }
            let paper = row.paper.map(|p| if si == 0 { p.goal } else { p.rni });
            let ms = (!acc.is_empty()).then(|| mean_se(&acc));
            let rs = (!ret.is_empty()).then(|| mean_se(&ret));
            returns.push(
                rs.map(|(m, _)| format!("{m:.3}"))
                    .unwrap_or_else(|| "—".into()),
            );
            suite_cells.push(if status == "ok" {
                fmt_cell(ms, paper)
            } else if status.starts_with("outside task class") {
                format!(
                    "outside task class ({})",
                    paper.map(|p| format!("{p:.3}")).unwrap_or_default()
                )
            } else {
                format!("{status}")
            });
            summary.push(SummaryRow {
                table,
                row: row.label.into(),
                learner: row.learner.into(),
                inference: row.inference.into(),
                suite: s.name.clone(),
                status,
                n_seeds: acc.len(),
                accuracy_mean: ms.map(|x| x.0),
                accuracy_se: ms.map(|x| x.1),
                return_mean: rs.map(|x| x.0),
                return_se: rs.map(|x| x.1),
                trainable_params: ok.iter().filter_map(|r| r.trainable_params).max(),
                inference_seconds_per_task: (!ok.is_empty()).then(|| {
                    ok.iter()
                        .filter_map(|r| r.inference_seconds_per_task)
                        .sum::<f64>()
                        / ok.len() as f64
                }),
                sm_error_mean: (!sm_vals.is_empty())
                    .then(|| sm_vals.iter().sum::<f64>() / sm_vals.len() as f64),
                ceiling_mean,
                paper_accuracy: paper,
            });
        }
        let overall: Vec<f64> = per_seed_acc
            .iter()
            .filter(|v| v.iter().all(Option::is_some))
            .map(|v| v.iter().map(|x| x.unwrap()).sum::<f64>() / v.len() as f64)
            .collect();
        let mut overall_cell = fmt_cell(
            (!overall.is_empty()).then(|| mean_se(&overall)),
            row.paper.map(|p| p.overall),
        );
        if outside {
            overall_cell.push_str(" †");
            notes.push(format!(
                "† {}: a suite outside the family's task class is counted as 0 in Overall, as the paper does.",
                row.label
            ));
        }
        let params_cell = match (params, row.paper) {
            (Some(p), Some(pp)) => format!("{p} ({})", pp.params),
            (Some(p), None) => p.to_string(),
            (None, _) => "—".into(),
        };
        let secs_cell = match (seconds.is_empty(), row.paper) {
            (false, Some(pp)) => format!(
                "{:.4} ({:.2})",
                seconds.iter().sum::<f64>() / seconds.len() as f64,
                pp.wall_seconds
            ),
            (false, None) => format!("{:.4}", seconds.iter().sum::<f64>() / seconds.len() as f64),
            (true, _) => "—".into(),
        };
        let sm_cell = if sm.is_empty() {
            "—".into()
        } else {
            format!("{:.3}", sm.iter().sum::<f64>() / sm.len() as f64)
        };
        md.push_str(&format!(
            "| {} | {pair} | {} | {} | {overall_cell} | {} | {params_cell} | {secs_cell} | {} | {sm_cell} |\n",
            row.label,
            suite_cells[0],
            suite_cells.get(1).cloned().unwrap_or_default(),
            ceilings.join(" / "),
            returns.join(" / ")
        ));
    }
    if !notes.is_empty() {
        md.push('\n');
        for n in notes {
            md.push_str(&n);
            md.push('\n');
        }
    }
    md.push_str(
        "\nThe paper reports wall-clock seconds of its inference phase on its own hardware; ours are seconds per \
         task measured here (see `results/inference_cost.csv` where present). SM error: relative Frobenius error \
         of the predicted successor measure of the acting policy against the exact one, over free states \
         (at the discount the family trained at, where it has its own `train_gamma`). Ceiling: accuracy of the \
         row's exact ceiling, the policy the family acts with when its own assumption is kept and its learning \
         is exact, on the true dynamics (`src/ceiling.rs`); — where the row has none below the optimum \
         (value-based heads and exact rows).\n",
    );
    let dir = &plan.spec.out_dir;
    write_atomic(
        &dir.join(format!("table{table}_summary.csv")),
        &to_csv_bytes(&summary)?,
    )?;
    write_atomic(&dir.join(format!("table{table}.md")), md.as_bytes())
}

/// A record with its measured-time fields blanked: what must be reproduced byte for byte.
pub fn deterministic_part(r: &Record) -> Record {
    let mut r = r.clone();
    r.inference_seconds_per_task = None;
    r.task_seconds.clear();
    r.diagnostics = r
        .diagnostics
        .split(';')
        .filter(|d| !d.starts_with("train_s="))
        .collect::<Vec<_>>()
        .join(";");
    r
}

/// Compares two runs byte for byte outside measured times; the error names the first difference.
pub fn compare_deterministic(expected: &[Record], actual: &[Record], origin: &str) -> Result<()> {
    let a = to_csv_bytes(&expected.iter().map(deterministic_part).collect::<Vec<_>>())?;
    let b = to_csv_bytes(&actual.iter().map(deterministic_part).collect::<Vec<_>>())?;
    if a == b {
        return Ok(());
    }
    let (a, b) = (String::from_utf8_lossy(&a), String::from_utf8_lossy(&b));
    for (i, (x, y)) in a.lines().zip(b.lines()).enumerate() {
        if x != y {
            return Err(Error::Failed(format!(
                "{origin}, line {}: committed\n  {x}\nbut this run gives\n  {y}",
                i + 1
            )));
        }
    }
    Err(Error::Failed(format!(
        "{origin}: committed results have {} lines, this run {}",
        a.lines().count(),
        b.lines().count()
    )))
}
