//! Small fixed-size algebra, side by side: the crate's code and nalgebra's static types on the
//! same inputs, checked bit for bit and timed (median of repeated runs).
//!
//! * The RNI generator's frozen 2-32-32-1 network ([`urlab::tasks`]): loops over `Vec`s (the
//!   generator before nalgebra) against `SMatrix` products, for the value of every cell of the
//!   four-room map, over the 50 committed tasks' seeds.
//! * The corner-weight systems of `morl::ccs` (`(m+1) x (m+1)`, `m = 2, 3`): faer's
//!   full-pivoting LU on a `Mat` (the crate's) against nalgebra's on an `SMatrix`, for every
//!   system OLS solves on the built-in problems and on a 3-objective four-room problem.
//!
//! `cargo run --release --example small_algebra` prints one line per comparison: median
//! seconds of each side, their ratio and whether the outputs are bit-identical.

use faer::Mat;
use faer::prelude::Solve;
use nalgebra::{SMatrix, SVector, Vector2};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};
use std::time::Instant;
use urlab::env::GridWorld;
use urlab::morl::MoProblem;

const H: usize = 32;

/// The network's weights, drawn in the generator's order.
struct Weights {
    w1: Vec<f64>,
    b1: Vec<f64>,
    w2: Vec<f64>,
    b2: Vec<f64>,
    w3: Vec<f64>,
}

fn draw(seed: u64) -> Weights {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut uniform =
        |n: usize, w: f64| -> Vec<f64> { (0..n).map(|_| rng.random_range(-w..w)).collect() };
    let w1 = uniform(2 * H, 2.5);
    let b1 = uniform(H, 1.0);
    let w2 = uniform(H * H, (3.0 / H as f64).sqrt());
    let b2 = uniform(H, 0.1);
    let w3 = uniform(H, (3.0 / H as f64).sqrt());
    Weights { w1, b1, w2, b2, w3 }
}

fn inputs(env: &GridWorld) -> Vec<[f64; 2]> {
    let norm = |x: usize, n: usize| 2.0 * x as f64 / (n - 1) as f64 - 1.0;
    (0..env.n_states())
        .map(|s| {
            let (r, c) = env.coords(s);
            [norm(r, env.rows()), norm(c, env.cols())]
        })
        .collect()
}

/// The loops over `Vec`s.
fn values_loops(w: &Weights, xs: &[[f64; 2]]) -> Vec<f64> {
    xs.iter()
        .map(|x| {
            let h1: Vec<f64> = (0..H)
                .map(|j| (w.w1[j] * x[0] + w.w1[H + j] * x[1] + w.b1[j]).tanh())
                .collect();
            let h2: Vec<f64> = (0..H)
                .map(|k| ((0..H).map(|j| h1[j] * w.w2[j * H + k]).sum::<f64>() + w.b2[k]).tanh())
                .collect();
            (0..H).map(|k| h2[k] * w.w3[k]).sum()
        })
        .collect()
}

/// nalgebra's static types.
fn values_static(w: &Weights, xs: &[[f64; 2]]) -> Vec<f64> {
    let w1 = SMatrix::<f64, H, 2>::from_column_slice(&w.w1);
    let b1 = SVector::<f64, H>::from_column_slice(&w.b1);
    let w2 = SMatrix::<f64, H, H>::from_column_slice(&w.w2);
    let b2 = SVector::<f64, H>::from_column_slice(&w.b2);
    let w3 = SMatrix::<f64, 1, H>::from_row_slice(&w.w3);
    xs.iter()
        .map(|x| {
            let h1 = (w1 * Vector2::new(x[0], x[1]) + b1).map(f64::tanh);
            let h2 = (w2 * h1 + b2).map(f64::tanh);
            (w3 * h2)[0]
        })
        .collect()
}

/// Median seconds of `reps` runs of `f`.
fn median_secs(reps: usize, mut f: impl FnMut()) -> f64 {
    let mut t: Vec<f64> = (0..reps)
        .map(|_| {
            let t0 = Instant::now();
            f();
            t0.elapsed().as_secs_f64()
        })
        .collect();
    t.sort_by(f64::total_cmp);
    t[reps / 2]
}

fn report(what: &str, a: f64, b: f64, identical: bool) {
    println!(
        "{what}: crate {a:.3e} s, nalgebra {b:.3e} s (nalgebra / crate = {:.2}), bit-identical: {identical}",
        b / a
    );
}

/// Every `(m+1) x (m+1)` system `corner_weights` solves for `values` (the crate's layout).
fn systems(values: &[Vec<f64>], m: usize) -> Vec<(Vec<f64>, Vec<f64>)> {
    let n = values.len();
    let rows: Vec<Vec<f64>> = values
        .iter()
        .map(|v| {
            let mut a = v.clone();
            a.push(-1.0);
            a
        })
        .chain((0..m).map(|k| {
            let mut a = vec![0.0; m + 1];
            a[k] = -1.0;
            a
        }))
        .collect();
    let mut out = Vec::new();
    let mut combo: Vec<usize> = (0..m).collect();
    loop {
        let mut a = vec![0.0; (m + 1) * (m + 1)];
        let mut b = vec![0.0; m + 1];
        for i in 0..=m {
            for j in 0..=m {
                a[i * (m + 1) + j] = if i < m {
                    rows[combo[i]][j]
                } else if j < m {
                    1.0
                } else {
                    0.0
                };
            }
            b[i] = if i < m { 0.0 } else { 1.0 };
        }
        out.push((a, b));
        // Next combination of m out of n + m.
        let mut i = m;
        while i > 0 && combo[i - 1] == n + i - 1 {
            i -= 1;
        }
        if i == 0 {
            break;
        }
        combo[i - 1] += 1;
        for k in i..m {
            combo[k] = combo[k - 1] + 1;
        }
    }
    out
}

fn solve_faer(a: &[f64], b: &[f64], k: usize) -> Vec<f64> {
    let sys = Mat::from_fn(k, k, |i, j| a[i * k + j]);
    let rhs = Mat::from_fn(k, 1, |i, _| b[i]);
    let x = sys.full_piv_lu().solve(&rhs);
    (0..k).map(|i| x[(i, 0)]).collect()
}

/// nalgebra's full-pivoting LU of a `K x K` system (`K = 3, 4`).
macro_rules! solve_static {
    ($name:ident, $k:literal) => {
        fn $name(a: &[f64], b: &[f64]) -> Vec<f64> {
            let sys = SMatrix::<f64, $k, $k>::from_row_slice(a);
            let rhs = SVector::<f64, $k>::from_column_slice(b);
            match sys.full_piv_lu().solve(&rhs) {
                Some(x) => x.iter().copied().collect(),
                None => vec![f64::NAN; $k],
            }
        }
    };
}
solve_static!(solve_static3, 3);
solve_static!(solve_static4, 4);

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

fn main() {
    faer::set_global_parallelism(faer::Par::Seq);
    let reps = 31;

    // The RNI network over the committed suite's seeds.
    let env = GridWorld::four_room();
    let xs = inputs(&env);
    let nets: Vec<Weights> = (0..urlab::tasks::RNI_TASKS as u64)
        .map(|i| draw(urlab::tasks::RNI_SEED.wrapping_add(i)))
        .collect();
    let identical = nets
        .iter()
        .all(|w| bits(&values_loops(w, &xs)) == bits(&values_static(w, &xs)));
    let a = median_secs(reps, || {
        for w in &nets {
            std::hint::black_box(values_loops(w, &xs));
        }
    });
    let b = median_secs(reps, || {
        for w in &nets {
            std::hint::black_box(values_static(w, &xs));
        }
    });
    report(
        &format!(
            "RNI network 2-32-32-1, {} tasks x {} cells",
            nets.len(),
            xs.len()
        ),
        a,
        b,
        identical,
    );

    // The corner-weight systems of OLS's final CCS on every problem.
    let mut problems: Vec<MoProblem> = ["dst", "dst-concave", "four-room"]
        .iter()
        .map(|n| MoProblem::builtin(n).unwrap())
        .collect();
    let suite = urlab::tasks::rni_suite(&env, 3, urlab::tasks::RNI_SEED);
    let rewards = (0..env.n_states())
        .map(|s| suite.tasks.iter().map(|t| t.reward[s]).collect())
        .collect();
    let names = suite.tasks.iter().map(|t| t.name.clone()).collect();
    problems.push(MoProblem::new("four-room-3", env.clone(), names, rewards).unwrap());
    for p in &problems {
        let m = p.m();
        let ccs: Vec<Vec<f64>> = urlab::morl::ccs::exact_ccs(p, 0.99)
            .unwrap()
            .into_iter()
            .map(|c| c.value)
            .collect();
        let sys = systems(&ccs, m);
        let k = m + 1;
        let static_solve = |a: &[f64], b: &[f64]| match k {
            3 => solve_static3(a, b),
            4 => solve_static4(a, b),
            _ => unreachable!("m is 2 or 3"),
        };
        // The crate keeps a solution only when it is finite and solves the system (a singular
        // system's output is discarded): compare what each side would keep.
        let kept = |a: &[f64], b: &[f64], x: Vec<f64>| -> Option<Vec<u64>> {
            let residual = (0..k)
                .map(|i| ((0..k).map(|j| a[i * k + j] * x[j]).sum::<f64>() - b[i]).abs())
                .fold(0.0, f64::max);
            (x.iter().all(|v| v.is_finite()) && residual <= 1e-9 * (1.0 + x[m].abs()))
                .then(|| bits(&x))
        };
        let pairs: Vec<(Option<Vec<u64>>, Option<Vec<u64>>)> = sys
            .iter()
            .map(|(a, b)| {
                (
                    kept(a, b, solve_faer(a, b, k)),
                    kept(a, b, static_solve(a, b)),
                )
            })
            .collect();
        let identical = pairs.iter().all(|(x, y)| x == y);
        let kept_by = |side: usize| {
            pairs
                .iter()
                .filter(|p| {
                    if side == 0 {
                        p.0.is_some()
                    } else {
                        p.1.is_some()
                    }
                })
                .count()
        };
        let value = |v: &Vec<u64>| -> Vec<f64> { v.iter().map(|b| f64::from_bits(*b)).collect() };
        let both: Vec<(Vec<f64>, Vec<f64>)> = pairs
            .iter()
            .filter_map(|(x, y)| Some((value(x.as_ref()?), value(y.as_ref()?))))
            .collect();
        // Equal as numbers (+0 = -0), and the largest difference relative to 1 + |x|.
        let differ = both.iter().filter(|(x, y)| x != y).count();
        let max_ulps = both
            .iter()
            .flat_map(|(x, y)| {
                x.iter()
                    .zip(y)
                    .map(|(a, b)| (a - b).abs() / (1.0 + a.abs()))
            })
            .fold(0.0, f64::max);
        println!(
            "  {}: kept {} / {} (crate / nalgebra), {} differ as numbers, largest relative difference {:.1e}",
            p.name,
            kept_by(0),
            kept_by(1),
            differ,
            max_ulps
        );
        let a = median_secs(reps, || {
            for (a, b) in &sys {
                std::hint::black_box(solve_faer(a, b, k));
            }
        });
        let b = median_secs(reps, || {
            for (a, b) in &sys {
                std::hint::black_box(static_solve(a, b));
            }
        });
        report(
            &format!(
                "corner systems {}x{} of {} ({} systems)",
                k,
                k,
                p.name,
                sys.len()
            ),
            a,
            b,
            identical,
        );
    }
}
