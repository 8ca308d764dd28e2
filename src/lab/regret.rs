//! Regret against concentrability over a settings sweep.
//!
//! For every finished cell, seed, suite and task: the concentrability of two optimal policies
//! against the seed's dataset (exact, [`crate::coverage`]) and every row's regret
//! `1 - normalised return` on that task (the cell's `per_task.csv`):
//!
//! * `C*`: `pi*` uniform over the task's optimal set (the `coverage.csv` measure);
//! * `C_seen`: `pi*` uniform over the optimal actions the dataset has seen, where a state has
//!   one ([`crate::coverage::seen_optimal_policy`]); finite whenever that optimal policy's own
//!   occupancy stays on seen pairs.
//!
//! The datasets are rebuilt from the cell's definition (they are deterministic per seed), so
//! the scatter needs nothing beyond what a cell run writes. Per (cell, row, suite) the
//! aggregate line gives the number of tasks with `C_seen` finite, the median of `C_seen` over
//! them and the mean regret over them and over every task; the figure places one point per
//! (cell, row, suite) with a finite median, `log10 C_seen` against mean regret on those tasks.

use super::Plan;
use super::sweep::{Grid, read_cell};
use crate::coverage;
use crate::error::Result;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One aggregate of (cell, row, suite).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RegretLine {
    pub cell: String,
    pub row: String,
    pub suite: String,
    /// (seed, task) pairs scored.
    pub tasks: usize,
    /// Of them, how many have `C*` finite.
    pub finite_optimal_set: usize,
    /// Of them, how many have `C_seen` finite.
    pub finite_seen: usize,
    /// Median of `C_seen` over the pairs where it is finite (NaN when none is).
    pub concentrability_seen_median: f64,
    /// Mean regret over the pairs with `C_seen` finite (NaN when none is).
    pub regret_finite: f64,
    /// Mean regret over every pair.
    pub regret_all: f64,
}

/// Concentrabilities `(C*, C_seen)` per (seed, suite name, task index) of one cell's plan.
type CellConcentrability = BTreeMap<(usize, String, usize), (f64, f64)>;

fn cell_concentrability(plan: &Plan) -> Result<CellConcentrability> {
    let gamma = plan.spec.gamma;
    let mut out = BTreeMap::new();
    for (seed, data) in plan.datasets.iter().enumerate() {
        for planned in &plan.suites {
            let suite = &planned.suite;
            for (k, (task, truth)) in suite.tasks.iter().zip(&planned.truths).enumerate() {
                let all = coverage::concentrability(
                    &plan.env,
                    data,
                    &coverage::optimal_set_policy(&plan.env, &task.reward, gamma)?,
                    gamma,
                )?;
                let seen = coverage::concentrability(
                    &plan.env,
                    data,
                    &coverage::seen_optimal_policy(&plan.env, data, &truth.optimal),
                    gamma,
                )?;
                out.insert((seed, suite.name.clone(), k), (all, seen));
            }
        }
    }
    Ok(out)
}

/// The aggregate lines of every finished cell of `grid` in `out`, in grid order then row and
/// suite order.
pub fn lines(grid: &Grid, out: &Path, gamma: f64) -> Result<Vec<RegretLine>> {
    let mut lines = Vec::new();
    for cell in &grid.cells {
        let Some(scores) = read_cell(out, cell)? else {
            continue;
        };
        let plan = Plan::build(grid.spec(cell, out, gamma, false)?)?;
        let conc = cell_concentrability(&plan)?;
        let mut groups: BTreeMap<(String, String), Vec<(f64, f64, f64)>> = BTreeMap::new();
        for s in &scores {
            if let Some(&(all, seen)) = conc.get(&(s.seed, s.suite.clone(), s.task)) {
                groups
                    .entry((s.row.clone(), s.suite.clone()))
                    .or_default()
                    .push((all, seen, 1.0 - s.normalised_return));
            }
        }
        for ((row, suite), v) in groups {
            let finite: Vec<&(f64, f64, f64)> = v.iter().filter(|p| p.1.is_finite()).collect();
            let mean = |xs: &[f64]| {
                if xs.is_empty() {
                    f64::NAN
                } else {
                    xs.iter().sum::<f64>() / xs.len() as f64
                }
            };
            let seen_c: Vec<f64> = finite.iter().map(|p| p.1).collect();
            let finite_regret: Vec<f64> = finite.iter().map(|p| p.2).collect();
            let all_regret: Vec<f64> = v.iter().map(|p| p.2).collect();
            lines.push(RegretLine {
                cell: cell.name.clone(),
                row,
                suite,
                tasks: v.len(),
                finite_optimal_set: v.iter().filter(|p| p.0.is_finite()).count(),
                finite_seen: finite.len(),
                concentrability_seen_median: coverage::median(&seen_c),
                regret_finite: mean(&finite_regret),
                regret_all: mean(&all_regret),
            });
        }
    }
    Ok(lines)
}

/// Writes `<out>/regret_concentrability.csv` and `<out>/figures/settings_regret_concentrability.svg`
/// for a grid that varies the dataset's coverage (an axis `coverage`); nothing otherwise.
pub fn write(grid: &Grid, out: &Path, gamma: f64) -> Result<Vec<PathBuf>> {
    if !super::sweep::axes(grid).iter().any(|a| a == "coverage") {
        return Ok(Vec::new());
    }
    let lines = lines(grid, out, gamma)?;
    let csv = out.join("regret_concentrability.csv");
    crate::io::write_csv(&csv, &lines)?;
    let svg = out
        .join("figures")
        .join("settings_regret_concentrability.svg");
    scatter_svg(&svg, &lines)?;
    Ok(vec![csv, svg])
}

/// One panel per suite: a point per (cell, row) with a finite median `C_seen`, coloured by row.
fn scatter_svg(path: &Path, lines: &[RegretLine]) -> Result<()> {
    use super::figures::{plot_err, register_font};
    use plotters::prelude::*;
    register_font();
    let mut rows: Vec<&str> = lines.iter().map(|l| l.row.as_str()).collect();
    rows.sort_unstable();
    rows.dedup();
    let mut suites: Vec<&str> = lines.iter().map(|l| l.suite.as_str()).collect();
    suites.sort_unstable();
    suites.dedup();
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (480 * suites.len().max(1) as u32, 440))
            .into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let (top, body) = root.split_vertically(34);
        top.draw(&Text::new(
            "regret (1 - normalised return) against concentrability of the in-data optimal policy"
                .to_string(),
            (10, 8),
            ("sans-serif", 14).into_font(),
        ))
        .map_err(plot_err)?;
        let areas = body.split_evenly((1, suites.len().max(1)));
        for (suite, area) in suites.iter().zip(&areas) {
            draw_panel(area, suite, &panel_points(lines, suite), &rows)?;
        }
        root.present().map_err(plot_err)?;
    }
    crate::io::write_atomic(path, svg.as_bytes())
}

/// `(line, log10 median C_seen, regret)` of the lines of one suite with both finite.
fn panel_points<'a>(lines: &'a [RegretLine], suite: &str) -> Vec<(&'a RegretLine, f64, f64)> {
    lines
        .iter()
        .filter(|l| l.suite == suite && l.concentrability_seen_median.is_finite())
        .filter(|l| l.concentrability_seen_median > 0.0 && l.regret_finite.is_finite())
        .map(|l| (l, l.concentrability_seen_median.log10(), l.regret_finite))
        .collect()
}

/// One suite's scatter: a series per row, legend in the upper left.
fn draw_panel(
    area: &plotters::drawing::DrawingArea<
        plotters::prelude::SVGBackend<'_>,
        plotters::coord::Shift,
    >,
    suite: &str,
    p: &[(&RegretLine, f64, f64)],
    rows: &[&str],
) -> Result<()> {
    use super::figures::plot_err;
    use plotters::prelude::*;
    let (x0, x1) = p
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), q| {
            (a.min(q.1), b.max(q.1))
        });
    let (x0, x1) = if x0.is_finite() {
        (x0 - 0.1, x1 + 0.1)
    } else {
        (0.0, 1.0)
    };
    let y1 = p.iter().map(|q| q.2).fold(0.1, f64::max) * 1.05;
    let y0 = p.iter().map(|q| q.2).fold(0.0, f64::min);
    let mut chart = ChartBuilder::on(area)
        .caption(format!("{suite} tasks"), ("sans-serif", 13))
        .margin(12)
        .x_label_area_size(35)
        .y_label_area_size(45)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(plot_err)?;
    chart
        .configure_mesh()
        .x_desc("log10 median C_seen (tasks with C_seen finite)")
        .y_desc("mean regret on those tasks")
        .label_style(("sans-serif", 11))
        .draw()
        .map_err(plot_err)?;
    for (k, row) in rows.iter().enumerate() {
        let colour = Palette99::pick(k).to_rgba();
        let mine: Vec<(f64, f64)> = p
            .iter()
            .filter(|q| q.0.row == *row)
            .map(|q| (q.1, q.2))
            .collect();
        if mine.is_empty() {
            continue;
        }
        chart
            .draw_series(mine.iter().map(|&q| Circle::new(q, 4, colour.filled())))
            .map_err(plot_err)?
            .label(row.to_string())
            .legend(move |(x, y)| Circle::new((x + 8, y), 4, colour.filled()));
    }
    chart
        .configure_series_labels()
        .background_style(WHITE.mix(0.8))
        .border_style(BLACK)
        .label_font(("sans-serif", 10))
        .position(SeriesLabelPosition::UpperLeft)
        .draw()
        .map_err(plot_err)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use crate::coverage::{concentrability, optimal_set_policy, seen_optimal_policy};
    use crate::data::Dataset;
    use crate::env::{GridWorld, N_ACTIONS};
    use crate::exact;

    /// Dropping one optimal action where another is seen makes `C*` infinite and leaves
    /// `C_seen` finite; dropping every optimal action of a visited state makes both infinite.
    #[test]
    fn seen_optimal_concentrability_is_finite_exactly_when_the_data_has_an_optimal_action() {
        let env = GridWorld::four_room();
        let gamma = 0.9;
        let free = env.free_states().to_vec();
        // A goal in the far corner: many states have two optimal moves (down and right).
        let goal = *free.last().unwrap();
        let mut r = vec![0.0; env.n_states()];
        r[goal] = 1.0;
        let (_, optimal) = exact::optimal_q_and_actions(&env, &r, gamma).unwrap();
        let two = *free
            .iter()
            .find(|&&s| optimal[s].iter().filter(|&&b| b).count() >= 2)
            .expect("a state with two optimal actions");
        let first = (0..N_ACTIONS).find(|&a| optimal[two][a]).unwrap();
        let full = Dataset::full_coverage(&env);
        let keep = |drop: &dyn Fn(usize, usize) -> bool| {
            let kept = full
                .transitions
                .iter()
                .filter(|t| !drop(t.s, t.a))
                .cloned()
                .collect();
            Dataset::from_transitions(env.n_states(), kept)
        };
        let drop_one = keep(&|s, a| s == two && a == first);
        let c_all = concentrability(
            &env,
            &drop_one,
            &optimal_set_policy(&env, &r, gamma).unwrap(),
            gamma,
        )
        .unwrap();
        let c_seen = concentrability(
            &env,
            &drop_one,
            &seen_optimal_policy(&env, &drop_one, &optimal),
            gamma,
        )
        .unwrap();
        assert!(c_all.is_infinite(), "C* = {c_all}");
        assert!(c_seen.is_finite(), "C_seen = {c_seen}");
        let drop_all = keep(&|s, a| s == two && optimal[two][a]);
        let c_seen = concentrability(
            &env,
            &drop_all,
            &seen_optimal_policy(&env, &drop_all, &optimal),
            gamma,
        )
        .unwrap();
        assert!(c_seen.is_infinite(), "C_seen = {c_seen}");
    }
}
