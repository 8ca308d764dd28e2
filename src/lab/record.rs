//! One result record: what a (row, seed, suite) scored, with typed keys ([`TableId`],
//! [`SuiteId`], [`RecordKey`]), a typed learning curve ([`CurvePoint`]) and typed diagnostics
//! ([`Diagnostic`]). Strings appear only at the CSV boundary: the raw CSV writes the curve as
//! `step:accuracy:sm_error` points joined by `|` (an empty error where a snapshot predicts no
//! measure) and the diagnostics as `name=value` pairs joined by `;`, every number with four
//! decimals. The numbers are kept at those four decimals in memory too, so a record read back
//! from its CSV equals the record written.

use super::provenance::Provenance;
use super::tables::{TableId, TableRow};
use serde::{Deserialize, Serialize};

/// The two task suites of every run, in their order (goal first).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum SuiteId {
    Goal,
    Rni,
}

impl SuiteId {
    /// Every suite, in the order of the tables' columns.
    pub const ALL: [SuiteId; 2] = [SuiteId::Goal, SuiteId::Rni];
    /// The name in the result files (`goal`, `rni`).
    pub fn name(self) -> &'static str {
        match self {
            SuiteId::Goal => "goal",
            SuiteId::Rni => "rni",
        }
    }
}

impl std::fmt::Display for SuiteId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for SuiteId {
    type Err = String;
    fn from_str(text: &str) -> std::result::Result<Self, String> {
        SuiteId::ALL
            .into_iter()
            .find(|s| s.name() == text)
            .ok_or_else(|| format!("suite {text:?} is not goal or rni"))
    }
}

impl PartialEq<str> for SuiteId {
    fn eq(&self, other: &str) -> bool {
        self.name() == other
    }
}

impl PartialEq<&str> for SuiteId {
    fn eq(&self, other: &&str) -> bool {
        self.name() == *other
    }
}

impl Serialize for SuiteId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for SuiteId {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> std::result::Result<Self, D::Error> {
        String::deserialize(d)?
            .parse()
            .map_err(serde::de::Error::custom)
    }
}

/// What identifies a record within a run: (table, row, seed, suite).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct RecordKey<'a> {
    pub table: TableId,
    pub row: &'a str,
    pub seed: usize,
    pub suite: SuiteId,
}

/// A number as the result files write it: four decimals.
fn fixed4(x: f64) -> f64 {
    format!("{x:.4}").parse().unwrap_or(x)
}

/// One snapshot of a learning curve ([`super::probes::curve`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CurvePoint {
    /// The snapshot's step (training steps; for PSM the codebook size of a closed-form fit).
    pub step: usize,
    /// Mean accuracy on the suite's curve subset of tasks.
    pub accuracy: f64,
    /// Mean successor-measure error of the acting policy, where the snapshot predicts a measure.
    pub sm_error: Option<f64>,
}

impl CurvePoint {
    /// A point, its numbers kept at the four decimals the CSV writes.
    pub fn new(step: usize, accuracy: f64, sm_error: Option<f64>) -> Self {
        CurvePoint {
            step,
            accuracy: fixed4(accuracy),
            sm_error: sm_error.map(fixed4),
        }
    }
}

/// One named reward-free or per-suite number reported with the results.
#[derive(Clone, Debug, PartialEq)]
pub struct Diagnostic {
    pub name: String,
    pub value: f64,
}

impl Diagnostic {
    /// A diagnostic, its value kept at the four decimals the CSV writes.
    pub fn new(name: impl Into<String>, value: f64) -> Self {
        Diagnostic {
            name: name.into(),
            value: fixed4(value),
        }
    }
}

/// The CSV text of the `curve` column.
mod curve_text {
    use super::CurvePoint;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(curve: &[CurvePoint], s: S) -> Result<S::Ok, S::Error> {
        let text: Vec<String> = curve
            .iter()
            .map(|p| {
                let sm = p.sm_error.map(|e| format!("{e:.4}")).unwrap_or_default();
                format!("{}:{:.4}:{sm}", p.step, p.accuracy)
            })
            .collect();
        s.collect_str(&text.join("|"))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<CurvePoint>, D::Error> {
        let text = String::deserialize(d)?;
        parse(&text).map_err(serde::de::Error::custom)
    }

    pub fn parse(text: &str) -> Result<Vec<CurvePoint>, String> {
        let bad = |p: &str| format!("column curve: point {p:?} is not step:accuracy:sm_error");
        text.split('|')
            .filter(|p| !p.is_empty())
            .map(|p| {
                let parts: Vec<&str> = p.split(':').collect();
                let [step, acc, sm] = parts[..] else {
                    return Err(bad(p));
                };
                let step = step.parse().map_err(|_| bad(p))?;
                let acc = acc.parse().map_err(|_| bad(p))?;
                let sm = match sm {
                    "" => None,
                    x => Some(x.parse().map_err(|_| bad(p))?),
                };
                Ok(CurvePoint::new(step, acc, sm))
            })
            .collect()
    }
}

/// The CSV text of the `diagnostics` column.
mod diagnostics_text {
    use super::Diagnostic;
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(diags: &[Diagnostic], s: S) -> Result<S::Ok, S::Error> {
        let text: Vec<String> = diags
            .iter()
            .map(|d| format!("{}={:.4}", d.name, d.value))
            .collect();
        s.collect_str(&text.join(";"))
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<Vec<Diagnostic>, D::Error> {
        let text = String::deserialize(d)?;
        text.split(';')
            .filter(|kv| !kv.is_empty())
            .map(|kv| {
                kv.split_once('=')
                    .and_then(|(k, v)| Some(Diagnostic::new(k, v.parse().ok()?)))
                    .ok_or_else(|| format!("column diagnostics: {kv:?} is not name=number"))
            })
            .collect::<Result<_, String>>()
            .map_err(serde::de::Error::custom)
    }
}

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
    pub suite: SuiteId,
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
    /// Learning curve of phases with snapshots ([`super::probes::curve`]), on the suite's
    /// curve subset of tasks; empty for the others.
    #[serde(with = "curve_text")]
    pub curve: Vec<CurvePoint>,
    /// The representation's reward-free diagnostics, then the suite's probe accuracies,
    /// unseen-pair overestimation and per-task means ([`super::evaluate`]).
    #[serde(with = "diagnostics_text")]
    pub diagnostics: Vec<Diagnostic>,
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
    /// Accuracy and normalised return of each task, in suite order (kept in memory for
    /// `urlab sweep`'s per-task statistics, not written to the tables).
    #[serde(skip)]
    pub task_accuracy: Vec<f64>,
    #[serde(skip)]
    pub task_return: Vec<f64>,
}

impl Record {
    /// A record without results (`status` says why), stamped with the run's provenance.
    pub fn empty(
        table: TableId,
        row: &TableRow,
        seed: usize,
        suite: SuiteId,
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
            suite,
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
            curve: Vec::new(),
            diagnostics: Vec::new(),
            train_s: None,
            gamma: Some(prov.gamma),
            map_fingerprint: prov.map.clone(),
            goal_fingerprint: prov.goal_tasks.clone(),
            rni_fingerprint: prov.rni_tasks.clone(),
            profile_fingerprint: prov.profile_hash.clone(),
            n_seeds: Some(prov.seeds),
            urlab_version: prov.version.clone(),
            task_seconds: Vec::new(),
            task_accuracy: Vec::new(),
            task_return: Vec::new(),
        }
    }
    pub fn is_ok(&self) -> bool {
        self.status.is_ok()
    }
    /// What identifies the record within a run.
    pub fn key(&self) -> RecordKey<'_> {
        RecordKey {
            table: self.table,
            row: &self.row,
            seed: self.seed,
            suite: self.suite,
        }
    }
    /// The diagnostic `name`, if the record has it.
    pub fn diagnostic(&self, name: &str) -> Option<f64> {
        self.diagnostics
            .iter()
            .find(|d| d.name == name)
            .map(|d| d.value)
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
