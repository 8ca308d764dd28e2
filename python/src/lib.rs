//! The native half of the `urlab` Python package (`urlab._core`): thin wrappers around the
//! urlab crate. Arrays cross as numpy arrays of `float64` (C order on the way out); every
//! urlab error becomes a `ValueError` carrying the message the command line prints, and a
//! panic (a bug) becomes a `RuntimeError` instead of aborting the interpreter. The Python
//! modules (`urlab/*.py`) convert dtypes and document the formulas.

use faer::Mat;
use numpy::ndarray::{ArrayD, IxDyn};
use numpy::{IntoPyArray, PyArrayDyn, PyReadonlyArrayDyn, PyUntypedArrayMethods};
use pyo3::exceptions::{PyRuntimeError, PyValueError};
use pyo3::prelude::*;
use std::panic::{AssertUnwindSafe, catch_unwind};
use std::path::PathBuf;
use urlab::env::{GridWorld, N_ACTIONS};
use urlab::error::{Error, check_gamma};
use urlab::lab::provenance;
use urlab::policy::{self, Policy};
use urlab::score::TaskTruth;
use urlab::tasks::{self, Suite, Task};

/// Runs `f`, mapping a urlab error to `ValueError` and a panic to `RuntimeError`.
fn guarded<T>(f: impl FnOnce() -> urlab::Result<T>) -> PyResult<T> {
    match catch_unwind(AssertUnwindSafe(f)) {
        Ok(Ok(v)) => Ok(v),
        Ok(Err(e)) => Err(PyValueError::new_err(e.to_string())),
        Err(p) => {
            let msg = p
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| p.downcast_ref::<&str>().map(|s| s.to_string()))
                .unwrap_or_else(|| "unknown panic".into());
            Err(PyRuntimeError::new_err(format!(
                "internal error in urlab (a bug, please report it): {msg}"
            )))
        }
    }
}

fn input(msg: String) -> Error {
    Error::Input(msg)
}

fn shape_text(shape: &[usize]) -> String {
    urlab::npy::shape_text(shape)
}

/// The entries of `a` in C order, with its shape.
fn flat(a: &PyReadonlyArrayDyn<'_, f64>) -> (Vec<usize>, Vec<f64>) {
    let shape = a.shape().to_vec();
    let view = a.as_array();
    // `as_slice` of the ndarray view is the memory only in standard (C) order.
    let data = match view.as_slice() {
        Some(s) => s.to_vec(),
        None => view.iter().copied().collect(),
    };
    (shape, data)
}

/// An `S x A` policy from a 2-d array (validated against `env`).
fn policy_of(env: &GridWorld, a: &PyReadonlyArrayDyn<'_, f64>, origin: &str) -> urlab::Result<Policy> {
    let (shape, data) = flat(a);
    if shape.len() != 2 {
        return Err(input(format!(
            "{origin}: policy has shape {}, expected ({}, {N_ACTIONS})",
            shape_text(&shape),
            env.n_states()
        )));
    }
    let pi = Mat::from_fn(shape[0], shape[1], |s, k| data[s * shape[1] + k]);
    policy::validate(env, &pi, origin)?;
    Ok(pi)
}

/// A reward vector from a 1-d array (length and finiteness are checked by the exact core).
fn reward_of(a: &PyReadonlyArrayDyn<'_, f64>) -> urlab::Result<Vec<f64>> {
    let (shape, data) = flat(a);
    if shape.len() != 1 {
        return Err(input(format!(
            "reward has shape {}, expected (S,): one state reward per state",
            shape_text(&shape)
        )));
    }
    Ok(data)
}

fn to_numpy<'py>(py: Python<'py>, shape: Vec<usize>, data: Vec<f64>) -> Bound<'py, PyArrayDyn<f64>> {
    ArrayD::from_shape_vec(IxDyn(&shape), data)
        .expect("shape matches data")
        .into_pyarray(py)
}

fn any_to_numpy<'py, T: numpy::Element>(py: Python<'py>, shape: Vec<usize>, data: Vec<T>) -> Bound<'py, PyArrayDyn<T>> {
    ArrayD::from_shape_vec(IxDyn(&shape), data)
        .expect("shape matches data")
        .into_pyarray(py)
}

/// A faer matrix as a numpy array in Fortran (column-major) order: one contiguous copy per
/// column, no transpose.
fn mat_to_numpy<'py>(py: Python<'py>, m: &Mat<f64>) -> Bound<'py, PyArrayDyn<f64>> {
    use numpy::ndarray::ShapeBuilder;
    let (r, c) = (m.nrows(), m.ncols());
    let mut data = Vec::with_capacity(r * c);
    for j in 0..c {
        data.extend_from_slice(m.col_as_slice(j));
    }
    ArrayD::from_shape_vec(IxDyn(&[r, c]).f(), data)
        .expect("shape matches data")
        .into_pyarray(py)
}

/// A gridworld MDP (see `urlab.Env` in `urlab/__init__.pyi`).
#[pyclass(name = "Env", module = "urlab", frozen)]
#[derive(Clone)]
struct Env {
    inner: GridWorld,
    text: String,
}

fn map_text(env: &GridWorld) -> String {
    let mut t = String::new();
    for r in 0..env.rows() {
        for c in 0..env.cols() {
            let s = env.state(r, c);
            t.push(if !env.is_free(s) {
                '#'
            } else if env.is_terminal(s) {
                'T'
            } else if env.start() == Some(s) {
                'S'
            } else {
                ' '
            });
        }
        t.push('\n');
    }
    t
}

/// A slip given as a preset name or a number, as text.
fn slip_text(slip: Option<&Bound<'_, PyAny>>) -> PyResult<Option<String>> {
    slip.map(|o| o.str().map(|t| t.to_string())).transpose()
}

impl Env {
    fn new(inner: GridWorld, slip: Option<&str>) -> urlab::Result<Self> {
        let inner = match slip {
            None => inner,
            Some(text) => {
                let slip: urlab::env::Slip = text
                    .parse()
                    .map_err(|m: String| Error::param("env", "slip", m))?;
                inner.with_slip(slip)?
            }
        };
        Ok(Env {
            text: map_text(&inner),
            inner,
        })
    }
}

#[pymethods]
impl Env {
    /// The built-in 11x11 four-room map (Touati & Ollivier 2021): 121 states, 68 free cells.
    #[staticmethod]
    #[pyo3(signature = (slip=None))]
    fn four_room(slip: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let slip = slip_text(slip)?;
        guarded(|| Env::new(GridWorld::four_room(), slip.as_deref()))
    }

    /// A map from ASCII text: '#' wall, ' ' or '.' free, 'T' terminal (absorbing), 'S' start.
    #[staticmethod]
    #[pyo3(signature = (text, slip=None))]
    fn from_map(text: &str, slip: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let slip = slip_text(slip)?;
        guarded(|| Env::new(GridWorld::from_map_str(text).map_err(Error::from)?, slip.as_deref()))
    }

    /// A map spec, as `--map` takes it: `four-room`, `four-room:N` (the layout scaled to N x N)
    /// or the path of a map file.
    #[staticmethod]
    #[pyo3(signature = (spec, slip=None))]
    fn from_spec(spec: &str, slip: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let slip = slip_text(slip)?;
        guarded(|| Env::new(GridWorld::from_spec(spec)?, slip.as_deref()))
    }

    /// A map file.
    #[staticmethod]
    #[pyo3(signature = (path, slip=None))]
    fn from_map_file(path: PathBuf, slip: Option<&Bound<'_, PyAny>>) -> PyResult<Self> {
        let slip = slip_text(slip)?;
        guarded(|| Env::new(GridWorld::from_map_file(&path)?, slip.as_deref()))
    }

    /// The slip preset: "none", "sps1999", "frozenlake", "aima" or a probability p.
    #[getter]
    fn slip(&self) -> String {
        self.inner.slip().to_string()
    }
    /// Whether every (state, action) has one successor.
    #[getter]
    fn deterministic(&self) -> bool {
        self.inner.is_deterministic()
    }
    /// The successor distribution of (s, a): [(next state, probability)], next ascending.
    fn successors(&self, s: usize, a: usize) -> PyResult<Vec<(usize, f64)>> {
        if s >= self.inner.n_states() || a >= N_ACTIONS {
            return Err(PyValueError::new_err(format!(
                "invalid input: (state {s}, action {a}) is outside 0..{} x 0..{N_ACTIONS}",
                self.inner.n_states()
            )));
        }
        Ok(self.inner.successors(s, a).to_vec())
    }

    #[getter]
    fn n_states(&self) -> usize {
        self.inner.n_states()
    }
    #[getter]
    fn n_actions(&self) -> usize {
        N_ACTIONS
    }
    #[getter]
    fn rows(&self) -> usize {
        self.inner.rows()
    }
    #[getter]
    fn cols(&self) -> usize {
        self.inner.cols()
    }
    /// The map as text ('#', ' ', 'T', 'S'), one line per row.
    #[getter]
    fn map(&self) -> String {
        self.text.clone()
    }
    /// Start cell index, or None (start uniform over free cells).
    #[getter]
    fn start(&self) -> Option<usize> {
        self.inner.start()
    }
    /// FNV-1a fingerprint of the map, as in the results' map_fingerprint column.
    #[getter]
    fn fingerprint(&self) -> String {
        provenance::map_fingerprint(&self.inner)
    }
    /// Dense transition matrix, shape (S*A, S), row s*A + a.
    #[getter(P)]
    fn p<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<f64>> {
        let (n, rows) = (self.inner.n_states(), self.inner.n_states() * N_ACTIONS);
        let mut data = vec![0.0; rows * n];
        for i in 0..rows {
            for &(t, p) in self.inner.successors(i / N_ACTIONS, i % N_ACTIONS) {
                data[i * n + t] += p;
            }
        }
        to_numpy(py, vec![rows, n], data)
    }
    /// Intended successor table `next[s, a]` (the successor without slip), shape (S, A), int64.
    #[getter]
    fn next_states<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<i64>> {
        let n = self.inner.n_states();
        let data = (0..n * N_ACTIONS)
            .map(|i| self.inner.next_state(i / N_ACTIONS, i % N_ACTIONS) as i64)
            .collect();
        any_to_numpy(py, vec![n, N_ACTIONS], data)
    }
    /// Free-cell mask, shape (S,), bool.
    #[getter]
    fn free<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<bool>> {
        let data = (0..self.inner.n_states()).map(|s| self.inner.is_free(s)).collect();
        any_to_numpy(py, vec![self.inner.n_states()], data)
    }
    /// Indices of the free states, ascending, int64.
    #[getter]
    fn free_states<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<i64>> {
        let data: Vec<i64> = self.inner.free_states().iter().map(|&s| s as i64).collect();
        any_to_numpy(py, vec![data.len()], data)
    }
    /// Terminal-cell mask, shape (S,), bool.
    #[getter]
    fn terminal<'py>(&self, py: Python<'py>) -> Bound<'py, PyArrayDyn<bool>> {
        let data = (0..self.inner.n_states()).map(|s| self.inner.is_terminal(s)).collect();
        any_to_numpy(py, vec![self.inner.n_states()], data)
    }

    fn __repr__(&self) -> String {
        format!(
            "Env({}x{}, {} states, {} free{})",
            self.inner.rows(),
            self.inner.cols(),
            self.inner.n_states(),
            self.inner.free_states().len(),
            if self.inner.is_deterministic() {
                String::new()
            } else {
                format!(", slip {}", self.inner.slip())
            }
        )
    }
}

#[pyfunction]
fn successor_measure<'py>(
    py: Python<'py>,
    env: &Env,
    pi: PyReadonlyArrayDyn<'py, f64>,
    gamma: f64,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let m = guarded(|| {
        check_gamma(gamma)?;
        let pi = policy_of(&env.inner, &pi, "successor_measure")?;
        urlab::exact::successor_measure(&env.inner, &pi, gamma)
    })?;
    Ok(mat_to_numpy(py, &m))
}

#[pyfunction]
fn v_pi<'py>(
    py: Python<'py>,
    env: &Env,
    pi: PyReadonlyArrayDyn<'py, f64>,
    r: PyReadonlyArrayDyn<'py, f64>,
    gamma: f64,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let v = guarded(|| {
        check_gamma(gamma)?;
        let pi = policy_of(&env.inner, &pi, "v_pi")?;
        urlab::exact::v_pi(&env.inner, &pi, gamma, &reward_of(&r)?)
    })?;
    Ok(to_numpy(py, vec![v.len()], v))
}

#[pyfunction]
fn q_pi<'py>(
    py: Python<'py>,
    env: &Env,
    pi: PyReadonlyArrayDyn<'py, f64>,
    r: PyReadonlyArrayDyn<'py, f64>,
    gamma: f64,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let q = guarded(|| {
        check_gamma(gamma)?;
        let pi = policy_of(&env.inner, &pi, "q_pi")?;
        urlab::exact::q_pi(&env.inner, &pi, gamma, &reward_of(&r)?)
    })?;
    Ok(mat_to_numpy(py, &q))
}

#[pyfunction]
fn q_star<'py>(
    py: Python<'py>,
    env: &Env,
    r: PyReadonlyArrayDyn<'py, f64>,
    gamma: f64,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let q = guarded(|| urlab::exact::optimal_q(&env.inner, &reward_of(&r)?, gamma))?;
    Ok(mat_to_numpy(py, &q))
}

#[pyfunction]
fn optimal_actions<'py>(
    py: Python<'py>,
    q: PyReadonlyArrayDyn<'py, f64>,
) -> PyResult<Bound<'py, PyArrayDyn<f64>>> {
    let (shape, data) = flat(&q);
    let opt = guarded(|| {
        if shape.len() != 2 || shape[1] != N_ACTIONS {
            return Err(input(format!(
                "optimal_actions: Q has shape {}, expected (S, {N_ACTIONS})",
                shape_text(&shape)
            )));
        }
        if let Some(i) = data.iter().position(|x| !x.is_finite()) {
            return Err(input(format!(
                "optimal_actions: Q at state {}, action {} is {}, not a finite number",
                i / N_ACTIONS,
                i % N_ACTIONS,
                data[i]
            )));
        }
        let m = Mat::from_fn(shape[0], N_ACTIONS, |s, a| data[s * N_ACTIONS + a]);
        Ok(urlab::exact::optimal_actions(&m))
    })?;
    let flat: Vec<f64> = opt
        .iter()
        .flat_map(|row| row.iter().map(|&b| b as u8 as f64))
        .collect();
    Ok(to_numpy(py, vec![opt.len(), N_ACTIONS], flat))
}

/// `(Q*, optimal-action mask)`: the lab's optimal sets, whose tolerance follows the certified
/// error of `Q*`.
#[pyfunction]
fn optimal_q_and_actions<'py>(
    py: Python<'py>,
    env: &Env,
    r: PyReadonlyArrayDyn<'py, f64>,
    gamma: f64,
) -> PyResult<(Bound<'py, PyArrayDyn<f64>>, Bound<'py, PyArrayDyn<bool>>)> {
    let (q, opt) =
        guarded(|| urlab::exact::optimal_q_and_actions(&env.inner, &reward_of(&r)?, gamma))?;
    let mask: Vec<bool> = opt.iter().flat_map(|row| row.iter().copied()).collect();
    Ok((mat_to_numpy(py, &q), any_to_numpy(py, vec![opt.len(), N_ACTIONS], mask)))
}

#[pyfunction]
fn occupancy_lp<'py>(
    py: Python<'py>,
    env: &Env,
    r: PyReadonlyArrayDyn<'py, f64>,
    gamma: f64,
) -> PyResult<(f64, Bound<'py, PyArrayDyn<f64>>)> {
    let lp = guarded(|| urlab::exact::occupancy_lp(&env.inner, &reward_of(&r)?, gamma))?;
    Ok((lp.value, mat_to_numpy(py, &lp.occupancy)))
}

#[pyfunction]
fn optimality_tol(max_q: f64) -> f64 {
    urlab::exact::optimality_tol(max_q)
}

/// `(name, task names, rewards (T, S), fingerprint)` of a suite.
type SuiteOut<'py> = (String, Vec<String>, Bound<'py, PyArrayDyn<f64>>, String);

fn suite_out<'py>(py: Python<'py>, env: &GridWorld, suite: &Suite) -> SuiteOut<'py> {
    let n = env.n_states();
    let names = suite.tasks.iter().map(|t| t.name.clone()).collect();
    let data = suite.tasks.iter().flat_map(|t| t.reward.iter().copied()).collect();
    (
        suite.name.clone(),
        names,
        to_numpy(py, vec![suite.tasks.len(), n], data),
        provenance::suite_fingerprint(suite, n),
    )
}

/// The goal suite on `env`, after the profile's subset (`profile=None`: every task).
#[pyfunction]
#[pyo3(signature = (env, profile=None))]
fn goal_suite<'py>(py: Python<'py>, env: &Env, profile: Option<&str>) -> PyResult<SuiteOut<'py>> {
    let n = guarded(|| subset_of(profile, true))?;
    Ok(suite_out(py, &env.inner, &tasks::goal_suite(&env.inner).subset(n)))
}

/// The committed RNI suite on `env` (seed RNI_SEED, 50 tasks), after the profile's subset.
#[pyfunction]
#[pyo3(signature = (env, profile=None))]
fn rni_suite<'py>(py: Python<'py>, env: &Env, profile: Option<&str>) -> PyResult<SuiteOut<'py>> {
    let n = guarded(|| subset_of(profile, false))?;
    let mut s = tasks::rni_suite(&env.inner, tasks::RNI_TASKS, tasks::RNI_SEED).subset(n);
    s.name = "rni".into();
    Ok(suite_out(py, &env.inner, &s))
}

/// A suite CSV file (header `task,0,...,S-1`).
#[pyfunction]
fn read_suite<'py>(py: Python<'py>, env: &Env, path: PathBuf, name: &str) -> PyResult<SuiteOut<'py>> {
    let mut s = guarded(|| tasks::read_csv(&path, env.inner.n_states()))?;
    s.name = name.to_string();
    Ok(suite_out(py, &env.inner, &s))
}

fn subset_of(profile: Option<&str>, goal: bool) -> urlab::Result<usize> {
    Ok(match profile {
        None => 0,
        Some(p) => {
            let p = urlab::profile::Profile::by_name(p)?;
            if goal { p.goal_tasks } else { p.rni_tasks }
        }
    })
}

/// Tasks from names and a (T, S) reward array.
fn tasks_of(env: &GridWorld, names: &[String], rewards: &PyReadonlyArrayDyn<'_, f64>) -> urlab::Result<Vec<Task>> {
    let (shape, data) = flat(rewards);
    let n = env.n_states();
    if shape.len() != 2 || shape[1] != n {
        return Err(input(format!(
            "task rewards have shape {}, expected (T, {n}): one reward per state for each task",
            shape_text(&shape)
        )));
    }
    if names.len() != shape[0] {
        return Err(input(format!(
            "{} task names for {} reward rows",
            names.len(),
            shape[0]
        )));
    }
    let tasks: Vec<Task> = (0..shape[0])
        .map(|k| {
            let reward: Vec<f64> = data[k * n..(k + 1) * n].to_vec();
            let ones: Vec<usize> = (0..n).filter(|&s| reward[s] != 0.0).collect();
            let goal = (ones.len() == 1 && reward[ones[0]] == 1.0).then(|| ones[0]);
            Task {
                name: names[k].clone(),
                reward,
                goal,
            }
        })
        .collect();
    for (k, t) in tasks.iter().enumerate() {
        if let Some(s) = t.reward.iter().position(|x| !x.is_finite()) {
            return Err(input(format!(
                "task {k} ({}): reward at state {s} is {}, not a finite number",
                t.name, t.reward[s]
            )));
        }
    }
    Ok(tasks)
}

/// The exact truth of a list of tasks, computed once: scores policies against it.
#[pyclass(module = "urlab", frozen)]
struct Scorer {
    env: GridWorld,
    tasks: Vec<Task>,
    truths: Vec<TaskTruth>,
    gamma: f64,
}

#[pymethods]
impl Scorer {
    #[new]
    fn new(env: &Env, names: Vec<String>, rewards: PyReadonlyArrayDyn<'_, f64>, gamma: f64) -> PyResult<Self> {
        let tasks = guarded(|| tasks_of(&env.inner, &names, &rewards))?;
        let truths = guarded(|| {
            check_gamma(gamma)?;
            tasks
                .iter()
                .map(|t| TaskTruth::new(&env.inner, t, gamma))
                .collect::<urlab::Result<Vec<_>>>()
        })?;
        Ok(Scorer {
            env: env.inner.clone(),
            tasks,
            truths,
            gamma,
        })
    }

    #[getter]
    fn n_tasks(&self) -> usize {
        self.tasks.len()
    }
    #[getter]
    fn gamma(&self) -> f64 {
        self.gamma
    }

    /// `(accuracy (T,), normalised_return (T,))` of a policy (S, A) or one per task (T, S, A).
    fn score<'py>(
        &self,
        py: Python<'py>,
        policies: PyReadonlyArrayDyn<'py, f64>,
    ) -> PyResult<(Bound<'py, PyArrayDyn<f64>>, Bound<'py, PyArrayDyn<f64>>)> {
        let (shape, data) = flat(&policies);
        let scores = guarded(|| {
            let pis = urlab::lab::byo::policies_from_array(
                &self.env,
                &shape,
                &data,
                self.tasks.len(),
                "the given tasks",
                "score",
            )?;
            urlab::lab::byo::score_tasks(&self.env, &pis, &self.tasks, &self.truths, self.gamma)
        })?;
        let t = scores.len();
        Ok((
            to_numpy(py, vec![t], scores.iter().map(|s| s.accuracy).collect()),
            to_numpy(py, vec![t], scores.iter().map(|s| s.normalised_return).collect()),
        ))
    }

    /// `(J*, J(uniform))` of each task: the means over free states of V* and V^uniform.
    fn reference_returns<'py>(&self, py: Python<'py>) -> (Bound<'py, PyArrayDyn<f64>>, Bound<'py, PyArrayDyn<f64>>) {
        let t = self.truths.len();
        (
            to_numpy(py, vec![t], self.truths.iter().map(|x| x.j_star).collect()),
            to_numpy(py, vec![t], self.truths.iter().map(|x| x.j_uniform).collect()),
        )
    }
}

/// `(s, a, s', episode end)` of the dataset of `seed` under `profile`'s `[data]` section after
/// the `sets` (`data.KEY=VALUE`, as `--set` on the command line), on `env`: the dataset the Rust
/// learners of that profile and seed train on.
#[pyfunction]
#[pyo3(signature = (env, seed, gamma, profile=None, sets=Vec::new()))]
fn dataset<'py>(
    py: Python<'py>,
    env: &Env,
    seed: u64,
    gamma: f64,
    profile: Option<&str>,
    sets: Vec<String>,
) -> PyResult<(
    Bound<'py, PyArrayDyn<i64>>,
    Bound<'py, PyArrayDyn<i64>>,
    Bound<'py, PyArrayDyn<i64>>,
    Bound<'py, PyArrayDyn<bool>>,
)> {
    let data = guarded(|| {
        check_gamma(gamma)?;
        let mut p = urlab::profile::Profile::by_name(profile.unwrap_or("default"))?;
        for set in &sets {
            p.set(set)?;
        }
        let params: urlab::data::DataParams = p.section("data")?;
        if params.is_default() {
            // What the lab's plan uses for the default section.
            Ok(urlab::data::Dataset::full_coverage(&env.inner))
        } else {
            urlab::coverage::collect(&env.inner, &params, seed, gamma)
        }
    })?;
    let n = data.len();
    let col = |f: &dyn Fn(&urlab::data::Transition) -> usize| -> Vec<i64> {
        data.transitions.iter().map(|t| f(t) as i64).collect()
    };
    let mut ends = vec![false; n];
    for e in &data.episodes {
        if e.end > e.start {
            ends[e.end - 1] = true;
        }
    }
    Ok((
        any_to_numpy(py, vec![n], col(&|t| t.s)),
        any_to_numpy(py, vec![n], col(&|t| t.a)),
        any_to_numpy(py, vec![n], col(&|t| t.next)),
        any_to_numpy(py, vec![n], ends),
    ))
}

/// Scores `(T, S, A)` (or `(S, A)`) policies over a named suite into a results table; returns
/// `(path, record fields as (name, value) pairs, accuracy (T,), normalised_return (T,))`.
#[pyfunction]
#[pyo3(signature = (policies, name, suite, table, profile, gamma, seed, out, fingerprint=None, map=None))]
#[allow(clippy::too_many_arguments)]
fn score_into_table<'py>(
    py: Python<'py>,
    policies: PyReadonlyArrayDyn<'py, f64>,
    name: String,
    suite: String,
    table: &str,
    profile: &str,
    gamma: f64,
    seed: usize,
    out: PathBuf,
    fingerprint: Option<String>,
    map: Option<PathBuf>,
) -> PyResult<(
    String,
    Vec<(String, String)>,
    Bound<'py, PyArrayDyn<f64>>,
    Bound<'py, PyArrayDyn<f64>>,
)> {
    let (shape, data) = flat(&policies);
    let (path, record, scores) = guarded(|| {
        let table = urlab::lab::tables::TableId::parse(table).ok_or_else(|| {
            Error::param("score", "table", format!("{table:?} is not a table; use 3, 4 or beyond"))
        })?;
        let spec = urlab::lab::byo::ByoSpec {
            name,
            suite,
            table,
            profile: urlab::profile::Profile::by_name(profile)?,
            gamma,
            seed,
            out_dir: out,
            map,
            goal_csv: None,
            rni_csv: None,
            fingerprint,
        };
        urlab::lab::byo::run_array(&spec, &shape, &data, "policies")
    })?;
    let bytes = guarded(|| urlab::io::csv_bytes(std::slice::from_ref(&record)))?;
    let text = String::from_utf8_lossy(&bytes).to_string();
    let mut lines = text.lines();
    let header: Vec<String> = lines.next().unwrap_or("").split(',').map(String::from).collect();
    let values = csv_fields(lines.next().unwrap_or(""));
    let t = scores.len();
    Ok((
        path.display().to_string(),
        header.into_iter().zip(values).collect(),
        to_numpy(py, vec![t], scores.iter().map(|s| s.accuracy).collect()),
        to_numpy(py, vec![t], scores.iter().map(|s| s.normalised_return).collect()),
    ))
}

/// Splits one CSV line (double-quoted fields may hold commas and doubled quotes).
fn csv_fields(line: &str) -> Vec<String> {
    let mut out = vec![String::new()];
    let mut quoted = false;
    let mut chars = line.chars().peekable();
    while let Some(c) = chars.next() {
        match (c, quoted) {
            ('"', true) if chars.peek() == Some(&'"') => {
                chars.next();
                out.last_mut().expect("one field").push('"');
            }
            ('"', _) => quoted = !quoted,
            (',', false) => out.push(String::new()),
            (c, _) => out.last_mut().expect("one field").push(c),
        }
    }
    out
}

#[pymodule]
fn _core(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Env>()?;
    m.add_class::<Scorer>()?;
    m.add_function(wrap_pyfunction!(successor_measure, m)?)?;
    m.add_function(wrap_pyfunction!(v_pi, m)?)?;
    m.add_function(wrap_pyfunction!(q_pi, m)?)?;
    m.add_function(wrap_pyfunction!(q_star, m)?)?;
    m.add_function(wrap_pyfunction!(optimal_actions, m)?)?;
    m.add_function(wrap_pyfunction!(occupancy_lp, m)?)?;
    m.add_function(wrap_pyfunction!(optimal_q_and_actions, m)?)?;
    m.add_function(wrap_pyfunction!(optimality_tol, m)?)?;
    m.add_function(wrap_pyfunction!(goal_suite, m)?)?;
    m.add_function(wrap_pyfunction!(rni_suite, m)?)?;
    m.add_function(wrap_pyfunction!(read_suite, m)?)?;
    m.add_function(wrap_pyfunction!(dataset, m)?)?;
    m.add_function(wrap_pyfunction!(score_into_table, m)?)?;
    m.add("N_ACTIONS", N_ACTIONS)?;
    m.add("ACTION_NAMES", urlab::env::ACTION_NAMES.to_vec())?;
    m.add("GAMMA_MAX_Q_STAR", urlab::exact::GAMMA_MAX_Q_STAR)?;
    m.add("RNI_SEED", tasks::RNI_SEED)?;
    m.add("VERSION", urlab::lab::provenance::Provenance::VERSION)?;
    Ok(())
}
