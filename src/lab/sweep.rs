//! The settings sweep: one run of the lab per *cell* of a committed grid (`sweeps/*.toml`),
//! each cell a setting (dataset, dynamics, map, training regime) given as profile overrides,
//! then statistics over (seed, task) and figures against each axis.
//!
//! Grid file (TOML, unknown keys refused):
//!
//! ```toml
//! profile = "sweep"          # a built-in profile name or a profile file
//! seeds = 5
//! tables = ["3", "4", "beyond"]
//! rows = ["SF", "PSM", "RL"] # row labels of those tables
//! [[cell]]
//! name = "rw-1000"           # unique; also the cell's output folder
//! label = "random walk, 1,000 transitions"
//! set = ["data.kind=random-walk", "data.size=1000"]   # `--set` overrides
//! map = "four-room:21"       # optional, as `--map`
//! [cell.x]                   # the cell's position on each axis it belongs to
//! coverage = 1000.0
//! ```
//!
//! A cell's raw tables go to `<out>/<name>/` (as `reproduce --out` writes them) beside
//! `per_task.csv` (row, seed, suite, task, accuracy, normalised return), written atomically once
//! the cell has finished: a cell with a `per_task.csv` is done and is skipped unless `--fresh`;
//! `--cells a,b` runs only those cells (any cell can be rerun alone, and cells can be spread over
//! machines into one output folder). `report` reads every finished cell and writes
//! `<out>/summary.csv`, `<out>/settings.md` and `<out>/figures/settings_<axis>.svg`, and, for a
//! grid with a `coverage` axis, the regret-against-concentrability scatter ([`super::regret`]).
//!
//! Statistics ([`super::stats`]): per (cell, row, suite) the interquartile mean over the
//! (seed, task) scores with its 95 % stratified-bootstrap interval, beside the mean ± s.e. over
//! seeds.

use super::stats::{self, Interval};
use super::{Plan, RepCache, RunSpec};
use crate::error::{Error, Result};
use crate::lab::tables::TableId;
use crate::profile::Profile;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Significance of the bootstrap intervals.
pub const ALPHA: f64 = 0.05;

/// A grid of settings: the rows and seeds every cell runs, and the cells.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Grid {
    pub profile: String,
    pub seeds: usize,
    pub tables: Vec<String>,
    pub rows: Vec<String>,
    #[serde(rename = "cell")]
    pub cells: Vec<Cell>,
}

/// One setting of the grid.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Cell {
    pub name: String,
    pub label: String,
    #[serde(default)]
    pub set: Vec<String>,
    #[serde(default)]
    pub map: Option<String>,
    /// Position on each axis the cell belongs to.
    #[serde(default)]
    pub x: BTreeMap<String, f64>,
}

impl Grid {
    /// Reads and checks a grid file; errors name the file (and the line for TOML errors).
    pub fn load(path: &Path) -> Result<Grid> {
        let text = crate::io::read_text(path)?;
        let origin = path.display().to_string();
        let grid: Grid = toml::from_str(&text).map_err(|e| {
            let line = e
                .span()
                .map(|s| text[..s.start].matches('\n').count() + 1)
                .map(|l| format!(", line {l}"))
                .unwrap_or_default();
            Error::Input(format!("{origin}{line}: {}", e.message()))
        })?;
        grid.check(&origin)?;
        Ok(grid)
    }

    fn check(&self, origin: &str) -> Result<()> {
        if self.cells.is_empty() {
            return Err(Error::Input(format!("{origin}: the grid has no [[cell]]")));
        }
        if self.rows.is_empty() {
            return Err(Error::Input(format!("{origin}: field rows is empty")));
        }
        let mut names = std::collections::HashSet::new();
        for (i, c) in self.cells.iter().enumerate() {
            let ok = !c.name.is_empty()
                && c.name
                    .chars()
                    .all(|ch| ch.is_ascii_alphanumeric() || ch == '-' || ch == '_');
            if !ok {
                return Err(Error::Input(format!(
                    "{origin}: cell {} field name {:?} must be non-empty letters, digits, - or _",
                    i + 1,
                    c.name
                )));
            }
            if !names.insert(c.name.as_str()) {
                return Err(Error::Input(format!(
                    "{origin}: cell {} field name {:?} is used twice",
                    i + 1,
                    c.name
                )));
            }
            if let Some((axis, v)) = c.x.iter().find(|(_, v)| !v.is_finite()) {
                return Err(Error::Input(format!(
                    "{origin}: cell {:?} field x.{axis} is {v}, not a finite number",
                    c.name
                )));
            }
        }
        Ok(())
    }

    /// The cells named in `only` (every cell when `None`); an unknown name is an error.
    pub fn select(&self, only: Option<&[String]>) -> Result<Vec<&Cell>> {
        let Some(only) = only else {
            return Ok(self.cells.iter().collect());
        };
        only.iter()
            .map(|n| {
                self.cells.iter().find(|c| &c.name == n).ok_or_else(|| {
                    let known: Vec<&str> = self.cells.iter().map(|c| c.name.as_str()).collect();
                    Error::param(
                        "sweep",
                        "cells",
                        format!("no cell {n:?}; the cells are {}", known.join(", ")),
                    )
                })
            })
            .collect()
    }

    /// The run spec of one cell (validated), writing into `out/<cell>/`.
    pub fn spec(
        &self,
        cell: &Cell,
        out: &Path,
        gamma: f64,
        show_progress: bool,
    ) -> Result<RunSpec> {
        let mut profile = Profile::by_name(&self.profile)?;
        for s in &cell.set {
            profile
                .set(s)
                .map_err(|e| Error::Input(format!("cell {:?}, set {s:?}: {e}", cell.name)))?;
        }
        let tables = self
            .tables
            .iter()
            .map(|t| {
                TableId::parse(t).ok_or_else(|| {
                    Error::param(
                        "sweep",
                        "tables",
                        format!("{t:?} is not a table; use 3, 4 or beyond"),
                    )
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let spec = RunSpec {
            tables,
            seeds: self.seeds,
            profile,
            gamma,
            out_dir: out.join(&cell.name),
            goal_csv: None,
            rni_csv: None,
            map: cell.map.as_ref().map(PathBuf::from),
            show_progress,
            shard: None,
            rows: Some(self.rows.clone()),
            fresh: true,
        };
        spec.validate()?;
        Ok(spec)
    }
}

/// One per-task score of a finished cell.
#[derive(Clone, Debug, PartialEq, serde::Serialize, Deserialize)]
pub struct TaskScore {
    pub row: String,
    pub seed: usize,
    pub suite: String,
    pub task: usize,
    pub task_name: String,
    pub accuracy: f64,
    pub normalised_return: f64,
}

fn per_task_path(out: &Path, cell: &Cell) -> PathBuf {
    out.join(&cell.name).join("per_task.csv")
}

/// Runs the cells (skipping finished ones unless `fresh`); `say` reports progress.
pub fn run(
    grid: &Grid,
    cells: &[&Cell],
    out: &Path,
    gamma: f64,
    fresh: bool,
    show_progress: bool,
    mut say: impl FnMut(&str),
) -> Result<()> {
    for cell in cells {
        let done = per_task_path(out, cell);
        if done.exists() && !fresh {
            say(&format!(
                "cell {}: finished ({} exists; --fresh reruns it)",
                cell.name,
                done.display()
            ));
            continue;
        }
        let t0 = std::time::Instant::now();
        let plan = Plan::build(grid.spec(cell, out, gamma, show_progress)?)?;
        let results = super::run(&plan, &RepCache::new())?;
        let mut scores = Vec::new();
        // A row named by several tables (Oracle, GCRL+SF, ...) is one pair: its scores once.
        let mut seen = std::collections::HashSet::new();
        for (_, records) in &results.tables {
            for r in records.iter().filter(|r| r.is_ok() && seen.insert(r.key())) {
                let suite = Some(&plan.suite(r.suite).suite);
                for (k, (acc, ret)) in r.task_accuracy.iter().zip(&r.task_return).enumerate() {
                    scores.push(TaskScore {
                        row: r.row.clone(),
                        seed: r.seed,
                        suite: r.suite.to_string(),
                        task: k,
                        task_name: suite.map(|s| s.tasks[k].name.clone()).unwrap_or_default(),
                        accuracy: *acc,
                        normalised_return: *ret,
                    });
                }
            }
        }
        crate::io::write_csv(&done, &scores)?;
        say(&format!(
            "cell {}: {} per-task scores in {:.1}s -> {}",
            cell.name,
            scores.len(),
            t0.elapsed().as_secs_f64(),
            done.display()
        ));
    }
    Ok(())
}

/// Reads a finished cell's per-task scores (`None` when the cell has not finished).
pub fn read_cell(out: &Path, cell: &Cell) -> Result<Option<Vec<TaskScore>>> {
    let path = per_task_path(out, cell);
    if !path.exists() {
        return Ok(None);
    }
    let bytes = crate::io::read_input(&path, crate::io::MAX_INPUT_BYTES)?;
    let origin = path.display().to_string();
    let scores: Vec<TaskScore> = crate::io::CsvReader::new(&origin).deserialize(&bytes)?;
    // One score per (row, seed, suite, task): a line repeated for a row that two tables name
    // is the same pair's score, kept once.
    let mut seen = std::collections::HashSet::new();
    Ok(Some(
        scores
            .into_iter()
            .filter(|s| seen.insert((s.row.clone(), s.seed, s.suite.clone(), s.task)))
            .collect(),
    ))
}

/// One line of a cell's `coverage.csv` (written by the lab for a non-default dataset).
#[derive(Clone, Debug, Deserialize)]
pub struct CoverageLine {
    pub seed: usize,
    pub suite: String,
    pub transitions: f64,
    pub state_coverage: f64,
    pub state_action_coverage: f64,
    pub concentrability_median: f64,
    pub concentrability_finite: f64,
}

/// Every finished cell's coverage lines, by cell name (a default-dataset cell has none).
pub fn read_coverage(grid: &Grid, out: &Path) -> Result<Vec<(String, CoverageLine)>> {
    let mut all = Vec::new();
    for cell in &grid.cells {
        let path = out.join(&cell.name).join("coverage.csv");
        if !path.exists() {
            continue;
        }
        let bytes = crate::io::read_input(&path, crate::io::MAX_INPUT_BYTES)?;
        let origin = path.display().to_string();
        let lines: Vec<CoverageLine> = crate::io::CsvReader::new(&origin).deserialize(&bytes)?;
        all.extend(lines.into_iter().map(|l| (cell.name.clone(), l)));
    }
    Ok(all)
}

/// One line of the summary: a statistic of (cell, row, suite, metric).
#[derive(Clone, Debug, serde::Serialize, Deserialize)]
pub struct SummaryLine {
    pub cell: String,
    pub row: String,
    pub suite: String,
    pub metric: String,
    pub iqm: f64,
    pub ci_lo: f64,
    pub ci_hi: f64,
    pub mean: f64,
    pub se: f64,
    pub seeds: usize,
    pub tasks: usize,
}

/// The `seeds x tasks` matrix of one metric of (row, suite) in a cell's scores; rows with
/// missing tasks on some seed are left out (`None`).
fn matrix(scores: &[TaskScore], row: &str, suite: &str, ret: bool) -> Option<Vec<Vec<f64>>> {
    let mut by_seed: BTreeMap<usize, Vec<(usize, f64)>> = BTreeMap::new();
    for s in scores.iter().filter(|s| s.row == row && s.suite == suite) {
        let v = if ret { s.normalised_return } else { s.accuracy };
        by_seed.entry(s.seed).or_default().push((s.task, v));
    }
    let m: Vec<Vec<f64>> = by_seed
        .into_values()
        .map(|mut v| {
            v.sort_by_key(|p| p.0);
            v.into_iter().map(|p| p.1).collect()
        })
        .collect();
    (!m.is_empty()).then_some(m)
}

/// Statistics of every finished cell: per (cell, row, suite, metric).
pub fn summarise(grid: &Grid, out: &Path) -> Result<Vec<SummaryLine>> {
    let mut lines = Vec::new();
    for cell in &grid.cells {
        let Some(scores) = read_cell(out, cell)? else {
            continue;
        };
        let mut suites: Vec<&str> = scores.iter().map(|s| s.suite.as_str()).collect();
        suites.sort_unstable();
        suites.dedup();
        for row in &grid.rows {
            for suite in &suites {
                for (metric, ret) in [("accuracy", false), ("normalised_return", true)] {
                    let Some(m) = matrix(&scores, row, suite, ret) else {
                        continue;
                    };
                    let tag = format!("{}/{row}/{suite}/{metric}", cell.name);
                    if let Some(i) = stats::summarise(&m, ALPHA, &tag) {
                        lines.push(line(&cell.name, row, suite, metric, i));
                    }
                }
            }
        }
    }
    Ok(lines)
}

fn line(cell: &str, row: &str, suite: &str, metric: &str, i: Interval) -> SummaryLine {
    SummaryLine {
        cell: cell.into(),
        row: row.into(),
        suite: suite.into(),
        metric: metric.into(),
        iqm: i.iqm,
        ci_lo: i.lo,
        ci_hi: i.hi,
        mean: i.mean,
        se: i.se,
        seeds: i.runs,
        tasks: i.tasks,
    }
}

/// The axes the grid's cells name, in first-seen order.
pub fn axes(grid: &Grid) -> Vec<String> {
    let mut out: Vec<String> = Vec::new();
    for c in &grid.cells {
        for a in c.x.keys() {
            if !out.contains(a) {
                out.push(a.clone());
            }
        }
    }
    out
}

/// The Markdown report: per suite, a table of rows x cells, "IQM [lo, hi]" of accuracy, then
/// the same of normalised return.
pub fn markdown(grid: &Grid, lines: &[SummaryLine], title: &str) -> String {
    let mut md = format!(
        "# {title}\n\nInterquartile mean over (seed, task) with its 95 % stratified-bootstrap \
         interval ({} replicates; Agarwal et al. 2021), from `per_task.csv` of each cell. \
         Profile `{}`, {} seeds. A cell not run yet shows `—`.\n\n",
        stats::BOOTSTRAP_REPLICATES,
        grid.profile,
        grid.seeds
    );
    md.push_str("| cell | setting |\n|---|---|\n");
    for c in &grid.cells {
        let sets = if c.set.is_empty() && c.map.is_none() {
            "(profile defaults)".to_string()
        } else {
            let mut v: Vec<String> = c.set.iter().map(|s| format!("`{s}`")).collect();
            if let Some(m) = &c.map {
                v.push(format!("`--map {m}`"));
            }
            v.join(" ")
        };
        md.push_str(&format!("| {} | {}: {sets} |\n", c.name, c.label));
    }
    let mut suites: Vec<&str> = lines.iter().map(|l| l.suite.as_str()).collect();
    suites.sort_unstable();
    suites.dedup();
    for metric in ["accuracy", "normalised_return"] {
        for suite in &suites {
            md.push_str(&format!("\n## {metric}, {suite} tasks\n\n| row |"));
            for c in &grid.cells {
                md.push_str(&format!(" {} |", c.name));
            }
            md.push_str("\n|---|");
            md.push_str(&"---|".repeat(grid.cells.len()));
            md.push('\n');
            for row in &grid.rows {
                md.push_str(&format!("| {row} |"));
                for c in &grid.cells {
                    let l = lines.iter().find(|l| {
                        l.cell == c.name && &l.row == row && l.suite == *suite && l.metric == metric
                    });
                    match l {
                        Some(l) => md
                            .push_str(&format!(" {:.3} [{:.3}, {:.3}] |", l.iqm, l.ci_lo, l.ci_hi)),
                        None => md.push_str(" — |"),
                    }
                }
                md.push('\n');
            }
        }
    }
    md
}

/// The compute each finished cell took: the CPU-seconds of its (learner, inference, seed)
/// pairs, summed from the cell's `cost.csv` (training, inference phases, evaluation, ceilings,
/// curves; the threads' own CPU time, so meaningful on a shared machine), and the total.
fn cost_markdown(grid: &Grid, out: &Path) -> String {
    let mut md = String::from(
        "\n## Compute per cell\n\nCPU-seconds of the cell's (learner, inference, seed) pairs, \
         summed from its `cost.csv` (the pairs run on every core, so the wall time on `n` cores \
         is at least the sum over `n`). A cell not run yet shows `—`.\n\n| cell | CPU-s |\n|---|---|\n",
    );
    let mut total = 0.0;
    for c in &grid.cells {
        let rows = super::cost::read(&out.join(&c.name));
        let cpu: f64 = rows
            .iter()
            .filter(|r| r.part == "pair")
            .filter_map(|r| r.total_s)
            .sum();
        if per_task_path(out, c).exists() && !rows.is_empty() {
            total += cpu;
            md.push_str(&format!("| {} | {cpu:.0} |\n", c.name));
        } else {
            md.push_str(&format!("| {} | — |\n", c.name));
        }
    }
    md.push_str(&format!("| all finished cells | {total:.0} |\n"));
    md
}

/// One figure series: a row's IQM with its interval at each x of an axis.
pub type Band = (String, Vec<(f64, f64, f64, f64)>);

/// Per axis and suite, the accuracy (or return) bands of every row along the cells on that axis.
pub fn bands(
    grid: &Grid,
    lines: &[SummaryLine],
    axis: &str,
    suite: &str,
    metric: &str,
) -> Vec<Band> {
    let mut cells: Vec<(&Cell, f64)> = grid
        .cells
        .iter()
        .filter_map(|c| c.x.get(axis).map(|x| (c, *x)))
        .collect();
    cells.sort_by(|a, b| a.1.total_cmp(&b.1));
    grid.rows
        .iter()
        .map(|row| {
            let pts = cells
                .iter()
                .filter_map(|(c, x)| {
                    lines
                        .iter()
                        .find(|l| {
                            l.cell == c.name
                                && &l.row == row
                                && l.suite == suite
                                && l.metric == metric
                        })
                        .map(|l| (*x, l.iqm, l.ci_lo, l.ci_hi))
                })
                .collect();
            (row.clone(), pts)
        })
        .filter(|(_, p): &Band| !p.is_empty())
        .collect()
}

/// Writes `summary.csv`, `settings.md` and the per-axis figures from every finished cell.
/// `notes_template`, when given, is rendered into `<out>/NOTES.md` ([`render_notes`]).
pub fn report(
    grid: &Grid,
    out: &Path,
    title: &str,
    gamma: f64,
    notes_template: Option<&Path>,
) -> Result<Vec<PathBuf>> {
    let lines = summarise(grid, out)?;
    let mut written = Vec::new();
    let summary = out.join("summary.csv");
    crate::io::write_csv(&summary, &lines)?;
    written.push(summary);
    let md = out.join("settings.md");
    let mut text = markdown(grid, &lines, title);
    text.push_str(&cost_markdown(grid, out));
    crate::io::write_atomic(&md, text.as_bytes())?;
    written.push(md);
    let temporal_path = out.join("temporal_distances.csv");
    let temporal = temporal_distances(gamma)?;
    crate::io::write_csv(&temporal_path, &temporal)?;
    written.push(temporal_path);
    if let Some(template) = notes_template {
        let text = crate::io::read_text(template)?;
        let notes = out.join("NOTES.md");
        let coverage = read_coverage(grid, out)?;
        let pending = pending_cells(grid, out);
        let text = render_notes(&text, &lines, &temporal, &coverage, &pending)?;
        crate::io::write_atomic(&notes, text.as_bytes())?;
        written.push(notes);
    }
    let mut suites: Vec<&str> = lines.iter().map(|l| l.suite.as_str()).collect();
    suites.sort_unstable();
    suites.dedup();
    for axis in axes(grid) {
        for metric in ["accuracy", "normalised_return"] {
            let panels: Vec<(String, Vec<Band>)> = suites
                .iter()
                .map(|s| (format!("{s} tasks"), bands(grid, &lines, &axis, s, metric)))
                .collect();
            let path = out
                .join("figures")
                .join(format!("settings_{axis}_{metric}.svg"));
            bands_svg(
                &path,
                &format!("{metric} (IQM, 95% CI) against {axis}"),
                &axis,
                metric,
                axis_is_log(grid, &axis),
                &panels,
            )?;
            written.push(path);
        }
    }
    Ok(written)
}

/// Panels side by side (one per suite), each row a line through its IQMs with its interval as
/// a translucent band; the x axis on log10 when `log`.
fn bands_svg(
    path: &Path,
    title: &str,
    x_desc: &str,
    y_desc: &str,
    log: bool,
    panels: &[(String, Vec<Band>)],
) -> Result<()> {
    use super::figures::{plot_err, register_font};
    use plotters::prelude::*;
    register_font();
    let axes = BandAxes {
        x_desc,
        y_desc,
        log,
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (460 * panels.len().max(1) as u32, 420))
            .into_drawing_area();
        let areas = super::figures::titled_panels(&root, title, panels.len())?;
        for ((name, bands), area) in panels.iter().zip(&areas) {
            band_panel(area, name, bands, &axes)?;
        }
        root.present().map_err(plot_err)?;
    }
    crate::io::write_atomic(path, svg.as_bytes())
}

/// The axes of a band figure: their descriptions and whether x is on log10.
struct BandAxes<'a> {
    x_desc: &'a str,
    y_desc: &'a str,
    log: bool,
}

impl BandAxes<'_> {
    fn x(&self, x: f64) -> f64 {
        if self.log { x.log10() } else { x }
    }
    /// The x range of the bands (padded; `0..1` when empty) and the y range (`0..1` at least).
    fn ranges(&self, bands: &[Band]) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
        let xs = bands.iter().flat_map(|b| b.1.iter().map(|p| self.x(p.0)));
        let (mut x0, mut x1) = xs.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
            (a.min(x), b.max(x))
        });
        if !x0.is_finite() {
            (x0, x1) = (0.0, 1.0);
        }
        let pad = ((x1 - x0) * 0.05).max(0.05);
        let ys = bands
            .iter()
            .flat_map(|b| b.1.iter().flat_map(|p| [p.2, p.3]));
        let y0 = ys.clone().fold(0.0, f64::min);
        let y1 = ys.fold(1.0, f64::max) * 1.02;
        (x0 - pad..x1 + pad, y0..y1)
    }
}

/// One panel of [`bands_svg`]: every row's band, line and points, and the legend.
fn band_panel(
    area: &plotters::drawing::DrawingArea<
        plotters::prelude::SVGBackend<'_>,
        plotters::coord::Shift,
    >,
    name: &str,
    bands: &[Band],
    axes: &BandAxes,
) -> Result<()> {
    use super::figures::plot_err;
    use plotters::prelude::*;
    let (x_range, y_range) = axes.ranges(bands);
    let x_label = if axes.log {
        format!("log10 {}", axes.x_desc)
    } else {
        axes.x_desc.to_string()
    };
    let mut chart = ChartBuilder::on(area)
        .caption(name, ("sans-serif", 13))
        .margin(12)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(x_range, y_range)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(axes.y_desc)
        .label_style(("sans-serif", 11))
        .draw()
        .map_err(plot_err)?;
    let tx = |x: f64| axes.x(x);
    for (k, (row, pts)) in bands.iter().enumerate() {
        let colour = Palette99::pick(k).to_rgba();
        let mut poly: Vec<(f64, f64)> = pts.iter().map(|p| (tx(p.0), p.3)).collect();
        poly.extend(pts.iter().rev().map(|p| (tx(p.0), p.2)));
        chart
            .draw_series(std::iter::once(Polygon::new(
                poly,
                colour.mix(0.15).filled(),
            )))
            .map_err(plot_err)?;
        chart
            .draw_series(LineSeries::new(
                pts.iter().map(|p| (tx(p.0), p.1)),
                colour.stroke_width(2),
            ))
            .map_err(plot_err)?
            .label(row.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour));
        chart
            .draw_series(
                pts.iter()
                    .map(|p| Circle::new((tx(p.0), p.1), 3, colour.filled())),
            )
            .map_err(plot_err)?;
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 10))
        .position(SeriesLabelPosition::LowerLeft)
        .draw()
        .map_err(plot_err)
}

/// Renders `template` from the committed `<out>/summary.csv` and `<out>/temporal_distances.csv`
/// (what a test compares with the committed `<out>/NOTES.md`).
pub fn render_committed(grid: &Grid, out: &Path, template: &Path) -> Result<String> {
    let read = |name: &str| -> Result<Vec<u8>> {
        crate::io::read_input(&out.join(name), crate::io::MAX_INPUT_BYTES)
    };
    let origin = out.join("summary.csv").display().to_string();
    let lines: Vec<SummaryLine> =
        crate::io::CsvReader::new(&origin).deserialize(&read("summary.csv")?)?;
    let origin = out.join("temporal_distances.csv").display().to_string();
    let temporal: Vec<super::temporal::DistanceStats> =
        crate::io::CsvReader::new(&origin).deserialize(&read("temporal_distances.csv")?)?;
    let coverage = read_coverage(grid, out)?;
    let pending = pending_cells(grid, out);
    render_notes(
        &crate::io::read_text(template)?,
        &lines,
        &temporal,
        &coverage,
        &pending,
    )
}

/// The grid's cells that have not finished (no `per_task.csv` in `out`).
pub fn pending_cells(grid: &Grid, out: &Path) -> Vec<String> {
    grid.cells
        .iter()
        .filter(|c| !per_task_path(out, c).exists())
        .map(|c| c.name.clone())
        .collect()
}

/// Renders a notes template: every `{{cell|row|suite|metric|field}}` becomes that summary
/// line's field (`iqm`, `ci_lo`, `ci_hi`, `mean`, `se`), every
/// `{{temporal|dynamics|distance|field}}` a field of [`temporal_distances`] and every
/// `{{coverage|cell|suite|field}}` the mean over seeds of a field of the cell's `coverage.csv`,
/// every `{{paper|row|suite}}` the paper's value of a Table 3/4 row (`goal`, `rni`, `overall`),
/// printed with three decimals (`inf` for an infinite value); a placeholder of a cell in
/// `pending` (a grid cell that has not finished) renders as `not run`; any other text is kept. A placeholder that names nothing is an error naming it,
/// so every number the notes quote comes from the CSVs.
pub fn render_notes(
    template: &str,
    lines: &[SummaryLine],
    temporal: &[super::temporal::DistanceStats],
    coverage: &[(String, CoverageLine)],
    pending: &[String],
) -> Result<String> {
    let mut out = String::with_capacity(template.len());
    let mut rest = template;
    while let Some(start) = rest.find("{{") {
        out.push_str(&rest[..start]);
        let after = &rest[start + 2..];
        let end = after.find("}}").ok_or_else(|| {
            Error::Input(format!(
                "notes template: unclosed {{{{ at {:?}",
                &after[..after.len().min(40)]
            ))
        })?;
        let key = &after[..end];
        let parts: Vec<&str> = key.split('|').map(str::trim).collect();
        let cell = match parts.as_slice() {
            ["coverage", cell, ..] => Some(*cell),
            [cell, _, _, _, _] => Some(*cell),
            _ => None,
        };
        if cell.is_some_and(|c| pending.iter().any(|p| p == c)) {
            out.push_str("not run");
            rest = &after[end + 2..];
            continue;
        }
        let v = lookup(key, lines, temporal, coverage)?;
        if v.is_infinite() {
            out.push_str("inf");
        } else {
            out.push_str(&format!("{v:.3}"));
        }
        rest = &after[end + 2..];
    }
    out.push_str(rest);
    Ok(out)
}

/// The paper's number for `row` on `suite` (goal, rni or overall), as Tables 3 and 4 quote it.
fn paper_cell(row: &str, suite: &str) -> Option<f64> {
    let cell = [TableId::Three, TableId::Four]
        .iter()
        .flat_map(|t| t.rows())
        .find(|r| r.label == row)
        .and_then(|r| r.paper)?;
    match suite {
        "goal" => Some(cell.goal),
        "rni" => Some(cell.rni),
        "overall" => Some(cell.overall),
        _ => None,
    }
}

fn lookup(
    key: &str,
    lines: &[SummaryLine],
    temporal: &[super::temporal::DistanceStats],
    coverage: &[(String, CoverageLine)],
) -> Result<f64> {
    let parts: Vec<&str> = key.split('|').map(str::trim).collect();
    let missing = || {
        Error::Input(format!(
            "notes template: {{{{{key}}}}} names no committed value"
        ))
    };
    match parts.as_slice() {
        ["paper", row, suite] => paper_cell(row, suite).ok_or_else(missing),
        ["temporal", dynamics, distance, field] => {
            let t = temporal
                .iter()
                .find(|t| t.dynamics == *dynamics && t.distance == *distance)
                .ok_or_else(missing)?;
            match *field {
                "triangle_violation_frac" => Some(t.triangle_violation_frac),
                "triangle_max_excess" => Some(t.triangle_max_excess),
                "asymmetry_mean" => Some(t.asymmetry_mean),
                "asymmetry_max" => Some(t.asymmetry_max),
                "mean_distance" => Some(t.mean_distance),
                "optimism" => t.optimism,
                _ => None,
            }
            .ok_or_else(missing)
        }
        ["coverage", cell, suite, field] => {
            let v: Vec<f64> = coverage
                .iter()
                .filter(|(c, l)| c == cell && l.suite == *suite)
                .map(|(_, l)| match *field {
                    "transitions" => Some(l.transitions),
                    "state_coverage" => Some(l.state_coverage),
                    "state_action_coverage" => Some(l.state_action_coverage),
                    "concentrability_median" => Some(l.concentrability_median),
                    "concentrability_finite" => Some(l.concentrability_finite),
                    _ => None,
                })
                .collect::<Option<Vec<f64>>>()
                .ok_or_else(missing)?;
            if v.is_empty() {
                return Err(missing());
            }
            Ok(v.iter().sum::<f64>() / v.len() as f64)
        }
        [cell, row, suite, metric, field] => {
            let l = lines
                .iter()
                .find(|l| {
                    l.cell == *cell && l.row == *row && l.suite == *suite && l.metric == *metric
                })
                .ok_or_else(missing)?;
            match *field {
                "iqm" => Ok(l.iqm),
                "ci_lo" => Ok(l.ci_lo),
                "ci_hi" => Ok(l.ci_hi),
                "mean" => Ok(l.mean),
                "se" => Ok(l.se),
                _ => Err(missing()),
            }
        }
        _ => Err(missing()),
    }
}

/// The exact temporal-distance statistics ([`super::temporal`]) of the four-room map under
/// every slip preset: the mechanism behind HILP's (GCRL's) response to stochastic dynamics.
pub fn temporal_distances(gamma: f64) -> Result<Vec<super::temporal::DistanceStats>> {
    use crate::env::{GridWorld, Slip};
    let mut out = Vec::new();
    for slip in [Slip::None, Slip::Sps1999, Slip::FrozenLake, Slip::Aima] {
        let env = GridWorld::four_room().with_slip(slip)?;
        out.extend(super::temporal::distance_stats(
            &env,
            gamma,
            &slip.to_string(),
        )?);
    }
    Ok(out)
}

/// An axis whose positions span more than a factor 20 (dataset sizes) is drawn on log10.
fn axis_is_log(grid: &Grid, axis: &str) -> bool {
    let xs: Vec<f64> = grid
        .cells
        .iter()
        .filter_map(|c| c.x.get(axis).copied())
        .collect();
    let lo = xs.iter().copied().fold(f64::INFINITY, f64::min);
    let hi = xs.iter().copied().fold(0.0, f64::max);
    lo > 0.0 && hi / lo > 20.0
}

#[cfg(test)]
mod tests {
    use super::*;

    const GRID: &str = r#"
profile = "quick"
seeds = 2
tables = ["3"]
rows = ["Oracle", "1-step (exact)"]
[[cell]]
name = "base"
label = "the default"
[cell.x]
size = 340.0
[[cell]]
name = "g095"
label = "other"
set = ["fb.steps=10"]
[cell.x]
size = 20.0
"#;

    #[test]
    fn grid_parses_and_refuses_bad_cells() {
        let g: Grid = toml::from_str(GRID).unwrap();
        g.check("g.toml").unwrap();
        assert_eq!(axes(&g), vec!["size".to_string()]);
        assert!(g.select(Some(&["nope".into()])).is_err());
        let mut bad = g.clone();
        bad.cells[1].name = "base".into();
        assert!(
            bad.check("g.toml")
                .unwrap_err()
                .to_string()
                .contains("used twice")
        );
        bad.cells[1].name = "a/b".into();
        assert!(bad.check("g.toml").is_err());
        assert!(
            toml::from_str::<Grid>(&GRID.replace("seeds = 2", "seeds = 2\nbogus = 1")).is_err()
        );
    }

    #[test]
    fn cells_run_then_report_their_statistics() {
        let g: Grid = toml::from_str(GRID).unwrap();
        let out = std::env::temp_dir().join(format!("urlab-sweep-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&out);
        let cells = g.select(None).unwrap();
        run(&g, &cells, &out, 0.99, false, false, |_| {}).unwrap();
        let lines = summarise(&g, &out).unwrap();
        // The oracle scores 1 on every task of every cell; the interval collapses on it.
        let oracle: Vec<&SummaryLine> = lines
            .iter()
            .filter(|l| l.row == "Oracle" && l.metric == "accuracy")
            .collect();
        assert_eq!(oracle.len(), 4, "2 cells x 2 suites");
        for l in &oracle {
            assert_eq!(
                (l.iqm, l.ci_lo, l.ci_hi, l.seeds),
                (1.0, 1.0, 1.0, 2),
                "{l:?}"
            );
        }
        let small = lines
            .iter()
            .find(|l| l.cell == "g095" && l.row == "1-step (exact)" && l.suite == "goal")
            .unwrap();
        assert_eq!(small.tasks, 8);
        // Reading the per-task file back gives the same per-seed means as the raw table.
        let raw = crate::lab::report::read_raw(&out.join("g095").join("table3.csv")).unwrap();
        let rec = raw
            .iter()
            .find(|r| r.row == "1-step (exact)" && r.suite == "goal" && r.seed == 1)
            .unwrap();
        let scores = read_cell(&out, &g.cells[1]).unwrap().unwrap();
        let mine: Vec<f64> = scores
            .iter()
            .filter(|s| s.row == "1-step (exact)" && s.suite == "goal" && s.seed == 1)
            .map(|s| s.accuracy)
            .collect();
        assert_eq!(mine.len(), 8);
        let mean = mine.iter().sum::<f64>() / 8.0;
        assert!((mean - rec.accuracy.unwrap()).abs() < 1e-12);
        // A finished cell is skipped; the report is written.
        let mut said = Vec::new();
        run(&g, &cells, &out, 0.99, false, false, |l| {
            said.push(l.to_string())
        })
        .unwrap();
        assert!(said.iter().all(|l| l.contains("finished")), "{said:?}");
        let files = report(&g, &out, "test", 0.99, None).unwrap();
        let lines = summarise(&g, &out).unwrap();
        let t = temporal_distances(0.99).unwrap();
        let txt = render_notes("Oracle {{g095|Oracle|goal|accuracy|iqm}}, slip {{temporal|sps1999|support_path|optimism}}.", &lines, &t, &[], &[]).unwrap();
        assert!(txt.starts_with("Oracle 1.000, slip 0."), "{txt}");
        assert!(render_notes("{{g095|Nope|goal|accuracy|iqm}}", &lines, &t, &[], &[]).is_err());
        assert!(render_notes("{{g095|Oracle|goal", &lines, &t, &[], &[]).is_err());
        assert!(files.iter().all(|f| f.exists()));
        let _ = std::fs::remove_dir_all(&out);
    }
}
