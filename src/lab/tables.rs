//! The rows of the paper's Tables 3 and 4 (Appendix G) as (learner, inference) pairs, with the
//! paper's numbers beside them. A row whose learner or inference is not registered yet is
//! reported as "not implemented".

/// The paper's reported cell values.
#[derive(Clone, Copy, Debug)]
pub struct PaperCell {
    pub goal: f64,
    pub rni: f64,
    pub overall: f64,
    pub params: u64,
    pub wall_seconds: f64,
}

/// One table row.
#[derive(Clone, Copy, Debug)]
pub struct TableRow {
    pub label: &'static str,
    pub learner: &'static str,
    pub inference: &'static str,
    pub paper: Option<PaperCell>,
}

const fn row(
    label: &'static str,
    learner: &'static str,
    inference: &'static str,
    p: (f64, f64, f64, u64, f64),
) -> TableRow {
    TableRow {
        label,
        learner,
        inference,
        paper: Some(PaperCell {
            goal: p.0,
            rni: p.1,
            overall: p.2,
            params: p.3,
            wall_seconds: p.4,
        }),
    }
}

/// Table 3: performance and efficiency of the representative methods.
pub static TABLE3: &[TableRow] = &[
    row("GCRL", "gcrl", "native", (0.98, 0.0, 0.49, 0, 0.0)),
    row("MISL", "diayn", "native", (0.383, 0.731, 0.557, 0, 0.02)),
    row("SF", "fb", "native", (0.837, 0.814, 0.826, 0, 0.00)),
    row("PSM", "psm", "native", (0.906, 0.937, 0.922, 50, 40.62)),
    row("PVF", "pvf", "native", (0.739, 0.720, 0.730, 200, 45.86)),
    row("CR", "acro", "rl", (0.871, 0.773, 0.822, 26112, 55.70)),
    row("WM", "wm", "native", (0.880, 0.830, 0.855, 588800, 383.21)),
    row("RL", "dqn", "native", (0.967, 0.898, 0.932, 588800, 70.34)),
    row("GCRL+SF", "hilp", "sf", (0.772, 0.764, 0.768, 0, 0.03)),
    row("MISL+SF", "csf", "sf", (0.696, 0.814, 0.755, 0, 0.01)),
    row("PVF+SF", "pvf", "sf", (0.798, 0.839, 0.819, 0, 0.01)),
    ORACLE,
    ONE_STEP_EXACT,
];

/// The exact optimum (value iteration on the true MDP).
const ORACLE: TableRow = TableRow {
    label: "Oracle",
    learner: "oracle",
    inference: "native",
    paper: None,
};

/// The reference row below Oracle in both tables: one exact policy-improvement step over the
/// uniform behaviour policy (not in the paper).
const ONE_STEP_EXACT: TableRow = TableRow {
    label: "1-step (exact)",
    learner: "one-step-exact",
    inference: "native",
    paper: None,
};

/// Table 4: cross-combinations.
pub static TABLE4: &[TableRow] = &[
    row("GCRL+SF", "hilp", "sf", (0.772, 0.764, 0.768, 0, 0.03)),
    row("MISL+SF", "csf", "sf", (0.696, 0.814, 0.755, 0, 0.01)),
    row("PSM+SF", "psm", "sf", (0.912, 0.828, 0.870, 0, 0.01)),
    row("PVF+SF", "pvf", "sf", (0.798, 0.839, 0.819, 0, 0.01)),
    row("CR+SF", "acro", "sf", (0.678, 0.823, 0.751, 0, 0.01)),
    row("WM+SF", "wm", "sf", (0.889, 0.748, 0.818, 0, 0.01)),
    row("GCRL+RL", "gcrl", "rl", (0.505, 0.531, 0.518, 26112, 49.72)),
    row("PSM+RL", "psm", "rl", (0.735, 0.695, 0.715, 26112, 53.49)),
    row("FB+RL", "fb", "rl", (0.635, 0.646, 0.639, 26112, 52.91)),
    row("WM+RL", "wm", "rl", (0.749, 0.689, 0.719, 26112, 53.17)),
    row("CR+RL", "acro", "rl", (0.871, 0.773, 0.822, 26112, 55.70)),
    row("FB+FF", "fb", "ff", (0.834, 0.841, 0.837, 50, 0.05)),
    row("PSM+FF", "psm", "ff", (0.912, 0.929, 0.921, 50, 48.61)),
    ORACLE,
    ONE_STEP_EXACT,
];

/// Beyond the paper: rows the paper does not report (no paper numbers). [`beyond`] adds, for
/// every registered learner that no paper row uses, one row per phase it can run, so a new
/// family appears here without editing this file.
#[rustfmt::skip]
pub static BEYOND: &[TableRow] = &[
    TableRow { label: "FB+GPI", learner: "fb", inference: "gpi", paper: None },
    TableRow { label: "PSM+GPI", learner: "psm", inference: "gpi", paper: None },
    TableRow { label: "MISL+GPI", learner: "diayn", inference: "gpi", paper: None },
];

/// The Beyond table: [`BEYOND`], then every valid (learner, inference) pair of a learner that
/// no row of Tables 3 and 4 or [`BEYOND`] names, in registry order, labelled by the family
/// (`One-step FB` for its native phase, `One-step FB+SF` for `sf`, ...).
pub fn beyond() -> &'static [TableRow] {
    static ROWS: std::sync::OnceLock<Vec<TableRow>> = std::sync::OnceLock::new();
    ROWS.get_or_init(|| {
        let named = |l: &str| {
            [TABLE3, TABLE4, BEYOND]
                .iter()
                .any(|t| t.iter().any(|r| r.learner == l))
        };
        let mut rows = BEYOND.to_vec();
        for (l, i) in crate::registry::valid_pairs() {
            if named(l.name) {
                continue;
            }
            let label: &'static str = if i.name == "native" {
                l.family
            } else {
                Box::leak(format!("{}+{}", l.family, i.name.to_uppercase()).into_boxed_str())
            };
            rows.push(TableRow {
                label,
                learner: l.name,
                inference: i.name,
                paper: None,
            });
        }
        rows
    })
}

/// The rows of table `n` (3 or 4).
pub fn table(n: u8) -> Option<&'static [TableRow]> {
    match n {
        3 => Some(TABLE3),
        4 => Some(TABLE4),
        _ => None,
    }
}

/// A table the lab writes: `3`, `4` or `beyond` on the command line and in the raw CSVs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum TableId {
    Three,
    Four,
    Beyond,
}

impl TableId {
    pub const ALL: [TableId; 3] = [TableId::Three, TableId::Four, TableId::Beyond];

    /// `3`, `4` or `beyond`.
    pub fn parse(text: &str) -> Option<TableId> {
        TableId::ALL.into_iter().find(|t| t.name() == text.trim())
    }
    /// The name used on the command line and in the `table` column.
    pub fn name(self) -> &'static str {
        match self {
            TableId::Three => "3",
            TableId::Four => "4",
            TableId::Beyond => "beyond",
        }
    }
    /// File stem of its outputs: `table3`, `table4`, `beyond`.
    pub fn stem(self) -> &'static str {
        match self {
            TableId::Three => "table3",
            TableId::Four => "table4",
            TableId::Beyond => "beyond",
        }
    }
    /// Heading of its Markdown file.
    pub fn title(self) -> &'static str {
        match self {
            TableId::Three => "Table 3",
            TableId::Four => "Table 4",
            TableId::Beyond => "Beyond the paper: families and phases not in the paper",
        }
    }
    pub fn rows(self) -> &'static [TableRow] {
        match self {
            TableId::Three => TABLE3,
            TableId::Four => TABLE4,
            TableId::Beyond => beyond(),
        }
    }
}

impl std::fmt::Display for TableId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl serde::Serialize for TableId {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> serde::Deserialize<'de> for TableId {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let text = String::deserialize(d)?;
        TableId::parse(&text).ok_or_else(|| {
            serde::de::Error::custom(format!("table {text:?} is not 3, 4 or beyond"))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_unique_and_overall_is_mean_of_suites_in_the_paper() {
        for t in [TABLE3, TABLE4, beyond()] {
            let mut labels: Vec<&str> = t.iter().map(|r| r.label).collect();
            labels.sort();
            labels.dedup();
            assert_eq!(labels.len(), t.len());
            for r in t.iter() {
                if let Some(p) = r.paper {
                    // The paper's Overall is the mean of Goal and RNI (to its rounding).
                    assert!(
                        (p.overall - (p.goal + p.rni) / 2.0).abs() < 0.0016,
                        "{}",
                        r.label
                    );
                }
            }
        }
    }
}
