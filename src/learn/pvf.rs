//! PVF: proto-value functions (Mahadevan 2005; Mahadevan & Maggioni 2007) with LSPI
//! (Lagoudakis & Parr 2003) as native inference. No neural network.
//!
//! # Features
//!
//! The state graph is built from the dataset only: nodes are the dataset's states, and an
//! undirected edge `{s, s'}` joins `s != s'` whenever a transition `(s, a, s')` is in the data
//! (adjacency `W(s, s') = 1`, symmetrised). **Self-loops (the stay action and bumps into walls)
//! are dropped**: they carry no information about the graph's geometry. We use the
//! **normalised Laplacian** `L = I - D^{-1/2} W D^{-1/2}` (`D` the degree matrix) and take its
//! `k` eigenvectors with the smallest eigenvalues (faer's self-adjoint eigendecomposition,
//! eigenvalues ascending), so `phi(s) = (u_1(s), ..., u_k(s))`. Rows of states not in the
//! dataset (the walls) are zero. Each eigenvector has unit Euclidean norm over the dataset's
//! states. `k = 40` by default (the paper's 200 = 40 x 5 trainable parameters).
//!
//! # Native inference: LSPI
//!
//! State-action features are one copy of `phi(s)` per action, `f(s, a) = e_a (x) phi(s)`
//! (dimension `k A`). LSTDQ evaluates a policy `pi` from the dataset transitions `(s, a, s')`
//! with arrival rewards `r(s')`:
//!
//! `A = sum f(s,a) (f(s,a) - gamma f(s', pi))^T`, `b = sum f(s,a) r(s')`, with
//! `f(s', pi) = sum_a' pi(a'|s') f(s', a')`, and `w = A^+ b` (the minimum-norm solution via a
//! thin SVD with relative cut-off `rcond`; faer's least-squares solver returns NaN on
//! rank-deficient matrices, which one-hot features over all 121 cells produce). `ridge > 0`
//! instead solves `(A + ridge I) w = b`. LSPI starts from the uniform policy, evaluates, takes
//! the greedy policy of `Q = F w` (lowest-index tie-break), and repeats until the greedy policy
//! stops changing (or `max_iters`). Trainable parameters: `k A` (= 200).
//!
//! # Successor-measure convention
//!
//! LSTD with the vector-valued cumulant `e_{s'}` gives the predicted successor measure of the
//! final policy, `M_hat = F A^+ B` with `B = sum f(s,a) e_{s'}^T`: it counts `s_{t+1}` from
//! `t = 0` (the [measure convention](crate::exact#measure-convention), rows sum to about `1/(1-gamma)`), and `Q = M_hat r` equals
//! the LSTDQ estimate. It fills `Inferred::predicted_measure`.
//!
//! # Ceiling (a bound on the LSPI iterates)
//!
//! The better, by accuracy on the true dynamics, of greedy on the projection of `Q*` onto the
//! span of `f(s, a)` ([`crate::ceiling::QProjection`]: what a linear `Q` over these
//! features can express at best) and the best of the first [`CEILING_LSPI_ITERS`] (or
//! `max_iters`) LSPI iterates run with exact expectations ([`PvfRep::ceiling_candidates`]).
//! Since the row acts with one of those iterates, the ceiling is at least the row's accuracy
//! (tested); the projection is not a bound on linear-`Q` policies in general.
//!
//! # Computed once for every seed
//!
//! Nothing here is drawn: the seeds of a run on one dataset train equal features, so the native
//! phase's and the ceiling's per-task results are memoised for the process, keyed by
//! everything they read (the features' and settings' hash, the reward's bits, the discount,
//! the dataset's or the map's fingerprint), and every seed after the first reads them.
//!
//! # Deviations from the paper
//!
//! * The paper says only "PVF with a linear Q over the features"; the Laplacian type, self-loop
//!   treatment and the LSPI stopping rule are our choices (above).
//! * LSPI is run exactly on the whole dataset (no sampling), which is possible with full coverage.
//! * Unseen pairs: the Laplacian's graph has only the dataset's transitions (its states are the
//!   dataset's source states; `k` is cut to their number when the dataset has fewer), LSTDQ
//!   fits only on seen pairs (one row per transition, duplicates weighted by their counts), and
//!   the fitted `Q` at an unseen pair is the extrapolation of the shared features.
//! * **Truncated LSPI by default (`max_iters = 1`)**: with 40 PVFs and `gamma = 0.99`, LSTDQ of
//!   a deterministic greedy policy is badly off-policy and LSPI oscillates without converging
//!   (measured on the goal suite: the first improvement of the uniform policy reaches about
//!   0.85-0.93 accuracy, later iterates fall to about 0.3-0.6; ridge, Bellman-residual
//!   minimisation ([`brm`]) and damped (mixture) improvement did not fix it). So the default
//!   profile makes one greedy improvement of the LSTDQ evaluation of the uniform behaviour
//!   policy; `max_iters > 1` runs full LSPI, stopping at a fixed point or the first repeated
//!   policy.

use crate::ceiling::QProjection;
use crate::contract::Inferred;
use crate::contract::capabilities;
use crate::contract::{Context, Learner, Prepared, Representation, StateFeatures};
use crate::data::Dataset;
use crate::env::{GridWorld, N_ACTIONS};
use crate::error::{Error, Result};
use crate::numerics::linalg::{col_slice_mut, pinv_solve};
use crate::params::{self as check, ParamError, ParamGuard};
use crate::policy::{self, Policy};
use crate::tasks::Task;
use faer::Mat;
use std::collections::HashMap;
use std::hash::{Hash, Hasher};
use std::sync::{Arc, LazyLock, Mutex, OnceLock};

/// PVF hyper-parameters. Defaults: `k = 40`, `ridge = 0` (pseudoinverse), `rcond = 1e-10`,
/// `max_iters = 1` (see the module doc's deviations: full LSPI oscillates on these features).
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PvfParams {
    /// Number of Laplacian eigenvectors.
    pub k: usize,
    /// Ridge on the LSTDQ matrix; 0 selects the pseudoinverse.
    pub ridge: f64,
    /// Relative singular-value cut-off of the pseudoinverse.
    pub rcond: f64,
    /// Maximum LSPI iterations.
    pub max_iters: usize,
}

impl Default for PvfParams {
    fn default() -> Self {
        PvfParams {
            k: 40,
            ridge: 0.0,
            rcond: 1e-10,
            max_iters: 1,
        }
    }
}

impl ParamGuard for PvfParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        check::count("k", self.k)?;
        check::non_negative("ridge", self.ridge)?;
        check::in_range("rcond", self.rcond, check::Range::OPEN_UNIT)?;
        check::count("max_iters", self.max_iters)
    }
}

/// The PVF learner.
#[derive(Clone, Debug)]
pub struct PvfLearner {
    params: PvfParams,
}

impl crate::profile::FromParams for PvfLearner {
    type Params = PvfParams;
    fn from_checked(params: PvfParams) -> Self {
        PvfLearner { params }
    }
}

/// Laplacian eigenvector features and the LSPI settings.
pub struct PvfRep {
    /// `S x k`, zero rows outside the dataset (read-only after [`PvfRep::new`]: the shared
    /// per-task results are keyed by its hash there).
    pub phi: Mat<f64>,
    /// The `k` smallest eigenvalues of the normalised Laplacian.
    pub eigenvalues: Vec<f64>,
    pub params: PvfParams,
    /// The ceiling's projection onto the features' span, factored at the first ceiling.
    q_projection: OnceLock<QProjection>,
    /// A hash of `phi`'s entries and `params` (keys [`SHARED`]).
    key: u64,
}

/// What a per-task result of PVF reads: the features and settings ([`PvfRep`]'s `key`), the
/// task's reward (exact bits), the discount and the world (the dataset for the native phase,
/// the map for the ceiling).
#[derive(Clone, Debug, PartialEq, Eq, Hash)]
struct TaskKey {
    rep: u64,
    reward: Vec<u64>,
    gamma: u64,
    world: u64,
}

/// One memoised result; its lock is held while it is computed, so a second seed asking for
/// it waits instead of computing it again.
type Slot<V> = Arc<Mutex<Option<V>>>;

/// Per-task results shared by every [`PvfRep`] of the process with the same features (PVF
/// trains no network and draws nothing: the seeds of a run on one dataset compute equal
/// features, so each task's LSPI policy and ceiling are computed once, not once per seed).
/// Bounded: the table is emptied when it reaches [`SHARED_CAP`] entries.
struct Shared<V> {
    slots: Mutex<HashMap<TaskKey, Slot<V>>>,
}

/// Entries of a [`Shared`] table before it is emptied (a run's suites hold ~120 tasks).
const SHARED_CAP: usize = 1024;

impl<V: Clone> Shared<V> {
    fn new() -> Self {
        Shared {
            slots: Mutex::new(HashMap::new()),
        }
    }

    /// The result under `key`, computed by `f` the first time (an error is not kept).
    fn get_or(&self, key: TaskKey, f: impl FnOnce() -> Result<V>) -> Result<V> {
        let slot = {
            let mut slots = self.slots.lock().expect("pvf memo lock");
            if slots.len() >= SHARED_CAP && !slots.contains_key(&key) {
                slots.clear();
            }
            slots.entry(key).or_default().clone()
        };
        let mut value = slot.lock().expect("pvf memo slot");
        if let Some(v) = value.as_ref() {
            return Ok(v.clone());
        }
        let v = f()?;
        *value = Some(v.clone());
        Ok(v)
    }
}

/// The native phase's policy and predicted measure, and the ceiling's policy, per task.
static SHARED: LazyLock<(Shared<(Policy, Option<Mat<f64>>)>, Shared<Policy>)> =
    LazyLock::new(|| (Shared::new(), Shared::new()));

/// Empties the shared per-task results (module doc, "Computed once for every seed"): the
/// next call of each task computes again (benchmarks time the computation, not the lookup;
/// results are unchanged).
pub fn forget_shared_results() {
    SHARED.0.slots.lock().expect("pvf memo lock").clear();
    SHARED.1.slots.lock().expect("pvf memo lock").clear();
}

/// The `k` smoothest eigenvectors of the dataset's normalised graph Laplacian (module doc),
/// as an `S x k` matrix, and their eigenvalues.
pub fn laplacian_features(data: &Dataset, k: usize) -> Result<(Mat<f64>, Vec<f64>)> {
    let states = &data.states;
    let n = states.len();
    if k > n {
        return Err(ParamError::invalid(
            "k",
            format!("{k} features but the dataset has only {n} states"),
        )
        .into());
    }
    let mut index = vec![usize::MAX; data.n_states];
    for (i, &s) in states.iter().enumerate() {
        index[s] = i;
    }
    let mut w = Mat::<f64>::zeros(n, n);
    for t in &data.transitions {
        if t.s != t.next && index[t.next] != usize::MAX {
            let (i, j) = (index[t.s], index[t.next]);
            w[(i, j)] = 1.0;
            w[(j, i)] = 1.0;
        }
    }
    let deg: Vec<f64> = (0..n).map(|i| (0..n).map(|j| w[(i, j)]).sum()).collect();
    let lap = Mat::from_fn(n, n, |i, j| {
        let norm = if deg[i] > 0.0 && deg[j] > 0.0 {
            w[(i, j)] / (deg[i] * deg[j]).sqrt()
        } else {
            0.0
        };
        (if i == j { 1.0 } else { 0.0 }) - norm
    });
    let evd = lap
        .self_adjoint_eigen(faer::Side::Lower)
        .map_err(|e| Error::Failed(format!("pvf: eigendecomposition: {e:?}")))?;
    let u = evd.U();
    let vals = evd.S().column_vector();
    let mut phi = Mat::zeros(data.n_states, k);
    for (i, &s) in states.iter().enumerate() {
        for c in 0..k {
            phi[(s, c)] = u[(i, c)];
        }
    }
    Ok((phi, (0..k).map(|c| vals[c]).collect()))
}

/// The result of LSTDQ on one policy.
pub struct Lstdq {
    /// `(k A)` weights, action-major: `w[a * k + c]`.
    pub w: Vec<f64>,
    /// `Q = F w`, `S x A` (zero rows outside `phi`'s support).
    pub q: Mat<f64>,
    /// The LSTD predicted successor measure `F A^+ B`, `(S*A) x S`.
    pub measure: Option<Mat<f64>>,
}

/// LSTDQ (module doc) of `pi` on the dataset with state features `phi` (`S x k`) and arrival
/// rewards `r`. `with_measure` also solves for the vector cumulant `e_{s'}`.
pub fn lstdq(
    data: &Dataset,
    phi: &Mat<f64>,
    pi: &Policy,
    r: &[f64],
    gamma: f64,
    ridge: f64,
    rcond: f64,
    with_measure: bool,
) -> Result<Lstdq> {
    lstdq_impl(data, phi, pi, r, gamma, ridge, rcond, with_measure, false)
}

/// Bellman-residual minimisation variant (Lagoudakis & Parr 2003, Section 5): the same as
/// [`lstdq`] with `A = sum g g^T`, `b = sum g r`, `g = f(s,a) - gamma f(s', pi)`.
pub fn brm(
    data: &Dataset,
    phi: &Mat<f64>,
    pi: &Policy,
    r: &[f64],
    gamma: f64,
    ridge: f64,
    rcond: f64,
    with_measure: bool,
) -> Result<Lstdq> {
    lstdq_impl(data, phi, pi, r, gamma, ridge, rcond, with_measure, true)
}

#[allow(clippy::too_many_arguments)]
fn lstdq_impl(
    data: &Dataset,
    phi: &Mat<f64>,
    pi: &Policy,
    r: &[f64],
    gamma: f64,
    ridge: f64,
    rcond: f64,
    with_measure: bool,
    residual: bool,
) -> Result<Lstdq> {
    let k = phi.ncols();
    let n_s = phi.nrows();
    let dim = k * N_ACTIONS;
    let sys = System {
        data,
        phi,
        pi,
        r,
        gamma,
        with_measure,
    };
    let (a_mat, b) = if residual {
        sys.residual()
    } else {
        sys.fixed_point()
    };
    let sol = if ridge > 0.0 {
        let reg = Mat::from_fn(dim, dim, |i, j| {
            a_mat[(i, j)] + if i == j { ridge } else { 0.0 }
        });
        use faer::prelude::Solve;
        reg.partial_piv_lu().solve(&b)
    } else {
        pinv_solve(&a_mat, &b, rcond)?
    };
    if (0..sol.nrows()).any(|i| !sol[(i, 0)].is_finite()) {
        return Err(Error::Failed("lstdq: non-finite solution".into()));
    }
    let w: Vec<f64> = (0..dim).map(|i| sol[(i, 0)]).collect();
    let q = Mat::from_fn(n_s, N_ACTIONS, |s, a| {
        (0..k).map(|c| phi[(s, c)] * w[a * k + c]).sum()
    });
    let measure = with_measure.then(|| {
        Mat::from_fn(n_s * N_ACTIONS, n_s, |row, j| {
            let (s, a) = (row / N_ACTIONS, row % N_ACTIONS);
            (0..k).map(|c| phi[(s, c)] * sol[(a * k + c, 1 + j)]).sum()
        })
    });
    Ok(Lstdq { w, q, measure })
}

/// The inputs of one LSTDQ linear system `A w = b` (`b` has one column for `r` and, with the
/// measure, one per state for the indicator cumulants).
struct System<'a> {
    data: &'a Dataset,
    phi: &'a Mat<f64>,
    pi: &'a Policy,
    r: &'a [f64],
    gamma: f64,
    with_measure: bool,
}

impl System<'_> {
    fn zeros(&self) -> (Mat<f64>, Mat<f64>) {
        let n_s = self.phi.nrows();
        let dim = self.phi.ncols() * N_ACTIONS;
        let cols = if self.with_measure { 1 + n_s } else { 1 };
        (Mat::zeros(dim, dim), Mat::zeros(dim, cols))
    }

    /// Bellman-residual normal equations: `g = phi(s, a) - gamma sum_a' pi(a'|s') phi(s', a')`,
    /// `A = sum g g^T`, `b = sum g r(s')`.
    fn residual(&self) -> (Mat<f64>, Mat<f64>) {
        let (phi, pi, gamma) = (self.phi, self.pi, self.gamma);
        let k = phi.ncols();
        let dim = k * N_ACTIONS;
        let (mut a_mat, mut b) = self.zeros();
        let mut g = vec![0.0; dim];
        for t in &self.data.transitions {
            g.iter_mut().for_each(|x| *x = 0.0);
            for c in 0..k {
                g[t.a * k + c] += phi[(t.s, c)];
                for a2 in 0..N_ACTIONS {
                    g[a2 * k + c] -= gamma * pi[(t.next, a2)] * phi[(t.next, c)];
                }
            }
            for i in 0..dim {
                if g[i] == 0.0 {
                    continue;
                }
                for j in 0..dim {
                    a_mat[(i, j)] += g[i] * g[j];
                }
                b[(i, 0)] += g[i] * self.r[t.next];
                if self.with_measure {
                    b[(i, 1 + t.next)] += g[i];
                }
            }
        }
        (a_mat, b)
    }

    /// LSTD fixed-point equations: `A = sum phi(s, a) (phi(s, a) - gamma phi_pi(s'))^T`,
    /// `b = sum phi(s, a) r(s')`.
    fn fixed_point(&self) -> (Mat<f64>, Mat<f64>) {
        let (phi, pi, gamma) = (self.phi, self.pi, self.gamma);
        let k = phi.ncols();
        let (mut a_mat, mut b) = self.zeros();
        // Column by column (contiguous in faer's column-major storage); every entry receives the
        // same terms in the same order as the row-by-row sum of the formula (transition by
        // transition, the `phi(s, a)` term before the `gamma phi_pi(s')` one; zero `phi` or `pi`
        // entries add nothing), so the sums are bit for bit the plain loop's.
        let (mut fs, mut fn_) = (vec![0.0; k], vec![0.0; k]);
        for t in &self.data.transitions {
            let row0 = t.a * k;
            for c in 0..k {
                fs[c] = phi[(t.s, c)];
                fn_[c] = phi[(t.next, c)];
            }
            // Without zero entries the loops need no test (and vectorise).
            let dense = fs.iter().all(|&f| f != 0.0);
            for c2 in 0..k {
                let (col, x) = (
                    &mut col_slice_mut(a_mat.as_mut(), row0 + c2)[row0..row0 + k],
                    fs[c2],
                );
                if dense {
                    col.iter_mut().zip(&fs).for_each(|(a, &fc)| *a += fc * x);
                } else {
                    for (a, &fc) in col.iter_mut().zip(&fs) {
                        if fc != 0.0 {
                            *a += fc * x;
                        }
                    }
                }
            }
            for a2 in 0..N_ACTIONS {
                let p = pi[(t.next, a2)];
                if p == 0.0 {
                    continue;
                }
                for c2 in 0..k {
                    let (col, x) = (
                        &mut col_slice_mut(a_mat.as_mut(), a2 * k + c2)[row0..row0 + k],
                        fn_[c2],
                    );
                    if dense {
                        col.iter_mut()
                            .zip(&fs)
                            .for_each(|(a, &fc)| *a -= gamma * fc * p * x);
                    } else {
                        for (a, &fc) in col.iter_mut().zip(&fs) {
                            if fc != 0.0 {
                                *a -= gamma * fc * p * x;
                            }
                        }
                    }
                }
            }
            for (c, &fc) in fs.iter().enumerate() {
                if fc == 0.0 {
                    continue;
                }
                b[(row0 + c, 0)] += fc * self.r[t.next];
                if self.with_measure {
                    b[(row0 + c, 1 + t.next)] += fc;
                }
            }
        }
        (a_mat, b)
    }
}

/// LSPI from the uniform policy: evaluate, improve greedily, until the greedy policy stops
/// changing, revisits an earlier policy (a cycle), or `max_iters` improvements were made.
/// Returns the final greedy policy, its LSTDQ result (with the measure) and the number of
/// improvements.
pub fn lspi(
    data: &Dataset,
    phi: &Mat<f64>,
    r: &[f64],
    gamma: f64,
    params: &PvfParams,
) -> Result<(Policy, Lstdq, usize)> {
    let n_s = phi.nrows();
    let mut pi = Mat::from_fn(n_s, N_ACTIONS, |_, _| 1.0 / N_ACTIONS as f64);
    let mut iters = 0;
    let mut seen: Vec<Vec<usize>> = Vec::new();
    loop {
        iters += 1;
        let ev = lstdq(data, phi, &pi, r, gamma, params.ridge, params.rcond, false)?;
        let next = policy::greedy(&ev.q);
        let acts: Vec<usize> = (0..n_s)
            .map(|s| policy::argmax((0..N_ACTIONS).map(|a| next[(s, a)])))
            .collect();
        let repeat = seen.contains(&acts);
        seen.push(acts);
        pi = next;
        if repeat || iters >= params.max_iters {
            break;
        }
    }
    // The policy acted with, evaluated once more with the measure.
    let ev = lstdq(data, phi, &pi, r, gamma, params.ridge, params.rcond, true)?;
    Ok((pi, ev, iters))
}

impl Learner for PvfLearner {
    fn train(&self, ctx: &Context) -> Result<Box<dyn Representation>> {
        // A dataset with fewer states than `k` gives one feature per dataset state.
        let k = self.params.k.min(ctx.data.states.len());
        let (phi, eigenvalues) = laplacian_features(ctx.data, k)?;
        Ok(Box::new(PvfRep::new(phi, eigenvalues, self.params.clone())))
    }
}

capabilities! {
    PvfRep: native, features;
    fn diagnostics(&self) -> Vec<(String, f64)> {
        vec![
            ("lambda_1".into(), self.eigenvalues[0]),
            ("lambda_k".into(), *self.eigenvalues.last().expect("k >= 1")),
        ]
    }
}

impl StateFeatures for PvfRep {
    fn phi(&self) -> &Mat<f64> {
        &self.phi
    }
}

impl Prepared for PvfRep {
    /// LSPI on the dataset (module doc), computed once per task for every seed (module doc).
    fn infer(&self, task: &Task, ctx: &Context) -> Result<Inferred> {
        let key = self.task_key(task, ctx.gamma, ctx.data.fingerprint());
        let (pi, measure) = SHARED.0.get_or(key, || {
            let (pi, ev, _) = lspi(ctx.data, &self.phi, &task.reward, ctx.gamma, &self.params)?;
            Ok((pi, ev.measure))
        })?;
        let mut out = Inferred::new(pi, self.phi.ncols() * N_ACTIONS);
        if let Some(m) = measure {
            out = out.with_measure(m);
        }
        Ok(out)
    }
    /// The better (by accuracy on the true dynamics, at the lab's discount) of
    /// [`crate::ceiling::QProjection`] over the features and the best LSPI iterate
    /// ([`ceiling_candidates`]).
    /// Computed once per task for every seed (module doc).
    fn ceiling(&self, task: &Task, ctx: &Context, _: &Inferred) -> Option<Result<Policy>> {
        let key = self.task_key(task, ctx.gamma, ctx.env.fingerprint());
        Some(SHARED.1.get_or(key, || {
            self.ceiling_candidates(task, ctx).map(|c| c.best().1)
        }))
    }
}

/// How many LSPI iterates the ceiling examines (at least the row's `max_iters`).
pub const CEILING_LSPI_ITERS: usize = 10;

/// PVF's ceiling candidates with their accuracies.
pub struct PvfCeiling {
    /// Greedy (uniform over ties) on the projection of `Q*` onto the features' span.
    pub projected: (f64, Policy),
    /// The LSPI iterate (1-based) with the highest accuracy, its accuracy and policy.
    pub lspi: (usize, f64, Policy),
}

impl PvfCeiling {
    /// `("projected-q*" | "lspi", policy)`, the higher-scoring (projected on ties).
    pub fn best(self) -> (&'static str, Policy) {
        if self.projected.0 >= self.lspi.1 {
            ("projected-q*", self.projected.1)
        } else {
            ("lspi", self.lspi.2)
        }
    }
}

impl PvfRep {
    pub fn new(phi: Mat<f64>, eigenvalues: Vec<f64>, params: PvfParams) -> PvfRep {
        let mut h = std::hash::DefaultHasher::new();
        (phi.nrows(), phi.ncols(), params.max_iters).hash(&mut h);
        (params.ridge.to_bits(), params.rcond.to_bits()).hash(&mut h);
        for j in 0..phi.ncols() {
            for &x in phi.col(j).iter() {
                x.to_bits().hash(&mut h);
            }
        }
        PvfRep {
            phi,
            eigenvalues,
            params,
            q_projection: OnceLock::new(),
            key: h.finish(),
        }
    }

    /// The key of `task`'s result at discount `gamma` in world `world` ([`SHARED`]).
    fn task_key(&self, task: &Task, gamma: f64, world: u64) -> TaskKey {
        TaskKey {
            rep: self.key,
            reward: task.reward.iter().map(|r| r.to_bits()).collect(),
            gamma: gamma.to_bits(),
            world,
        }
    }

    /// `q_star` projected onto the span of `e_a (x) phi(s)` over `env`'s free cells
    /// ([`QProjection`]), and the policy uniform over its optimal actions; the projection is
    /// factored once, for the first map it sees (another map factors its own each time).
    fn projected_policy(&self, env: &GridWorld, q_star: &Mat<f64>) -> Result<Policy> {
        if let Some(p) = self.q_projection.get()
            && p.covers(env)
        {
            return Ok(p.policy(q_star));
        }
        let p = QProjection::new(env, &self.phi)?;
        let pi = p.policy(q_star);
        let _ = self.q_projection.set(p);
        Ok(pi)
    }

    /// The ceiling's two candidates (module doc, Ceiling): LSPI runs on the true dynamics
    /// (the full-coverage table of `ctx.env`, exact expectations) for
    /// `max(max_iters, CEILING_LSPI_ITERS)` improvements, stopping at a repeated policy; every
    /// iterate is scored, so the result bounds every iterate the row can select.
    pub fn ceiling_candidates(&self, task: &Task, ctx: &Context) -> Result<PvfCeiling> {
        let q_star = crate::exact::optimal_q(ctx.env, &task.reward, ctx.gamma)?;
        let optimal = crate::exact::optimal_actions(&q_star);
        let acc = |pi: &Policy| crate::ceiling::accuracy_on(ctx.env, pi, &optimal);
        let projected = self.projected_policy(ctx.env, &q_star)?;
        let truth = Dataset::full_coverage(ctx.env);
        let n_s = self.phi.nrows();
        let mut pi = Mat::from_fn(n_s, N_ACTIONS, |_, _| 1.0 / N_ACTIONS as f64);
        let mut seen: Vec<Vec<usize>> = Vec::new();
        let mut best: Option<(usize, f64, Policy)> = None;
        for it in 1..=self.params.max_iters.max(CEILING_LSPI_ITERS) {
            let ev = lstdq(
                &truth,
                &self.phi,
                &pi,
                &task.reward,
                ctx.gamma,
                self.params.ridge,
                self.params.rcond,
                false,
            )?;
            let next = policy::greedy(&ev.q);
            let a = acc(&next);
            if best.as_ref().is_none_or(|b| a > b.1) {
                best = Some((it, a, next.clone()));
            }
            let acts: Vec<usize> = (0..n_s)
                .map(|s| policy::argmax((0..N_ACTIONS).map(|a| next[(s, a)])))
                .collect();
            if seen.contains(&acts) {
                break;
            }
            seen.push(acts);
            pi = next;
        }
        Ok(PvfCeiling {
            projected: (acc(&projected), projected),
            lspi: best.expect("at least one iterate"),
        })
    }
}
