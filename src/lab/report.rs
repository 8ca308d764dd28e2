//! Result files: the raw CSV (one record per row, seed and suite), the summary CSV and the
//! Markdown table (mean +- standard error over seeds, the paper's number beside each cell).
//! Every file is written atomically.

use super::provenance::Provenance;
pub use super::record::{CurvePoint, Diagnostic, Record, RecordKey, Status, SuiteId};
use super::tables::{TableId, TableRow};
use super::{Plan, PlannedRow, PlannedTable};
use crate::error::{Error, Result};
use crate::io::{CsvReader, csv_bytes, write_atomic, write_csv};
use serde::Serialize;
use std::collections::BTreeMap;
use std::path::Path;

/// Reads a raw CSV; a missing file is an empty list.
pub fn read_raw(path: &Path) -> Result<Vec<Record>> {
    match std::fs::symlink_metadata(path) {
        Err(_) => return Ok(Vec::new()),
        // A FIFO or device would block or never end: results are regular files.
        Ok(m) if !m.is_file() && !std::fs::metadata(path).is_ok_and(|m| m.is_file()) => {
            return Err(Error::Input(format!(
                "{}: exists and is not a regular file; results are read from regular files only \
                 (choose another --out)",
                path.display()
            )));
        }
        Ok(_) => {}
    }
    let bytes = crate::io::read_input(path, crate::io::MAX_INPUT_BYTES)?;
    parse_raw(&bytes, &path.display().to_string())
}

/// Parses raw-CSV bytes; errors name `origin`, the line and the field. The header must name
/// every column of [`Record`] (in any order, none unknown, none twice) and the records must
/// pass [`validate_records`].
pub fn parse_raw(bytes: &[u8], origin: &str) -> Result<Vec<Record>> {
    check_raw_header(bytes, origin)?;
    let records: Vec<Record> = CsvReader::new(origin).deserialize(bytes)?;
    validate_records(&records, origin)?;
    Ok(records)
}

/// The raw CSV's column names, in the order they are written.
pub fn raw_columns() -> Vec<String> {
    let row = TableRow {
        label: "",
        learner: "",
        inference: "",
        paper: None,
    };
    let prov = Provenance {
        profile: String::new(),
        gamma: 0.0,
        map: String::new(),
        goal_tasks: String::new(),
        rni_tasks: String::new(),
        profile_hash: String::new(),
        seeds: 0,
        version: String::new(),
    };
    let r = Record::empty(TableId::Three, &row, 0, SuiteId::Goal, 0, Status::Ok, &prov);
    let bytes = csv_bytes(&[r]).unwrap_or_default();
    let text = String::from_utf8_lossy(&bytes);
    text.lines()
        .next()
        .unwrap_or_default()
        .split(',')
        .map(String::from)
        .collect()
}

fn check_raw_header(bytes: &[u8], origin: &str) -> Result<()> {
    let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
    if bytes.iter().all(u8::is_ascii_whitespace) {
        return Ok(());
    }
    let mut reader = csv::ReaderBuilder::new().from_reader(bytes);
    let header: Vec<String> = reader
        .headers()
        .map_err(|e| Error::Input(format!("{origin}, line 1: {e}")))?
        .iter()
        .map(|h| h.trim().to_string())
        .collect();
    let want = raw_columns();
    for (i, h) in header.iter().enumerate() {
        if !want.contains(h) {
            return Err(Error::Input(format!(
                "{origin}, line 1, field {}: unknown column {h:?}; the raw CSV's columns are {}",
                i + 1,
                want.join(",")
            )));
        }
        if header[..i].contains(h) {
            return Err(Error::Input(format!(
                "{origin}, line 1, field {}: column {h:?} appears twice",
                i + 1
            )));
        }
    }
    if let Some(missing) = want.iter().find(|w| !header.contains(w)) {
        return Err(Error::Input(format!(
            "{origin}, line 1: no column {missing:?}; a raw CSV has every column of {}",
            want.join(",")
        )));
    }
    Ok(())
}

/// Values in range and keys unique: a record names a nonempty row, learner and inference; `n_seeds` is at least 1 and above `seed`; each (table, row, seed, suite) appears
/// once; an `ok` record has an accuracy; fractions (accuracy, ceiling, overshoot, the
/// by-distance accuracies) lie in [0, 1], the other numbers are finite, and times and the SM
/// error are not negative. Errors name `origin`, the line (header = line 1) and the column.
pub fn validate_records(records: &[Record], origin: &str) -> Result<()> {
    let mut seen: std::collections::HashMap<RecordKey, usize> = std::collections::HashMap::new();
    for (i, r) in records.iter().enumerate() {
        let line = i + 2;
        let bad = |col: &str, what: String| {
            Error::Input(format!("{origin}, line {line}, column {col}: {what}"))
        };
        for (col, v) in [
            ("row", &r.row),
            ("learner", &r.learner),
            ("inference", &r.inference),
        ] {
            if v.is_empty() {
                return Err(bad(col, "is empty".into()));
            }
        }
        if let Some(n) = r.n_seeds {
            if n == 0 {
                return Err(bad("n_seeds", "is 0".into()));
            }
            if r.seed >= n {
                return Err(bad(
                    "seed",
                    format!("{} but the record says n_seeds {n}", r.seed),
                ));
            }
        }
        if r.is_ok() && r.accuracy.is_none() {
            return Err(bad("accuracy", "is empty but the status is ok".into()));
        }
        let fractions = [
            ("accuracy", r.accuracy),
            ("ceiling", r.ceiling),
            ("overshoot_frac", r.overshoot_frac),
            ("acc_goal_near", r.acc_goal_near),
            ("acc_goal_mid", r.acc_goal_mid),
            ("acc_goal_far", r.acc_goal_far),
        ];
        for (col, v) in fractions {
            if let Some(x) = v
                && !(0.0..=1.0).contains(&x)
            {
                return Err(bad(col, format!("{x} is not in [0, 1]")));
            }
        }
        let nonnegative = [
            ("sm_error", r.sm_error),
            ("inference_seconds_per_task", r.inference_seconds_per_task),
            ("train_s", r.train_s),
        ];
        for (col, v) in nonnegative {
            if let Some(x) = v
                && !(x.is_finite() && x >= 0.0)
            {
                return Err(bad(col, format!("{x} is not a finite number >= 0")));
            }
        }
        for (col, v) in [
            ("normalised_return", r.normalised_return),
            ("pred_return_ratio", r.pred_return_ratio),
            ("gamma", r.gamma),
        ] {
            if let Some(x) = v
                && !x.is_finite()
            {
                return Err(bad(col, format!("{x} is not a finite number")));
            }
        }
        if let Some(first) = seen.insert(r.key(), line) {
            return Err(bad(
                "row",
                format!(
                    "table {} row {} seed {} suite {} appears twice (lines {first} and {line})",
                    r.table, r.row, r.seed, r.suite
                ),
            ));
        }
    }
    Ok(())
}

pub fn write_raw(path: &Path, records: &[Record]) -> Result<()> {
    write_csv(path, records)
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
            .position(|s| s.id == r.suite)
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
    pub suite: SuiteId,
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

/// One suite of one row, aggregated over seeds.
#[derive(Clone, Debug, PartialEq)]
pub struct SuiteAggregate {
    pub suite: SuiteId,
    /// `Ok` when every record of the suite is ok, else the first other status; `None` when
    /// the suite has no record (a shard or `--rows` left it out).
    pub status: Option<Status>,
    /// Seeds with an ok accuracy.
    pub n_seeds: usize,
    /// Mean and standard error over the ok seeds.
    pub accuracy: Option<(f64, f64)>,
    pub normalised_return: Option<(f64, f64)>,
    /// Largest over the ok seeds.
    pub trainable_params: Option<u64>,
    /// Sum over the ok seeds divided by their number.
    pub inference_seconds_per_task: Option<f64>,
    pub sm_error_mean: Option<f64>,
    pub ceiling_mean: Option<f64>,
    /// The paper's accuracy for this suite.
    pub paper_accuracy: Option<f64>,
}

/// A row with results, aggregated: its suites and the values over all of them.
#[derive(Clone, Debug, PartialEq)]
pub struct RanRow {
    /// One per suite of the plan, in plan order.
    pub suites: Vec<SuiteAggregate>,
    /// Mean and standard error, over the seeds that have every suite, of the seed's mean over
    /// suites (a suite outside the family's task class counts 0, as in the paper).
    pub overall: Option<(f64, f64)>,
    /// Whether a suite is outside the family's task class.
    pub outside: bool,
    pub trainable_params: Option<u64>,
    /// Means over the ok records of every suite.
    pub inference_seconds_per_task: Option<f64>,
    pub sm_error: Option<f64>,
}

/// What a row of a table holds.
#[derive(Clone, Debug, PartialEq)]
pub enum RowOutcome {
    /// No results, and why: `not implemented` or `not run`.
    Absent(&'static str),
    Ran(RanRow),
}

/// One row of a table, aggregated.
pub struct RowAggregate<'a> {
    pub row: &'a TableRow,
    pub outcome: RowOutcome,
}

/// A table's records aggregated over seeds: what the summary CSV and the Markdown render.
pub struct TableAggregate<'a> {
    pub table: TableId,
    /// The provenance the records carry (the run checked that they all agree with it).
    pub provenance: Provenance,
    /// The plan's suites, in order.
    pub suites: Vec<SuiteId>,
    pub rows: Vec<RowAggregate<'a>>,
}

fn mean(xs: &[f64]) -> Option<f64> {
    (!xs.is_empty()).then(|| xs.iter().sum::<f64>() / xs.len() as f64)
}

/// Aggregates the records of one table, row by row, in table order.
pub fn aggregate<'a>(
    plan: &Plan,
    planned: &'a PlannedTable,
    records: &[Record],
) -> TableAggregate<'a> {
    let provenance = records
        .first()
        .map(Record::provenance)
        .unwrap_or_else(|| plan.provenance.clone());
    let suites: Vec<SuiteId> = plan.suites.iter().map(|s| s.id).collect();
    let rows = planned
        .rows
        .iter()
        .map(|pr| RowAggregate {
            row: &pr.row,
            outcome: aggregate_row(pr, &suites, records),
        })
        .collect();
    TableAggregate {
        table: planned.id,
        provenance,
        suites,
        rows,
    }
}

fn aggregate_row(pr: &PlannedRow, suites: &[SuiteId], records: &[Record]) -> RowOutcome {
    let row = &pr.row;
    let of_row: Vec<&Record> = records.iter().filter(|r| r.row == row.label).collect();
    if pr.entries.is_none() || of_row.iter().any(|r| r.status == Status::NotImplemented) {
        return RowOutcome::Absent("not implemented");
    }
    if of_row.is_empty() {
        return RowOutcome::Absent("not run");
    }
    // Per seed, each suite's accuracy (0 outside the task class; None when not ok).
    let mut per_seed: BTreeMap<usize, Vec<Option<f64>>> = BTreeMap::new();
    let (mut seconds, mut sm) = (Vec::new(), Vec::new());
    let mut out = Vec::new();
    for (si, &suite) in suites.iter().enumerate() {
        let recs: Vec<&Record> = of_row
            .iter()
            .copied()
            .filter(|r| r.suite == suite)
            .collect();
        for r in &recs {
            let cells = per_seed
                .entry(r.seed)
                .or_insert_with(|| vec![None; suites.len()]);
            cells[si] = if r.is_ok() {
                r.accuracy
            } else if r.status.is_outside() {
                Some(0.0)
            } else {
                None
            };
        }
        let ok: Vec<&Record> = recs.iter().copied().filter(|r| r.is_ok()).collect();
        seconds.extend(ok.iter().filter_map(|r| r.inference_seconds_per_task));
        sm.extend(ok.iter().filter_map(|r| r.sm_error));
        let paper = row.paper.map(|p| match suite {
            SuiteId::Goal => p.goal,
            SuiteId::Rni => p.rni,
        });
        out.push(aggregate_suite(suite, &recs, &ok, paper));
    }
    let overall: Vec<f64> = per_seed
        .values()
        .filter(|v| v.iter().all(Option::is_some))
        .map(|v| v.iter().map(|x| x.unwrap()).sum::<f64>() / v.len() as f64)
        .collect();
    RowOutcome::Ran(RanRow {
        overall: (!overall.is_empty()).then(|| mean_se(&overall)),
        outside: out
            .iter()
            .any(|s| s.status.as_ref().is_some_and(Status::is_outside)),
        trainable_params: out.iter().map(|s| s.trainable_params).max().flatten(),
        inference_seconds_per_task: mean(&seconds),
        sm_error: mean(&sm),
        suites: out,
    })
}

/// One suite of a row: `recs` its records, `ok` those that are ok.
fn aggregate_suite(
    suite: SuiteId,
    recs: &[&Record],
    ok: &[&Record],
    paper: Option<f64>,
) -> SuiteAggregate {
    let status = if ok.len() == recs.len() && !recs.is_empty() {
        Some(Status::Ok)
    } else {
        recs.iter().find(|r| !r.is_ok()).map(|r| r.status.clone())
    };
    let values =
        |f: fn(&Record) -> Option<f64>| -> Vec<f64> { ok.iter().filter_map(|r| f(r)).collect() };
    let acc = values(|r| r.accuracy);
    let ret = values(|r| r.normalised_return);
    SuiteAggregate {
        suite,
        status,
        n_seeds: acc.len(),
        accuracy: (!acc.is_empty()).then(|| mean_se(&acc)),
        normalised_return: (!ret.is_empty()).then(|| mean_se(&ret)),
        trainable_params: ok.iter().filter_map(|r| r.trainable_params).max(),
        inference_seconds_per_task: (!ok.is_empty()).then(|| {
            values(|r| r.inference_seconds_per_task).iter().sum::<f64>() / ok.len() as f64
        }),
        sm_error_mean: mean(&values(|r| r.sm_error)),
        ceiling_mean: mean(&values(|r| r.ceiling)),
        paper_accuracy: paper,
    }
}

/// The summary CSV's lines: one per (row, suite), in table order.
pub fn summary_rows(agg: &TableAggregate) -> Vec<SummaryRow> {
    let mut out = Vec::new();
    for r in &agg.rows {
        let line = |suite: SuiteId, status: String| SummaryRow {
            table: agg.table,
            row: r.row.label.into(),
            learner: r.row.learner.into(),
            inference: r.row.inference.into(),
            suite,
            status,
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
        };
        match &r.outcome {
            RowOutcome::Absent(what) => {
                out.extend(agg.suites.iter().map(|&s| line(s, what.to_string())));
            }
            RowOutcome::Ran(ran) => out.extend(ran.suites.iter().map(|s| {
                SummaryRow {
                    n_seeds: s.n_seeds,
                    accuracy_mean: s.accuracy.map(|x| x.0),
                    accuracy_se: s.accuracy.map(|x| x.1),
                    return_mean: s.normalised_return.map(|x| x.0),
                    return_se: s.normalised_return.map(|x| x.1),
                    trainable_params: s.trainable_params,
                    inference_seconds_per_task: s.inference_seconds_per_task,
                    sm_error_mean: s.sm_error_mean,
                    ceiling_mean: s.ceiling_mean,
                    paper_accuracy: s.paper_accuracy,
                    ..line(
                        s.suite,
                        s.status
                            .as_ref()
                            .map_or_else(|| "missing".to_string(), Status::to_string),
                    )
                }
            })),
        }
    }
    out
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

fn fmt_or_dash(x: Option<f64>) -> String {
    x.map(|v| format!("{v:.3}")).unwrap_or_else(|| "—".into())
}

const MD_FOOTER: &str = "\nThe paper reports wall-clock seconds of its inference phase on its own hardware; ours are seconds per \
     task measured here (see `results/inference_cost.csv` where present). SM error: relative Frobenius error \
     of the predicted successor measure of the acting policy against the exact one, over free states \
     (at the discount the family trained at, where it has its own `train_gamma`). Ceiling: accuracy of the \
     row's exact-learning limit, the policy the family acts with when its own assumption is kept and its \
     learning is exact, on the true dynamics, computed by its own procedure (`src/ceiling.rs`; solved at the \
     family's training discount, scored at the lab's). It is not an upper bound on the row (accuracy is not \
     monotone in approximation quality), except where marked \"(bound)\": PVF's, the better of greedy on \
     the projection of Q* onto its span and the best LSPI iterate, is at least every iterate its row can \
     select (tested). PSM's limit, the best valid occupancy inside its learned span (an LP costing seconds a \
     task), is not computed in the tables (—); its span-free limit is the `psm-exact` row. — also where the \
     row has none below the optimum (value-based heads and exact rows).\n";

/// Whether a row's head is value-based (a Q-learning head on features, or a family that is one):
/// its limit is the tabular optimum (accuracy 1.0), so it has no ceiling below it.
pub fn value_based(learner: &str, inference: &str) -> bool {
    inference == "rl" || (inference == "native" && matches!(learner, "wm" | "dqn" | "gcrl"))
}

/// Whether a row's ceiling is an upper bound on its accuracy ([`crate::ceiling::CeilingKind`]):
/// only PVF's native row (its ceiling takes the best of the LSPI iterates the row can select).
pub fn ceiling_kind(learner: &str, inference: &str) -> crate::ceiling::CeilingKind {
    match (learner, inference) {
        ("pvf", "native") => crate::ceiling::CeilingKind::Bound,
        _ => crate::ceiling::CeilingKind::Limit,
    }
}

/// The Markdown table: a header with the provenance, one line per row, the notes and the
/// footer.
pub fn markdown(agg: &TableAggregate) -> String {
    let prov = &agg.provenance;
    let mut md = format!(
        "# {} (profile `{}`, {} seeds, gamma {})\n\n\
         Provenance, from the records: map `{}`, goal suite `{}`, RNI suite `{}`, profile `{}` \
         (FNV-1a fingerprints), urlab {}.\n\n\
         Each cell: our mean ± standard error over seeds (the paper's value). Accuracy is the fraction of \
         free states whose action is optimal; Overall is the mean of Goal and RNI. Trainable params and \
         inference seconds per task are for the reward-based phase.\n\n\
         | Row | Pair | Goal | RNI | Overall | Ceiling (goal / rni) | Trainable params | Inference s/task (paper wall s) | Normalised return (goal / rni) | SM error |\n\
         |---|---|---|---|---|---|---|---|---|---|\n",
        agg.table.title(),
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
    for r in &agg.rows {
        md.push_str(&md_line(r.row, &r.outcome));
        if matches!(&r.outcome, RowOutcome::Ran(ran) if ran.outside) {
            notes.push(format!(
                "† {}: a suite outside the family's task class is counted as 0 in Overall, as the paper does.",
                r.row.label
            ));
        }
    }
    if !notes.is_empty() {
        md.push('\n');
        for n in notes {
            md.push_str(&n);
            md.push('\n');
        }
    }
    md.push_str(MD_FOOTER);
    md
}

/// One line of the Markdown table.
fn md_line(row: &TableRow, outcome: &RowOutcome) -> String {
    let pair = format!("`{}` + `{}`", row.learner, row.inference);
    let ran = match outcome {
        RowOutcome::Absent(what) => {
            return format!(
                "| {} | {pair} | {what} | {what} | {what} | — | — | — | — | — |\n",
                row.label
            );
        }
        RowOutcome::Ran(ran) => ran,
    };
    let suite_cells: Vec<String> = ran.suites.iter().map(suite_cell).collect();
    let mut ceilings: Vec<String> = ran
        .suites
        .iter()
        .map(|s| fmt_or_dash(s.ceiling_mean))
        .collect();
    if ceiling_kind(row.learner, row.inference) == crate::ceiling::CeilingKind::Bound
        && ran.suites.iter().any(|s| s.ceiling_mean.is_some())
        && let Some(last) = ceilings.last_mut()
    {
        last.push_str(" (bound)");
    }
    let returns: Vec<String> = ran
        .suites
        .iter()
        .map(|s| fmt_or_dash(s.normalised_return.map(|x| x.0)))
        .collect();
    let mut overall_cell = fmt_cell(ran.overall, row.paper.map(|p| p.overall));
    if ran.outside {
        overall_cell.push_str(" †");
    }
    let params_cell = match (ran.trainable_params, row.paper) {
        (Some(p), Some(pp)) => format!("{p} ({})", pp.params),
        (Some(p), None) => p.to_string(),
        (None, _) => "—".into(),
    };
    let secs_cell = match (ran.inference_seconds_per_task, row.paper) {
        (Some(s), Some(pp)) => format!("{s:.4} ({:.2})", pp.wall_seconds),
        (Some(s), None) => format!("{s:.4}"),
        (None, _) => "—".into(),
    };
    format!(
        "| {} | {pair} | {} | {} | {overall_cell} | {} | {params_cell} | {secs_cell} | {} | {} |\n",
        row.label,
        suite_cells.first().cloned().unwrap_or_default(),
        suite_cells.get(1).cloned().unwrap_or_default(),
        ceilings.join(" / "),
        returns.join(" / "),
        fmt_or_dash(ran.sm_error),
    )
}

/// A suite's accuracy cell: ours beside the paper's, or why there is none.
fn suite_cell(s: &SuiteAggregate) -> String {
    match &s.status {
        Some(Status::Ok) => fmt_cell(s.accuracy, s.paper_accuracy),
        Some(Status::OutsideTaskClass(_)) => format!(
            "outside task class ({})",
            s.paper_accuracy
                .map(|p| format!("{p:.3}"))
                .unwrap_or_default()
        ),
        Some(other) => other.to_string(),
        None => "missing".into(),
    }
}

/// Writes `<stem>_summary.csv` and `<stem>.md` of one table: [`aggregate`], then
/// [`summary_rows`] and [`markdown`].
pub fn write_summary(plan: &Plan, planned: &PlannedTable, records: &[Record]) -> Result<()> {
    let agg = aggregate(plan, planned, records);
    let dir = &plan.spec.out_dir;
    let stem = agg.table.stem();
    write_csv(
        &dir.join(format!("{stem}_summary.csv")),
        &summary_rows(&agg),
    )?;
    write_atomic(&dir.join(format!("{stem}.md")), markdown(&agg).as_bytes())
}

/// A record with its measured-time fields blanked: what must be reproduced byte for byte.
pub fn deterministic_part(r: &Record) -> Record {
    let mut r = r.clone();
    r.inference_seconds_per_task = None;
    r.task_seconds.clear();
    // Per-task scores live in memory only (the raw CSV holds their means).
    r.task_accuracy.clear();
    r.task_return.clear();
    r.train_s = None;
    // Records written before `train_s` had its own column kept it in the diagnostics.
    r.diagnostics.retain(|d| d.name != "train_s");
    r
}
