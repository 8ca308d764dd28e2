//! Ablations of the successor-measure families' training choices, measured rather than
//! asserted: each choice on (the profile as it is) and off, on the rows it affects, over the
//! run's seeds. `urlab ablate` writes `<out>/ablations.md` (and the raw CSVs of the "off" runs
//! under `<out>/ablations/<name>/`). The "on" numbers are the committed table rows themselves
//! (read from `<out>/table{3,4}.csv` when they hold every seed; otherwise they are run too).

use super::report::{Record, mean_se, read_raw};
use super::tables::TableId;
use super::{Plan, RunSpec};
use crate::error::Result;
use crate::io::write_atomic;
use crate::profile::Profile;
use std::path::Path;

/// One training choice and how to switch it off.
pub struct Ablation {
    pub name: &'static str,
    /// The choice as the profile makes it.
    pub on: &'static str,
    /// The alternative measured against it.
    pub off: &'static str,
    /// Affected rows: (table, row label).
    pub rows: &'static [(TableId, &'static str)],
    /// The `--set` overrides that switch it off (`urlab reproduce --set ...` reruns one).
    pub off_sets: &'static [&'static str],
}

/// Every ablation: training discount, sweeps, PSM centre, FB ortho weight, FB width, sf feature
/// whitening.
pub static ABLATIONS: &[Ablation] = &[
    Ablation {
        name: "train_gamma",
        on: "TD phases of fb and sf at train_gamma 0.95",
        off: "train_gamma = the scoring discount 0.99",
        rows: &[(TableId::Three, "SF"), (TableId::Three, "PVF+SF")],
        off_sets: &["fb.train_gamma=none", "sf.train_gamma=none"],
    },
    Ablation {
        name: "sweeps",
        on: "state-major sweeps, 5 latents x every free state x 5 actions per step",
        off: "full batches of the 340 dataset transitions, one latent per row",
        rows: &[(TableId::Three, "SF"), (TableId::Three, "PVF+SF")],
        off_sets: &["fb.sweep_latents=0", "sf.sweep_latents=0"],
    },
    Ablation {
        name: "psm_centre",
        on: "PSM centred at the code-blind fixed point (measure of the code-averaged policy)",
        off: "PSM centred at the mean of the codes' tables",
        rows: &[(TableId::Three, "PSM")],
        off_sets: &["psm.centre=code-mean"],
    },
    Ablation {
        name: "fb_ortho",
        on: "FB orthonormality weight 0.01",
        off: "FB orthonormality weight 1 (the reference's, unweighted cross term)",
        rows: &[(TableId::Three, "SF")],
        off_sets: &["fb.ortho_coef=1.0"],
    },
    Ablation {
        name: "fb_hidden",
        on: "FB networks 192 wide",
        off: "FB networks 128 wide (the previous default)",
        rows: &[(TableId::Three, "SF"), (TableId::Four, "FB+FF")],
        off_sets: &["fb.hidden=128"],
    },
    Ablation {
        name: "sf_whiten",
        on: "sf phase on features whitened over the dataset's states",
        off: "sf phase on the features as the representation gives them (one global scale)",
        rows: &[
            (TableId::Three, "GCRL+SF"),
            (TableId::Three, "MISL+SF"),
            (TableId::Three, "PVF+SF"),
            (TableId::Four, "PSM+SF"),
            (TableId::Four, "CR+SF"),
            (TableId::Four, "WM+SF"),
        ],
        off_sets: &["sf.whiten=false"],
    },
];

/// Runs `rows` of `table` with `profile` into `dir` and returns their records.
fn run_rows(
    base: &RunSpec,
    table: TableId,
    rows: &[&str],
    profile: Profile,
    dir: &Path,
) -> Result<Vec<Record>> {
    let spec = RunSpec {
        tables: vec![table],
        profile,
        out_dir: dir.to_path_buf(),
        rows: Some(rows.iter().map(|r| r.to_string()).collect()),
        shard: None,
        ..base.clone()
    };
    let plan = Plan::build(spec)?;
    let results = super::run(&plan, &super::RepCache::new())?;
    Ok(results
        .records(table)
        .iter()
        .filter(|r| rows.contains(&r.row.as_str()))
        .cloned()
        .collect())
}

/// Mean ± s.e. over seeds of one (row, suite) and the mean train seconds.
fn cell(records: &[Record], row: &str, suite: &str) -> (String, Option<f64>, Option<f64>) {
    let ok: Vec<&Record> = records
        .iter()
        .filter(|r| r.row == row && r.suite == suite && r.is_ok())
        .collect();
    let acc: Vec<f64> = ok.iter().filter_map(|r| r.accuracy).collect();
    if acc.is_empty() {
        return ("—".into(), None, None);
    }
    let (m, se) = mean_se(&acc);
    let ts: Vec<f64> = ok.iter().filter_map(|r| r.train_s).collect();
    let t = (!ts.is_empty()).then(|| ts.iter().sum::<f64>() / ts.len() as f64);
    (format!("{m:.3} ± {se:.3}"), Some(m), t)
}

/// Runs every ablation and writes `<out>/ablations.md`.
pub fn run(base: &RunSpec) -> Result<std::path::PathBuf> {
    let out = &base.out_dir;
    let mut md = format!(
        "# Ablations (profile `{}`, {} seeds, gamma {})\n\n\
         Each training choice of the successor-measure families on (the profile as committed) and \
         off, on the rows it affects; accuracy mean ± standard error over seeds, and the mean \
         training seconds of the row's learner (measured on a shared machine; the sf phase of an \
         X+SF row trains inside the row's evaluation and is not in it). Regenerate with `urlab ablate` (same flags as \
         `reproduce`). The \"on\" numbers are the committed table rows.\n\n\
         | Ablation | Row | On | Off | Goal on | Goal off | RNI on | RNI off | train s on / off |\n\
         |---|---|---|---|---|---|---|---|---|\n",
        base.profile.name, base.seeds, base.gamma
    );
    for ab in ABLATIONS {
        for &(table, row) in ab.rows {
            let committed = read_raw(&out.join(format!("table{}.csv", table.name())))?;
            let have = |recs: &[Record]| {
                (0..base.seeds).all(|s| {
                    ["goal", "rni"].iter().all(|suite| {
                        recs.iter().any(|r| {
                            r.row == row
                                && r.seed == s
                                && r.suite == *suite
                                && r.is_ok()
                                && r.profile == base.profile.name
                        })
                    })
                })
            };
            let on: Vec<Record> = if have(&committed) {
                committed
                    .into_iter()
                    .filter(|r| r.seed < base.seeds)
                    .collect()
            } else {
                let dir = out.join("ablations").join("on");
                run_rows(base, table, &[row], base.profile.clone(), &dir)?
            };
            let mut profile = base.profile.clone();
            for set in ab.off_sets {
                profile.set(set)?;
            }
            let dir = out.join("ablations").join(ab.name);
            let off = run_rows(base, table, &[row], profile, &dir)?;
            let (g_on, _, t_on) = cell(&on, row, "goal");
            let (g_off, _, t_off) = cell(&off, row, "goal");
            let (r_on, ..) = cell(&on, row, "rni");
            let (r_off, ..) = cell(&off, row, "rni");
            let t = |x: Option<f64>| x.map(|v| format!("{v:.1}")).unwrap_or_else(|| "—".into());
            md.push_str(&format!(
                "| {} | {row} | {} | {} | {g_on} | {g_off} | {r_on} | {r_off} | {} / {} |\n",
                ab.name,
                ab.on,
                format!("{} (`--set {}`)", ab.off, ab.off_sets.join(" --set ")),
                t(t_on),
                t(t_off)
            ));
        }
    }
    let path = out.join("ablations.md");
    write_atomic(&path, md.as_bytes())?;
    Ok(path)
}
