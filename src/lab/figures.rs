//! Figures as SVG (plotters, with the DejaVu Sans font shipped in `assets/` so that no system
//! font library is needed):
//!
//! * Pareto plots (the paper's Figures 2 and 5): overall accuracy against trainable parameters
//!   of the reward-based phase, log axis (plotted at params + 1 so that 0 fits), one point per
//!   row, the Pareto frontier (no other row is at least as accurate with no more parameters)
//!   drawn as a step line.
//! * Successor-measure heatmaps (Figures 7 and 8): for a few latents z of a family with a
//!   latent policy family, the predicted `M^{pi_z}(s0, a0, .)` over the grid beside the exact
//!   `M^{pi_z}(s0, a0, .)` of the policy it acts with.

use super::report::{CurvePoint, Record, Status, SuiteId, mean_se};
use crate::contract::LatentPolicies;
use crate::env::{GridWorld, N_ACTIONS};
use crate::error::{Error, Result};
use crate::exact;
use crate::tasks::Task;
use plotters::prelude::*;
use std::path::Path;
use std::sync::Once;

static FONT: &[u8] = include_bytes!("../../assets/DejaVuSans.ttf");
static REGISTER: Once = Once::new();

pub(crate) fn register_font() {
    REGISTER.call_once(|| {
        // The font is compiled in; if it failed to parse, drawing text reports the error.
        if plotters::style::register_font("sans-serif", FontStyle::Normal, FONT).is_err() {
            eprintln!("urlab: the bundled font assets/DejaVuSans.ttf did not parse");
        }
    });
}

pub(crate) fn plot_err(e: impl std::fmt::Display) -> Error {
    Error::Failed(format!("plotting: {e}"))
}

/// One point of a Pareto plot.
#[derive(Clone, Debug)]
pub struct ParetoPoint {
    pub label: String,
    pub params: u64,
    pub accuracy: f64,
}

/// Points from raw records: per row, overall accuracy (mean of the suites per seed, then over
/// seeds); rows without results on every suite are left out.
pub fn pareto_points(records: &[Record], order: &[&str]) -> Vec<ParetoPoint> {
    let mut out = Vec::new();
    for label in order {
        let recs: Vec<&Record> = records.iter().filter(|r| r.row == *label).collect();
        let seeds: std::collections::BTreeSet<usize> = recs.iter().map(|r| r.seed).collect();
        let mut overall = Vec::new();
        for seed in seeds {
            let per_suite: Vec<Option<f64>> = recs
                .iter()
                .filter(|r| r.seed == seed)
                .map(|r| {
                    if r.status.is_outside() {
                        Some(0.0)
                    } else {
                        r.accuracy
                    }
                })
                .collect();
            if !per_suite.is_empty() && per_suite.iter().all(Option::is_some) {
                overall.push(
                    per_suite.iter().map(|x| x.unwrap()).sum::<f64>() / per_suite.len() as f64,
                );
            }
        }
        if overall.is_empty() {
            continue;
        }
        let params = recs
            .iter()
            .filter_map(|r| r.trainable_params)
            .max()
            .unwrap_or(0);
        out.push(ParetoPoint {
            label: label.to_string(),
            params,
            accuracy: mean_se(&overall).0,
        });
    }
    out
}

/// Indices of the Pareto-optimal points, by increasing params.
pub fn pareto_front(points: &[ParetoPoint]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..points.len()).collect();
    idx.sort_by(|&a, &b| {
        points[a]
            .params
            .cmp(&points[b].params)
            .then(points[b].accuracy.total_cmp(&points[a].accuracy))
    });
    let mut front = Vec::new();
    let mut best = f64::NEG_INFINITY;
    for i in idx {
        if points[i].accuracy > best {
            best = points[i].accuracy;
            front.push(i);
        }
    }
    front
}

/// Writes a Pareto plot.
pub fn pareto_svg(path: &Path, title: &str, points: &[ParetoPoint]) -> Result<()> {
    register_font();
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let tmp = path.with_extension("svg.tmp");
    {
        let root = SVGBackend::new(&tmp, (820, 560)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let max_params = points.iter().map(|p| p.params).max().unwrap_or(1).max(10) as f64;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(20)
            .x_label_area_size(45)
            .y_label_area_size(55)
            .build_cartesian_2d((1.0f64..max_params * 10.0).log_scale(), 0.0f64..1.05)
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("trainable parameters of the reward-based phase + 1 (log)")
            .y_desc("overall accuracy")
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(plot_err)?;
        let front = pareto_front(points);
        let mut steps = Vec::new();
        for (k, &i) in front.iter().enumerate() {
            let x = points[i].params as f64 + 1.0;
            if k > 0 {
                steps.push((x, points[front[k - 1]].accuracy));
            }
            steps.push((x, points[i].accuracy));
        }
        if let Some(&last) = front.last() {
            steps.push((max_params * 10.0, points[last].accuracy));
        }
        chart
            .draw_series(LineSeries::new(steps, RED.stroke_width(2)))
            .map_err(plot_err)?
            .label("Pareto frontier");
        let mut placed: Vec<(f64, f64)> = Vec::new();
        for (i, p) in points.iter().enumerate() {
            let on_front = front.contains(&i);
            let colour = if on_front { RED } else { BLUE };
            let xy = (p.params as f64 + 1.0, p.accuracy);
            chart
                .draw_series(std::iter::once(Circle::new(xy, 5, colour.filled())))
                .map_err(plot_err)?;
            // Labels of nearby points (within a factor 3 in params and 0.03 in accuracy) are
            // stacked downwards so that they do not overprint.
            let mut label = (xy.0 * 1.15, xy.1 + 0.015);
            while placed
                .iter()
                .any(|&(x, y)| (label.0 / x).ln().abs() < 3f64.ln() && (label.1 - y).abs() < 0.03)
            {
                label.1 -= 0.035;
            }
            placed.push(label);
            chart
                .draw_series(std::iter::once(Text::new(
                    p.label.clone(),
                    label,
                    ("sans-serif", 13).into_font(),
                )))
                .map_err(plot_err)?;
        }
        root.present().map_err(plot_err)?;
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// Colour of a measure value on a white-to-dark-blue scale (log-compressed).
fn heat(v: f64, max: f64) -> RGBColor {
    let t = if max > 0.0 {
        (1.0 + 9.0 * (v.max(0.0) / max)).log10()
    } else {
        0.0
    };
    let c = |a: f64, b: f64| (a + (b - a) * t.clamp(0.0, 1.0)) as u8;
    RGBColor(c(255.0, 8.0), c(255.0, 48.0), c(255.0, 107.0))
}

/// One panel of a curve figure: a title, a y-axis label and named series of
/// `(step, mean, standard error)` points.
pub struct CurvePanel {
    pub title: String,
    pub y_desc: String,
    pub series: Vec<(String, Vec<(f64, f64, f64)>)>,
}

/// A white figure with a title line over `n` panels side by side (at least one): the
/// panels' drawing areas.
pub(crate) fn titled_panels<DB: DrawingBackend>(
    root: &DrawingArea<DB, plotters::coord::Shift>,
    title: &str,
    n: usize,
) -> Result<Vec<DrawingArea<DB, plotters::coord::Shift>>> {
    root.fill(&WHITE).map_err(plot_err)?;
    let (top, body) = root.split_vertically(34);
    top.draw(&Text::new(
        title.to_string(),
        (10, 8),
        ("sans-serif", 15).into_font(),
    ))
    .map_err(plot_err)?;
    Ok(body.split_evenly((1, n.max(1))))
}

/// Learning curves: panels side by side, each series a line with standard-error bars;
/// `x_desc` names the x axis (training steps, or PSM's codebook size).
pub fn curves_svg(path: &Path, title: &str, x_desc: &str, panels: &[CurvePanel]) -> Result<()> {
    register_font();
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let tmp = path.with_extension("svg.tmp");
    {
        let root =
            SVGBackend::new(&tmp, (460 * panels.len().max(1) as u32, 420)).into_drawing_area();
        let areas = titled_panels(&root, title, panels.len())?;
        for (panel, area) in panels.iter().zip(&areas) {
            let pts = panel.series.iter().flat_map(|s| s.1.iter());
            let xmax = pts.clone().map(|p| p.0).fold(1.0, f64::max);
            let ymax = pts.map(|p| p.1 + p.2).fold(0.0, f64::max).max(1e-9) * 1.05;
            let mut chart = ChartBuilder::on(area)
                .caption(&panel.title, ("sans-serif", 13))
                .margin(12)
                .x_label_area_size(35)
                .y_label_area_size(45)
                .build_cartesian_2d(0.0..xmax, 0.0..ymax)
                .map_err(plot_err)?;
            chart
                .configure_mesh()
                .x_desc(x_desc)
                .y_desc(panel.y_desc.as_str())
                .label_style(("sans-serif", 11))
                .draw()
                .map_err(plot_err)?;
            for (k, (name, pts)) in panel.series.iter().enumerate() {
                let colour = Palette99::pick(k).to_rgba();
                chart
                    .draw_series(LineSeries::new(
                        pts.iter().map(|p| (p.0, p.1)),
                        colour.stroke_width(2),
                    ))
                    .map_err(plot_err)?
                    .label(name.clone())
                    .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 16, y)], colour));
                chart
                    .draw_series(pts.iter().map(|p| {
                        PathElement::new(vec![(p.0, p.1 - p.2), (p.0, p.1 + p.2)], colour)
                    }))
                    .map_err(plot_err)?;
            }
            chart
                .configure_series_labels()
                .background_style(WHITE.mix(0.8))
                .border_style(BLACK)
                .label_font(("sans-serif", 11))
                .position(SeriesLabelPosition::LowerRight)
                .draw()
                .map_err(plot_err)?;
        }
        root.present().map_err(plot_err)?;
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// Mean and standard error over seeds of one row's curve on one suite (`sm`: the error
/// column instead of accuracy); points where every seed has a value.
fn curve_stats(records: &[&Record], suite: SuiteId, sm: bool) -> Vec<(f64, f64, f64)> {
    let curves: Vec<&[CurvePoint]> = records
        .iter()
        .filter(|r| r.suite == suite && !r.curve.is_empty())
        .map(|r| r.curve.as_slice())
        .collect();
    let Some(first) = curves.first() else {
        return Vec::new();
    };
    first
        .iter()
        .enumerate()
        .filter_map(|(k, p)| {
            let v: Option<Vec<f64>> = curves
                .iter()
                .map(|c| {
                    c.get(k)
                        .and_then(|p| if sm { p.sm_error } else { Some(p.accuracy) })
                })
                .collect();
            let (m, se) = mean_se(&v?);
            Some((p.step as f64, m, se))
        })
        .collect()
}

/// The text of a native row's curve figure: title, x axis, measure-error panel title.
struct CurveText {
    title: String,
    x_desc: &'static str,
    sm_title: &'static str,
}

/// What a family's snapshots are, in words: training steps unless the family says otherwise
/// (PSM's snapshots are closed-form fits of the first K codes); FB and VC-FB predict their
/// measure at their own training discount.
fn curve_text(learner: &str, label: &str) -> CurveText {
    let sm_title = match learner {
        "fb" | "cfb" => "successor-measure error (at train_gamma)",
        _ => "successor-measure error",
    };
    let (title, x_desc) = match learner {
        "psm" => (
            format!(
                "{label}: accuracy against the codebook size (closed-form fits of the first K codes), mean ± s.e. over seeds"
            ),
            "codebook size K (random policies)",
        ),
        "fb" => (
            format!("{label} (FB): learning curves, mean ± s.e. over seeds"),
            "training steps",
        ),
        _ => (
            format!("{label}: learning curves, mean ± s.e. over seeds"),
            "training steps",
        ),
    };
    CurveText {
        title,
        x_desc,
        sm_title,
    }
}

/// One native row's accuracy and (where its snapshots predict a measure) measure-error
/// panels, per suite.
fn native_panels(recs: &[&Record], sm_title: &str) -> Vec<CurvePanel> {
    let mut panels = vec![CurvePanel {
        title: "accuracy (curve subset of tasks)".into(),
        y_desc: "accuracy".into(),
        series: SuiteId::ALL
            .iter()
            .map(|&s| (s.to_string(), curve_stats(recs, s, false)))
            .collect(),
    }];
    let sm: Vec<(String, Vec<(f64, f64, f64)>)> = SuiteId::ALL
        .iter()
        .map(|&s| (s.to_string(), curve_stats(recs, s, true)))
        .collect();
    if sm.iter().any(|(_, pts)| !pts.is_empty()) {
        panels.push(CurvePanel {
            title: sm_title.into(),
            y_desc: "relative Frobenius error".into(),
            series: sm,
        });
    }
    panels
}

/// The learning-curve figures from the raw records of the tables: one figure per learner
/// whose native phase has snapshots (its records carry a curve), `curves_<learner>.svg`
/// (accuracy and, where the snapshots predict a measure, measure error per suite), in
/// registry order; and `curves_sf.svg`, every X+SF row whose sf phase has snapshots
/// (accuracy per suite). A row's records are those of the first table that holds it.
pub fn write_curves(dir: &Path, records: &[Record]) -> Result<Vec<std::path::PathBuf>> {
    let mut written = Vec::new();
    let rows_of = |label: &str| -> Vec<&Record> {
        let t: Vec<&Record> = records.iter().filter(|r| r.row == label).collect();
        let first = t.first().map(|r| r.table);
        t.into_iter().filter(|r| Some(r.table) == first).collect()
    };
    for learner in crate::registry::LEARNERS {
        let Some(first) = records
            .iter()
            .find(|r| r.learner == learner.name && r.inference == "native" && !r.curve.is_empty())
        else {
            continue;
        };
        let text = curve_text(learner.name, &first.row);
        let path = dir.join(format!("curves_{}.svg", learner.name.replace('-', "_")));
        let recs = rows_of(&first.row);
        curves_svg(
            &path,
            &text.title,
            text.x_desc,
            &native_panels(&recs, text.sm_title),
        )?;
        written.push(path);
    }
    let mut labels: Vec<String> = records
        .iter()
        .filter(|r| r.inference == "sf" && !r.curve.is_empty())
        .map(|r| r.row.clone())
        .collect();
    labels.sort();
    labels.dedup();
    if !labels.is_empty() {
        let panels: Vec<CurvePanel> = SuiteId::ALL
            .iter()
            .map(|&s| CurvePanel {
                title: format!("{s} accuracy (curve subset of tasks)"),
                y_desc: "accuracy".into(),
                series: labels
                    .iter()
                    .map(|l| (l.clone(), curve_stats(&rows_of(l), s, false)))
                    .collect(),
            })
            .collect();
        let path = dir.join("curves_sf.svg");
        curves_svg(
            &path,
            "X+SF: learning curves of the sf phase, mean ± s.e. over seeds",
            "training steps",
            &panels,
        )?;
        written.push(path);
    }
    Ok(written)
}

/// Heatmaps of predicted vs exact `M^{pi_z}(s0, a0, .)` for each latent in `zs`: one row of two
/// panels per latent.
pub fn measure_svg(
    path: &Path,
    title: &str,
    env: &GridWorld,
    family: &dyn LatentPolicies,
    zs: &[Vec<f64>],
    task: &Task,
    s0: usize,
    a0: usize,
    gamma: f64,
) -> Result<()> {
    register_font();
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let tmp = path.with_extension("svg.tmp");
    {
        let panel = 220u32;
        let root = SVGBackend::new(&tmp, (2 * panel + 40, zs.len() as u32 * panel + 50))
            .into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let (top, body) = root.split_vertically(40);
        top.draw(&Text::new(
            title.to_string(),
            (10, 10),
            ("sans-serif", 16).into_font(),
        ))
        .map_err(plot_err)?;
        let cells = body.split_evenly((zs.len(), 2));
        for (k, z) in zs.iter().enumerate() {
            let pi = family.policy(z, task);
            let predicted = family.predicted_measure(z);
            let truth =
                exact::successor_measure(env, &pi, family.measure_gamma().unwrap_or(gamma))?;
            let row = s0 * N_ACTIONS + a0;
            for (j, (m, name)) in [(&predicted, "predicted"), (&truth, "exact")]
                .into_iter()
                .enumerate()
            {
                let area = &cells[2 * k + j];
                let max = env
                    .free_states()
                    .iter()
                    .map(|&s| m[(row, s)])
                    .fold(0.0, f64::max);
                let mut chart = ChartBuilder::on(area)
                    .caption(
                        format!("z{k} {name} (white 0 .. dark blue {max:.2}, log)"),
                        ("sans-serif", 11),
                    )
                    .margin(6)
                    .build_cartesian_2d(0..env.cols() as i32, 0..env.rows() as i32)
                    .map_err(plot_err)?;
                chart
                    .draw_series((0..env.n_states()).map(|s| {
                        let (r, c) = env.coords(s);
                        let colour = if env.is_free(s) {
                            heat(m[(row, s)], max)
                        } else {
                            RGBColor(90, 90, 90)
                        };
                        let y = (env.rows() - 1 - r) as i32;
                        Rectangle::new([(c as i32, y), (c as i32 + 1, y + 1)], colour.filled())
                    }))
                    .map_err(plot_err)?;
                let (r0, c0) = env.coords(s0);
                let y0 = (env.rows() - 1 - r0) as i32;
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [(c0 as i32, y0), (c0 as i32 + 1, y0 + 1)],
                        RED.stroke_width(2),
                    )))
                    .map_err(plot_err)?;
            }
        }
        root.present().map_err(plot_err)?;
    }
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pareto_front_keeps_only_undominated_points() {
        let p = |l: &str, params, accuracy| ParetoPoint {
            label: l.into(),
            params,
            accuracy,
        };
        let pts = vec![
            p("a", 0, 0.5),
            p("b", 50, 0.9),
            p("c", 200, 0.7),
            p("d", 0, 0.6),
            p("e", 1000, 0.95),
        ];
        let front: Vec<&str> = pareto_front(&pts)
            .iter()
            .map(|&i| pts[i].label.as_str())
            .collect();
        assert_eq!(front, vec!["d", "b", "e"]);
    }

    #[test]
    fn pareto_svg_writes_a_file() {
        let dir = std::env::temp_dir().join(format!("urlab-fig-{}", std::process::id()));
        let path = dir.join("p.svg");
        let pts = vec![ParetoPoint {
            label: "x".into(),
            params: 0,
            accuracy: 0.5,
        }];
        pareto_svg(&path, "t", &pts).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(
            text.contains("<svg") && text.contains("overall accuracy"),
            "{text}"
        );
        assert!(!dir.join("p.svg.tmp").exists());
    }
}

/// Writes every figure into `<out>/figures/`: `fig2_pareto.svg` and `fig5_pareto.svg` from the
/// raw results of Tables 3 and 4 found in the plan's output directory, and
/// `measure_<learner>.svg` for every registered learner with a latent policy family and a row
/// in the plan, trained on seed 0 of the plan: drawn from `cache` when the run trained it;
/// otherwise an existing figure is kept (nothing is trained only to redraw it), and a missing
/// one is drawn after a training announced on stderr. A learner with no row in the plan is
/// skipped (its figure is not this run's). Returns one line per figure (`wrote PATH`, `kept PATH ...`).
pub fn write_all(plan: &super::Plan, cache: &super::RepCache) -> Result<Vec<String>> {
    use super::tables::TableId;
    let dir = plan.spec.out_dir.join("figures");
    let mut written = write_paretos(plan, &dir)?;
    let mut all = Vec::new();
    for table in [TableId::Three, TableId::Four, TableId::Beyond] {
        if table == TableId::Beyond && !plan.raw_path(table).exists() {
            continue;
        }
        all.extend(super::report::read_raw(&plan.raw_path(table))?);
    }
    written.extend(write_curves(&dir, &all)?);
    let mut kept: Vec<String> = Vec::new();
    write_measures(plan, cache, &all, &dir, &mut written, &mut kept)?;
    let mut lines: Vec<String> = written
        .iter()
        .map(|p| format!("wrote {}", p.display()))
        .collect();
    lines.extend(kept);
    Ok(lines)
}

/// `fig2_pareto.svg` and `fig5_pareto.svg` from the raw results of Tables 3 and 4.
fn write_paretos(plan: &super::Plan, dir: &Path) -> Result<Vec<std::path::PathBuf>> {
    use super::tables::TableId;
    let mut written = Vec::new();
    for (table, fig) in [(TableId::Three, 2u8), (TableId::Four, 5)] {
        let records = super::report::read_raw(&plan.raw_path(table))?;
        let order: Vec<&str> = table.rows().iter().map(|r| r.label).collect();
        let points = pareto_points(&records, &order);
        if points.is_empty() {
            continue;
        }
        let path = dir.join(format!("fig{fig}_pareto.svg"));
        pareto_svg(
            &path,
            &format!(
                "Figure {fig}: accuracy vs reward-based cost ({}, profile {})",
                table.title(),
                plan.spec.profile.name
            ),
            &points,
        )?;
        written.push(path);
    }
    Ok(written)
}

/// `measure_<learner>.svg` for every learner with a latent policy family (see [`write_all`]).
fn write_measures(
    plan: &super::Plan,
    cache: &super::RepCache,
    records: &[Record],
    dir: &Path,
    written: &mut Vec<std::path::PathBuf>,
    kept: &mut Vec<String>,
) -> Result<()> {
    use crate::contract::Caps;
    let env = &plan.env;
    // The middle goal of the whole goal suite, from cell (2, 2) where it is free.
    let goal = crate::tasks::goal_suite(env);
    let task = &goal.tasks[goal.tasks.len() / 2];
    let s0 = if env.rows() > 2 && env.cols() > 2 && env.is_free(env.state(2, 2)) {
        env.state(2, 2)
    } else {
        env.free_states()[0]
    };
    let (r0, c0) = env.coords(s0);
    for entry in crate::registry::LEARNERS
        .iter()
        .filter(|e| e.caps.covers(Caps::LATENT))
    {
        let path = dir.join(format!("measure_{}.svg", entry.name));
        let in_run = plan.rows().any(|(_, r)| {
            plan.selected(r.row.label) && r.entries.is_some_and(|(l, _)| l.name == entry.name)
        });
        let trained = match cache.cached(plan, entry, 0) {
            Some(t) => t,
            None if !in_run => {
                kept.push(format!(
                    "skipped {} ({} has no row in this run; a run with its rows draws it)",
                    path.display(),
                    entry.name
                ));
                continue;
            }
            None if records.iter().any(|r| {
                r.learner == entry.name && r.seed == 0 && matches!(r.status, Status::Failed(_))
            }) =>
            {
                kept.push(format!(
                    "skipped {} (training {} seed 0 failed in this run; its records say why)",
                    path.display(),
                    entry.name
                ));
                continue;
            }
            None if path.is_file() => {
                kept.push(format!(
                    "kept {} (this run did not train {} seed 0; delete the file to redraw it)",
                    path.display(),
                    entry.name
                ));
                continue;
            }
            None => {
                use std::io::Write;
                let _ = writeln!(
                    std::io::stderr(),
                    "training {} seed 0 to draw {} ...",
                    entry.name,
                    path.display()
                );
                cache.get_or_train(plan, entry, 0)?
            }
        };
        let Some(family) = trained.rep.latent() else {
            continue;
        };
        let mut rng = crate::rng::rng(0, &format!("figures/{}", entry.name));
        let zs: Vec<Vec<f64>> = (0..3).map(|_| family.sample_latent(&mut rng)).collect();
        let title = format!(
            "{}: M(s0=({r0},{c0}), a0=right, .) for sampled z, learned vs exact",
            entry.name
        );
        measure_svg(
            &path,
            &title,
            env,
            family,
            &zs,
            task,
            s0,
            4,
            plan.spec.gamma,
        )?;
        written.push(path);
    }
    Ok(())
}

/// `urlab figures` draws from results on disk: Tables 3 and 4's raw CSVs must exist in the
/// output directory and every record must carry the plan's provenance (same profile, gamma,
/// map, suites and seeds as the arguments).
pub fn check_results(plan: &super::Plan) -> Result<()> {
    use super::tables::TableId;
    for table in [TableId::Three, TableId::Four] {
        let path = plan.raw_path(table);
        let records = super::report::read_raw(&path)?;
        if records.is_empty() {
            return Err(Error::Input(format!(
                "{}: no results to draw (run `urlab reproduce --out {}` first)",
                path.display(),
                plan.spec.out_dir.display()
            )));
        }
        let origin = path.display().to_string();
        for (i, r) in records.iter().enumerate() {
            plan.provenance.check(
                &r.provenance(),
                &format!("{origin}, record {} (line {})", i + 1, i + 2),
                "pass the arguments of the run that wrote them (--profile, --gamma, --seeds, ...)",
            )?;
        }
    }
    Ok(())
}
