//! Result files: the raw CSV (one record per row, seed and suite), the summary CSV and the
//! Markdown table (mean +- standard error over seeds, the paper's number beside each cell).
//! Every file is written atomically.

use super::provenance::Provenance;
use super::tables::{TableId, TableRow};
use super::{Plan, PlannedTable};
use crate::error::{Error, Result};
use crate::io::write_atomic;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// What became of one (row, seed, suite). Written to the `status` column as `ok`,
/// `not implemented`, `outside task class: WHY` or `failed: WHY`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Status {
    Ok,
    /// The row's learner or inference phase is not registered.
    NotImplemented,
    /// The family declines the suite (e.g. RNI tasks for goal-conditioned RL); Overall counts 0.
    OutsideTaskClass(String),
    /// Training, inference or scoring failed; the row reruns on resume.
    Failed(String),
}

impl Status {
    pub fn is_ok(&self) -> bool {
        matches!(self, Status::Ok)
    }
    pub fn is_outside(&self) -> bool {
        matches!(self, Status::OutsideTaskClass(_))
    }
    /// Whether a resumed run keeps the record (finished results), or reruns it.
    pub fn is_final(&self) -> bool {
        matches!(self, Status::Ok | Status::OutsideTaskClass(_))
    }
}

impl std::fmt::Display for Status {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Status::Ok => f.write_str("ok"),
            Status::NotImplemented => f.write_str("not implemented"),
            Status::OutsideTaskClass(why) => write!(f, "outside task class: {why}"),
            Status::Failed(why) => write!(f, "failed: {why}"),
        }
    }
}

impl std::str::FromStr for Status {
    type Err = String;
    fn from_str(text: &str) -> std::result::Result<Self, String> {
        match text {
            "ok" => Ok(Status::Ok),
            "not implemented" => Ok(Status::NotImplemented),
            _ => {
                if let Some(why) = text.strip_prefix("outside task class: ") {
                    Ok(Status::OutsideTaskClass(why.to_string()))
                } else if let Some(why) = text.strip_prefix("failed: ") {
                    Ok(Status::Failed(why.to_string()))
                } else {
                    Err(format!(
                        "status {text:?} is not ok, not implemented, outside task class: ... or failed: ..."
                    ))
                }
            }
        }
    }
}

impl Serialize for Status {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl<'de> Deserialize<'de> for Status {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        String::deserialize(d)?
            .parse()
            .map_err(serde::de::Error::custom)
    }
}

/// One (row, seed, suite) result. Everything but `inference_seconds_per_task` and `train_s`
/// is deterministic for a given seed. The last eight columns are the record's provenance.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Record {
    pub table: TableId,
    pub row: String,
    pub learner: String,
    pub inference: String,
    pub profile: String,
    pub seed: usize,
    pub suite: String,
    pub n_tasks: usize,
    pub status: Status,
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
    /// Seconds of the (learner, seed) training these results were evaluated on; every record
    /// of one (learner, seed) carries the same value (one training per learner and seed).
    #[serde(default)]
    pub train_s: Option<f64>,
    #[serde(default)]
    pub gamma: Option<f64>,
    #[serde(default)]
    pub map_fingerprint: String,
    #[serde(default)]
    pub goal_fingerprint: String,
    #[serde(default)]
    pub rni_fingerprint: String,
    #[serde(default)]
    pub profile_fingerprint: String,
    #[serde(default)]
    pub n_seeds: Option<usize>,
    #[serde(default)]
    pub urlab_version: String,
    /// Inference seconds of each task (kept in memory for `urlab bench`, not written).
    #[serde(skip)]
    pub task_seconds: Vec<f64>,
}

impl Record {
    /// A record without results (`status` says why), stamped with the run's provenance.
    pub fn empty(
        table: TableId,
        row: &TableRow,
        seed: usize,
        suite: &str,
        n_tasks: usize,
        status: Status,
        prov: &Provenance,
    ) -> Self {
        Record {
            table,
            row: row.label.to_string(),
            learner: row.learner.to_string(),
            inference: row.inference.to_string(),
            profile: prov.profile.clone(),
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
            train_s: None,
            gamma: Some(prov.gamma),
            map_fingerprint: prov.map.clone(),
            goal_fingerprint: prov.goal_tasks.clone(),
            rni_fingerprint: prov.rni_tasks.clone(),
            profile_fingerprint: prov.profile_hash.clone(),
            n_seeds: Some(prov.seeds),
            urlab_version: prov.version.clone(),
            task_seconds: Vec::new(),
        }
    }
    pub fn is_ok(&self) -> bool {
        self.status.is_ok()
    }
    /// The provenance the record carries (empty fields when written by an older urlab).
    pub fn provenance(&self) -> Provenance {
        Provenance {
            profile: self.profile.clone(),
            gamma: self.gamma.unwrap_or(f64::NAN),
            map: self.map_fingerprint.clone(),
            goal_tasks: self.goal_fingerprint.clone(),
            rni_tasks: self.rni_fingerprint.clone(),
            profile_hash: self.profile_fingerprint.clone(),
            seeds: self.n_seeds.unwrap_or(0),
            version: self.urlab_version.clone(),
        }
    }
    /// The same results under another table and row (a pair shared by several rows).
    pub fn relabelled(&self, table: TableId, row: &TableRow) -> Record {
        Record {
            table,
            row: row.label.to_string(),
            ..self.clone()
        }
    }
}

/// Reads a raw CSV; a missing file is an empty list.
pub fn read_raw(path: &Path) -> Result<Vec<Record>> {
    if !path.exists() {
        return Ok(Vec::new());
    }
    let bytes = crate::io::read_input(path, crate::io::MAX_INPUT_BYTES)?;
    parse_raw(&bytes, &path.display().to_string())
}

/// Parses raw-CSV bytes; errors name `origin`, the line and the field.
pub fn parse_raw(bytes: &[u8], origin: &str) -> Result<Vec<Record>> {
    let mut reader = csv::Reader::from_reader(bytes);
    let mut out = Vec::new();
    for rec in reader.deserialize() {
        let rec: Record =
            rec.map_err(|e| Error::Input(format!("{origin}: {}", crate::io::csv_error(&e))))?;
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
pub fn sort_records(records: &mut [Record], plan: &Plan, table: &PlannedTable) {
    let row_pos = |r: &Record| {
        table
            .rows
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
    pub table: TableId,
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

/// Writes `<stem>_summary.csv` and `<stem>.md` of one table. The header reports the
/// provenance the records carry (the run checked that they all agree with it).
pub fn write_summary(plan: &Plan, planned: &PlannedTable, records: &[Record]) -> Result<()> {
    let table: TableId = planned.id;
    let prov = records
        .first()
        .map(Record::provenance)
        .unwrap_or_else(|| plan.provenance.clone());
    let mut summary = Vec::new();
    let mut md = format!(
        "# {} (profile `{}`, {} seeds, gamma {})\n\n\
         Provenance, from the records: map `{}`, goal suite `{}`, RNI suite `{}`, profile `{}` \
         (FNV-1a fingerprints), urlab {}.\n\n\
         Each cell: our mean ± standard error over seeds (the paper's value). Accuracy is the fraction of \
         free states whose action is optimal; Overall is the mean of Goal and RNI. Trainable params and \
         inference seconds per task are for the reward-based phase.\n\n\
         | Row | Pair | Goal | RNI | Overall | Ceiling (goal / rni) | Trainable params | Inference s/task (paper wall s) | Normalised return (goal / rni) | SM error |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
        table.title(),
        prov.profile,
        prov.seeds,
        prov.gamma,
        prov.map,
        prov.goal_tasks,
        prov.rni_tasks,
        prov.profile_hash,
        prov.version,
    );
    let mut notes = Vec::new();
    for pr in &planned.rows {
        let row = &pr.row;
        let pair = format!("`{}` + `{}`", row.learner, row.inference);
        let of_row: Vec<&Record> = records.iter().filter(|r| r.row == row.label).collect();
        let implemented =
            pr.entries.is_some() && !of_row.iter().any(|r| r.status == Status::NotImplemented);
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
        let mut per_seed_acc: std::collections::BTreeMap<usize, Vec<Option<f64>>> =
            std::collections::BTreeMap::new();
        let mut outside = false;
        let mut params = None;
        let mut seconds = Vec::new();
        let mut sm = Vec::new();
        let mut returns = Vec::new();
        let mut ceilings = Vec::new();
        for (si, (s, _)) in plan.suites.iter().enumerate() {
            let recs: Vec<&&Record> = of_row.iter().filter(|r| r.suite == s.name).collect();
            let ok: Vec<&&Record> = recs.iter().copied().filter(|r| r.is_ok()).collect();
            // None: no record of this suite (a shard or `--rows` left it out).
            let status: Option<Status> = if ok.len() == recs.len() && !recs.is_empty() {
                Some(Status::Ok)
            } else {
                recs.iter().find(|r| !r.is_ok()).map(|r| r.status.clone())
            };
            if status.as_ref().is_some_and(Status::is_outside) {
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
                let cells = per_seed_acc
                    .entry(r.seed)
                    .or_insert_with(|| vec![None; plan.suites.len()]);
                cells[si] = if r.is_ok() {
                    r.accuracy
                } else if r.status.is_outside() {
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
            suite_cells.push(match &status {
                Some(Status::Ok) => fmt_cell(ms, paper),
                Some(Status::OutsideTaskClass(_)) => format!(
                    "outside task class ({})",
                    paper.map(|p| format!("{p:.3}")).unwrap_or_default()
                ),
                Some(other) => other.to_string(),
                None => "missing".into(),
            });
            let status = status.map_or_else(|| "missing".to_string(), |s| s.to_string());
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
            .values()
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
        &dir.join(format!("{}_summary.csv", table.stem())),
        &to_csv_bytes(&summary)?,
    )?;
    write_atomic(&dir.join(format!("{}.md", table.stem())), md.as_bytes())
}

/// A record with its measured-time fields blanked: what must be reproduced byte for byte.
pub fn deterministic_part(r: &Record) -> Record {
    let mut r = r.clone();
    r.inference_seconds_per_task = None;
    r.task_seconds.clear();
    r.train_s = None;
    // Records written before `train_s` had its own column kept it in the diagnostics.
    r.diagnostics = r
        .diagnostics
        .split(';')
        .filter(|d| !d.starts_with("train_s="))
        .collect::<Vec<_>>()
        .join(";");
    r
}

/// Compares two runs byte for byte outside measured times; the error names the first difference.
/// Records written before records carried their provenance (empty `urlab_version`) are
/// compared on their results only.
pub fn compare_deterministic(expected: &[Record], actual: &[Record], origin: &str) -> Result<()> {
    let expected: Vec<Record> = expected
        .iter()
        .enumerate()
        .map(|(i, e)| match actual.get(i) {
            Some(a) if e.urlab_version.is_empty() => Record {
                gamma: a.gamma,
                map_fingerprint: a.map_fingerprint.clone(),
                goal_fingerprint: a.goal_fingerprint.clone(),
                rni_fingerprint: a.rni_fingerprint.clone(),
                profile_fingerprint: a.profile_fingerprint.clone(),
                n_seeds: a.n_seeds,
                urlab_version: a.urlab_version.clone(),
                ..e.clone()
            },
            _ => e.clone(),
        })
        .collect();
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
