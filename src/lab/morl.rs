//! `urlab morl` and `urlab ccs`: multi-objective runs and exact coverage sets, written under
//! `results/`.
//!
//! Per problem: the exact CCS by OLS ([`crate::morl::ccs::exact_ccs`]), then every method of
//! [`crate::morl::gpi_ls`] over seeds (in parallel; deterministic per seed), scored against
//! it. Files (all written atomically):
//!
//! * `morl_runs.csv`: `env,method,seed,steps,eu,mul,hv,set_size`, one row per evaluation;
//! * `morl.csv`: `env,method,steps,seeds,eu_mean,eu_se,mul_mean,mul_se,hv_mean,hv_se,eu_ccs,hv_ccs`
//!   (mean and standard error over seeds);
//! * `morl.md`: per env and method, the final EU and MUL and the environment steps at which the
//!   mean EU first comes within 1% of the CCS's EU (`|EU_ccs - EU| <= 0.01 |EU_ccs|`);
//! * `figures/morl_eu_<env>.svg` (EU against steps, mean and standard-error band, the CCS's EU
//!   dashed; the axis starts at `EU_ccs - |EU_ccs| / 2 - 1`, so the first, far lower points
//!   of a run are cut off) and `figures/ccs_<env>.svg` (the exact CCS and each method's final set, seed 0, in
//!   value space; two objectives only).

use super::figures::{plot_err, register_font};
use super::report::mean_se;
use crate::error::{Error, Result};
use crate::io::{CsvWriter, write_atomic};
use crate::morl::ccs::{CcsPoint, exact_ccs, pareto_front_undiscounted, supported};
use crate::morl::gpi_ls::{self, Method, MorlParams, Run, Scoring};
use crate::morl::{MoProblem, metrics};
use crate::params::ParamGuard;
use plotters::prelude::*;
use rayon::prelude::*;
use std::path::Path;

/// The CSV of `urlab ccs`: `point,v_<objective>...,w_<objective>...`, a weight where the
/// vector is optimal (empty for a Pareto-front point outside the CCS at `gamma = 1`).
pub fn ccs_csv(problem: &MoProblem, gamma: f64) -> Result<String> {
    let bytes = ccs_writer(problem, gamma)?.into_bytes()?;
    String::from_utf8(bytes).map_err(|e| Error::Failed(format!("csv: {e}")))
}

/// Writes [`ccs_csv`] to `path` atomically (`urlab ccs`).
pub fn write_ccs(path: &Path, problem: &MoProblem, gamma: f64) -> Result<()> {
    crate::io::check_output(path)?;
    let writer = ccs_writer(problem, gamma).map_err(|e| match e {
        // The certificate of Q* fails at discounts too close to 1 for this map: a limit of
        // the input, not a failure of the solver.
        Error::Failed(m) if m.contains("cannot certify") => Error::Input(format!(
            "{}: --gamma {gamma} is too close to 1 for this map ({m}); use a smaller discount",
            problem.name
        )),
        e => e,
    })?;
    writer.write_to(path)
}

fn ccs_writer(problem: &MoProblem, gamma: f64) -> Result<CsvWriter> {
    let mut w = CsvWriter::new();
    let names = &problem.objectives;
    w.record(
        std::iter::once("point".to_string())
            .chain(names.iter().map(|n| format!("v_{n}")))
            .chain(names.iter().map(|n| format!("w_{n}"))),
    )?;
    for (i, (v, weight)) in ccs_rows(problem, gamma)?.iter().enumerate() {
        let weight: Vec<String> = match weight {
            Some(w) => w.iter().map(f64::to_string).collect(),
            None => vec![String::new(); problem.m()],
        };
        w.record(
            std::iter::once(i.to_string())
                .chain(v.iter().map(f64::to_string))
                .chain(weight),
        )?;
    }
    Ok(w)
}

/// The rows of [`ccs_csv`]: each value vector and, for a CCS member, a weight where it is
/// optimal.
#[allow(clippy::type_complexity)]
fn ccs_rows(problem: &MoProblem, gamma: f64) -> Result<Vec<(Vec<f64>, Option<Vec<f64>>)>> {
    let m = problem.m();
    let rows: Vec<(Vec<f64>, Option<Vec<f64>>)> = if gamma == 1.0 {
        // The undiscounted Pareto front; its CCS members get a weight where they are optimal.
        let front = pareto_front_undiscounted(problem)?;
        let on = supported(&front, m);
        let corners = crate::morl::ccs::corner_weights(
            &on.iter().map(|&i| front[i].clone()).collect::<Vec<_>>(),
            m,
        );
        front
            .iter()
            .enumerate()
            .map(|(i, v)| {
                let w = on.contains(&i).then(|| {
                    // The mean of the corners where v is optimal lies inside its region.
                    let at: Vec<&Vec<f64>> = corners
                        .iter()
                        .filter(|w| {
                            let best = metrics::utility(&front, w);
                            crate::morl::dot(v, w) >= best - 1e-9 * (1.0 + best.abs())
                        })
                        .collect();
                    (0..m)
                        .map(|k| at.iter().map(|w| w[k]).sum::<f64>() / at.len() as f64)
                        .collect()
                });
                (v.clone(), w)
            })
            .collect()
    } else {
        exact_ccs(problem, gamma)?
            .into_iter()
            .map(|c| (c.value, Some(c.weight)))
            .collect()
    };
    Ok(rows)
}

/// Result of one problem.
struct EnvResult {
    problem: MoProblem,
    ccs: Vec<CcsPoint>,
    scoring: Scoring,
    /// `runs[method][seed]`.
    runs: Vec<Vec<Run>>,
}

/// Runs every method over `params.seeds` seeds on every problem and writes the files of the
/// module doc into `out_dir`. Returns the paths written.
pub fn run(
    problems: Vec<MoProblem>,
    params: &MorlParams,
    gamma: f64,
    out_dir: &Path,
) -> Result<Vec<std::path::PathBuf>> {
    params.validate().map_err(|e| e.in_section("morl"))?;
    if params.seeds > super::MAX_SEEDS {
        return Err(Error::param(
            "morl",
            "seeds",
            format!("{} is not in 1..={}", params.seeds, super::MAX_SEEDS),
        ));
    }
    let mut results = Vec::new();
    for problem in problems {
        let ccs = exact_ccs(&problem, gamma)?;
        let values: Vec<Vec<f64>> = ccs.iter().map(|c| c.value.clone()).collect();
        let scoring = Scoring {
            weights: metrics::eu_weights(problem.m()),
            reference: if problem.m() == 2 {
                metrics::reference_point(&problem, &values)
            } else {
                [f64::NAN; 2]
            },
            ccs: values,
        };
        let jobs: Vec<(usize, usize)> = (0..Method::ALL.len())
            .flat_map(|mi| (0..params.seeds).map(move |seed| (mi, seed)))
            .collect();
        let flat: Vec<Run> = jobs
            .par_iter()
            .map(|&(mi, seed)| {
                gpi_ls::run(
                    &problem,
                    Method::ALL[mi],
                    params,
                    gamma,
                    seed as u64,
                    &scoring,
                )
            })
            .collect::<Result<_>>()?;
        let mut it = flat.into_iter();
        let runs = (0..Method::ALL.len())
            .map(|_| it.by_ref().take(params.seeds).collect())
            .collect();
        eprintln!("morl: {} done (CCS of {} vectors)", problem.name, ccs.len());
        results.push(EnvResult {
            problem,
            ccs,
            scoring,
            runs,
        });
    }
    write_outputs(&results, params, out_dir)
}

const RAW_HEADER: [&str; 8] = [
    "env", "method", "seed", "steps", "eu", "mul", "hv", "set_size",
];
const SUMMARY_HEADER: [&str; 12] = [
    "env", "method", "steps", "seeds", "eu_mean", "eu_se", "mul_mean", "mul_se", "hv_mean",
    "hv_se", "eu_ccs", "hv_ccs",
];

fn write_outputs(
    results: &[EnvResult],
    params: &MorlParams,
    out_dir: &Path,
) -> Result<Vec<std::path::PathBuf>> {
    let mut raw = CsvWriter::new();
    raw.record(RAW_HEADER)?;
    let mut summary = CsvWriter::new();
    summary.record(SUMMARY_HEADER)?;
    let mut md = format!(
        "# Multi-objective runs (`urlab morl`)\n\n{} seeds, {} environment steps, {} per weight, \
         Dyna {} updates per step (gpi-pd); EU and MUL over {} fixed simplex weights. \
         Steps to 1%: the first evaluation where the mean EU over seeds is within 1% of the \
         exact CCS's EU (`-` if never).\n\n\
         | env | CCS size | EU(CCS) | method | final EU | final MUL | steps to 1% |\n|---|---|---|---|---|---|---|\n",
        params.seeds,
        params.steps,
        params.steps_per_weight,
        params.dyna_steps,
        metrics::EU_WEIGHTS
    );
    let mut written = Vec::new();
    for r in results {
        let name = &r.problem.name;
        let eu_ccs = metrics::expected_utility(&r.scoring.ccs, &r.scoring.weights);
        let hv_ccs = if r.problem.m() == 2 {
            metrics::hypervolume_2d(&r.scoring.ccs, r.scoring.reference)
        } else {
            f64::NAN
        };
        let mut curves: Vec<(String, Vec<(f64, f64, f64)>)> = Vec::new();
        for (mi, method) in Method::ALL.iter().enumerate() {
            let lines = MethodLines {
                env: name,
                method: *method,
                eu_ccs,
                hv_ccs,
            };
            let curve = lines.write_csv(&r.runs[mi], &mut raw, &mut summary)?;
            md.push_str(&lines.markdown(&r.runs[mi], &curve, r.ccs.len()));
            curves.push((method.name().to_string(), curve));
        }
        let path = out_dir
            .join("figures")
            .join(format!("morl_eu_{}.svg", name.replace('-', "_")));
        eu_svg(
            &path,
            &format!("{name}: expected utility vs environment steps"),
            &curves,
            eu_ccs,
        )?;
        written.push(path);
        if r.problem.m() == 2 {
            let fronts: Vec<(String, Vec<Vec<f64>>)> = Method::ALL
                .iter()
                .enumerate()
                .map(|(mi, m)| (m.name().to_string(), r.runs[mi][0].final_values.clone()))
                .collect();
            let path = out_dir
                .join("figures")
                .join(format!("ccs_{}.svg", name.replace('-', "_")));
            ccs_svg(&path, &r.problem, &r.scoring.ccs, &fronts)?;
            written.push(path);
        }
    }
    for (file, bytes) in [
        ("morl_runs.csv", raw.into_bytes()?),
        ("morl.csv", summary.into_bytes()?),
        ("morl.md", md.into_bytes()),
    ] {
        let path = out_dir.join(file);
        write_atomic(&path, &bytes)?;
        written.push(path);
    }
    Ok(written)
}

/// One method's outputs on one environment.
struct MethodLines<'a> {
    env: &'a str,
    method: Method,
    eu_ccs: f64,
    hv_ccs: f64,
}

impl MethodLines<'_> {
    /// Every evaluation of every seed into `raw`, the mean over seeds of each evaluation into
    /// `summary`; returns the mean EU curve `(steps, eu, se)`.
    fn write_csv(
        &self,
        runs: &[Run],
        raw: &mut CsvWriter,
        summary: &mut CsvWriter,
    ) -> Result<Vec<(f64, f64, f64)>> {
        let (name, method) = (self.env, self.method);
        for (seed, run) in runs.iter().enumerate() {
            for p in &run.curve {
                raw.record([
                    name.to_string(),
                    method.name().to_string(),
                    seed.to_string(),
                    p.steps.to_string(),
                    p.eu.to_string(),
                    p.mul.to_string(),
                    p.hv.to_string(),
                    p.set_size.to_string(),
                ])?;
            }
        }
        let n_points = runs.iter().map(|r| r.curve.len()).min().unwrap_or(0);
        let mut curve = Vec::new();
        for k in 0..n_points {
            let col = |f: fn(&gpi_ls::EvalPoint) -> f64| -> Vec<f64> {
                runs.iter().map(|r| f(&r.curve[k])).collect()
            };
            let (eu, eu_se) = mean_se(&col(|p| p.eu));
            let (mul, mul_se) = mean_se(&col(|p| p.mul));
            let (hv, hv_se) = mean_se(&col(|p| p.hv));
            let steps = runs[0].curve[k].steps;
            summary.record(
                [name, method.name()]
                    .map(str::to_string)
                    .into_iter()
                    .chain([steps, runs.len()].map(|k| k.to_string()))
                    .chain(
                        [eu, eu_se, mul, mul_se, hv, hv_se, self.eu_ccs, self.hv_ccs]
                            .map(|x| x.to_string()),
                    ),
            )?;
            curve.push((steps as f64, eu, eu_se));
        }
        Ok(curve)
    }

    /// The Markdown line: final EU and MUL over seeds and the steps to 1% of the CCS's EU.
    fn markdown(&self, runs: &[Run], curve: &[(f64, f64, f64)], ccs_size: usize) -> String {
        let eu_ccs = self.eu_ccs;
        let last = runs
            .iter()
            .filter_map(|r| r.curve.last())
            .collect::<Vec<_>>();
        let (final_eu, final_eu_se) = mean_se(&last.iter().map(|p| p.eu).collect::<Vec<_>>());
        let (final_mul, final_mul_se) = mean_se(&last.iter().map(|p| p.mul).collect::<Vec<_>>());
        let to_1pct = curve
            .iter()
            .find(|(_, eu, _)| (eu_ccs - eu).abs() <= 0.01 * eu_ccs.abs())
            .map(|(s, _, _)| format!("{s}"))
            .unwrap_or_else(|| "-".into());
        format!(
            "| {} | {ccs_size} | {eu_ccs:.3} | {} | {final_eu:.3} ± {final_eu_se:.3} | {final_mul:.3} ± {final_mul_se:.3} | {to_1pct} |\n",
            self.env,
            self.method.name()
        )
    }
}

const COLOURS: [RGBColor; 4] = [RED, BLUE, RGBColor(0, 150, 0), RGBColor(150, 100, 0)];

/// Writes an SVG through a temporary file, renamed into place.
fn svg_atomic(path: &Path, draw: impl FnOnce(&Path) -> Result<()>) -> Result<()> {
    register_font();
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let tmp = path.with_extension("svg.tmp");
    draw(&tmp)?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

/// `(x_max, y_lo, y_hi)` of the EU figure. Early sets (looping optimistic policies) score far
/// below; the axis starts at `EU_ccs - |EU_ccs| / 2 - 1` so that the approach to the CCS stays
/// readable.
fn eu_axes(curves: &[(String, Vec<(f64, f64, f64)>)], eu_ccs: f64) -> (f64, f64, f64) {
    let pts = curves.iter().flat_map(|c| c.1.iter());
    let x_max = pts.clone().map(|p| p.0).fold(1.0, f64::max);
    let lo = pts
        .clone()
        .map(|p| p.1 - p.2)
        .fold(eu_ccs, f64::min)
        .max(eu_ccs - 0.5 * eu_ccs.abs() - 1.0);
    let hi = pts.map(|p| p.1 + p.2).fold(eu_ccs, f64::max);
    (x_max, lo, hi)
}

fn eu_svg(
    path: &Path,
    title: &str,
    curves: &[(String, Vec<(f64, f64, f64)>)],
    eu_ccs: f64,
) -> Result<()> {
    svg_atomic(path, |tmp| {
        let root = SVGBackend::new(tmp, (820, 560)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let (x_max, lo, hi) = eu_axes(curves, eu_ccs);
        let pad = 0.05 * (hi - lo).max(1e-6);
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(20)
            .x_label_area_size(45)
            .y_label_area_size(65)
            .build_cartesian_2d(0.0..x_max, (lo - pad)..(hi + pad))
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc("environment steps")
            .y_desc("expected utility (mean ± s.e. over seeds)")
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(plot_err)?;
        chart
            .draw_series(DashedLineSeries::new(
                vec![(0.0, eu_ccs), (x_max, eu_ccs)],
                6,
                4,
                BLACK.stroke_width(1),
            ))
            .map_err(plot_err)?
            .label("exact CCS")
            .legend(|(x, y)| PathElement::new(vec![(x, y), (x + 20, y)], BLACK));
        for (i, (name, c)) in curves.iter().enumerate() {
            let colour = COLOURS[i % COLOURS.len()];
            let y_min = lo - pad;
            let clip = |y: f64| y.max(y_min);
            let band: Vec<(f64, f64)> = c
                .iter()
                .map(|p| (p.0, clip(p.1 + p.2)))
                .chain(c.iter().rev().map(|p| (p.0, clip(p.1 - p.2))))
                .collect();
            chart
                .draw_series(std::iter::once(Polygon::new(
                    band,
                    colour.mix(0.15).filled(),
                )))
                .map_err(plot_err)?;
            chart
                .draw_series(LineSeries::new(
                    c.iter().map(|p| (p.0, clip(p.1))),
                    colour.stroke_width(2),
                ))
                .map_err(plot_err)?
                .label(name.clone())
                .legend(move |(x, y)| {
                    PathElement::new(vec![(x, y), (x + 20, y)], colour.stroke_width(2))
                });
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerRight)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(plot_err)?;
        root.present().map_err(plot_err)
    })
}

fn ccs_svg(
    path: &Path,
    problem: &MoProblem,
    ccs: &[Vec<f64>],
    fronts: &[(String, Vec<Vec<f64>>)],
) -> Result<()> {
    svg_atomic(path, |tmp| {
        let root = SVGBackend::new(tmp, (820, 560)).into_drawing_area();
        root.fill(&WHITE).map_err(plot_err)?;
        let all = ccs.iter().chain(fronts.iter().flat_map(|f| f.1.iter()));
        let range = |k: usize| {
            let lo = all.clone().map(|v| v[k]).fold(f64::INFINITY, f64::min);
            let hi = all.clone().map(|v| v[k]).fold(f64::NEG_INFINITY, f64::max);
            let pad = 0.05 * (hi - lo).max(1e-6);
            (lo - pad)..(hi + pad)
        };
        let mut chart = ChartBuilder::on(&root)
            .caption(
                format!(
                    "{}: exact CCS and final sets (seed 0) in value space",
                    problem.name
                ),
                ("sans-serif", 20),
            )
            .margin(20)
            .x_label_area_size(45)
            .y_label_area_size(65)
            .build_cartesian_2d(range(0), range(1))
            .map_err(plot_err)?;
        chart
            .configure_mesh()
            .x_desc(format!("v_{}", problem.objectives[0]))
            .y_desc(format!("v_{}", problem.objectives[1]))
            .label_style(("sans-serif", 13))
            .draw()
            .map_err(plot_err)?;
        let mut hull = ccs.to_vec();
        hull.sort_by(|a, b| a[0].total_cmp(&b[0]));
        chart
            .draw_series(LineSeries::new(
                hull.iter().map(|v| (v[0], v[1])),
                BLACK.stroke_width(1),
            ))
            .map_err(plot_err)?;
        chart
            .draw_series(
                hull.iter()
                    .map(|v| Circle::new((v[0], v[1]), 7, BLACK.stroke_width(2))),
            )
            .map_err(plot_err)?
            .label("exact CCS")
            .legend(|(x, y)| Circle::new((x + 10, y), 5, BLACK.stroke_width(2)));
        for (i, (name, vs)) in fronts.iter().enumerate() {
            let colour = COLOURS[i % COLOURS.len()];
            chart
                .draw_series(
                    vs.iter()
                        .map(|v| Circle::new((v[0], v[1]), 3, colour.filled())),
                )
                .map_err(plot_err)?
                .label(name.clone())
                .legend(move |(x, y)| Circle::new((x + 10, y), 3, colour.filled()));
        }
        chart
            .configure_series_labels()
            .position(SeriesLabelPosition::LowerLeft)
            .background_style(WHITE.mix(0.8))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(plot_err)?;
        root.present().map_err(plot_err)
    })
}
