//! PSM: proto successor measures, learned (Agarwal et al. 2024, arXiv 2411.19418; the
//! discrete, url_benchmark-style agent of `facebookresearch/controllable_agent`).
//!
//! # Model (tabular parameterisation — our choice for one-hot states)
//!
//! `M_z(s, a, s+) = phi(s, a, s+)^T w(z) + b(s, a, s+)` over free `(s, a)` rows and free `s+`
//! columns (`68*5*68 = 23,120` entries), with `phi` a table (`23,120 x d`), `b` a table and
//! `w(z)` a vector per code. The codebook has `codes` (`K`) deterministic random policies:
//! code `z` is a random 16-bit integer and `pi_z(s)` is a uniformly random action from an RNG
//! seeded with `(z, s)` (`rng::derive_seed(z, "psm/<s>")`).
//!
//! # Loss (the reference's, full batch: every dataset transition `i`, every next state `j`)
//!
//! `L = mean_z [ 0.5 mean_i sum_j rho(j) (M_z(i, j) - gamma Mbar_z(s'_i pi_z(s'_i), j))^2
//!              - (1 - gamma) mean_i M_z(i, s'_i) ]`,
//!
//! the reference's `0.5 mean_{i != j} (M_ij - gamma target_ij)^2 - (1 - gamma) mean_i M_ii` in
//! expectation (`s+ ~ rho`, the dataset's next-state marginal). `Mbar` is the target.
//! [`psm_loss`] computes it and its gradients (gradchecked in `tests/sm_families.rs`).
//!
//! # Training (how the loss is minimised)
//!
//! For a one-hot, full-batch problem the loss has a closed-form minimiser, reached in two steps:
//! 1. Targets: for each code, the loss's fixed point with a free table,
//!    `Y_z(i, j) = gamma Y_z(s'_i pi_z(s'_i), j) + (1 - gamma) 1[j = s'_i] / rho(j)`, is computed
//!    on the dataset's transition table by applying this Bellman target `2^12` times (by
//!    doubling, [`code_fixed_point`]; `gamma^4096 < 1e-17`).
//! 2. Fit: the squared term at a fixed target is a `rho`-weighted rank-`d` affine regression
//!    of the `K` tables around a centre `b` (below; the mean table for `CodeMean`), solved by a
//!    thin SVD (weighted PCA of the deviations from `b`): `phi` the top-`d` weighted principal
//!    directions, `w(z)` whitened code coordinates
//!    (`mean_z w w^T = I`, so `mean_z ||w(z)||^2 = d`).
//!
//! With `K <= d` (`K <= d + 1` when centred at the mean) this is exact: every code's measure
//! is reproduced (tested: error < 1e-6) and the gradient of the loss at the tables vanishes
//! (tested). With `K > d + 1` it is the best rank-`d` fit (quick `K = 128`: mean codebook
//! error 0.47; default `K = 512`: 0.62). `steps > 0` adds full-batch Adam steps on
//! [`psm_loss`] with Polyak target tables (`tau`; the shared TD trainer over tables,
//! [`crate::numerics::td::Tables`]) from there (default 0: the targets of step 1 are already
//! the loss's fixed point per code). Its training cost per seed is in each run's `cost.csv`.
//!
//! Why not Adam from a random start: targets that move by `tau` per step perform about
//! `tau * steps` Bellman backups (20 at `tau = 0.01` and 2000 steps) against a horizon of
//! `1 / (1 - gamma) = 100`, so the fitted measures hold about `1 - 0.99^20` of their mass.
//!
//! # Successor-measure convention
//!
//! The fixed point is `M_z(s, a, s+) rho(s+) = (1 - gamma) M^{pi_z}(s, a, s+)` (`M` as in the
//! [measure convention](crate::exact#measure-convention)), so the predicted measure is
//! `M_hat = rho(s+) M_z / (1 - gamma)`; its rows sum to `1 / (1 - gamma)` (tested).
//!
//! # Inference (native and `ff`'s start point)
//!
//! `max_w mean_{(s,a)} sum_{s+} M_hat_w(s, a, s+) r(s+)` (the mean predicted `Q` over free
//! states and first actions; linear in `w`, with the `rho(s+) / (1 - gamma)` factor) subject to
//! `phi w + b >= -eps` and `||w|| <= R`, then `Q = M_hat_w* r` and the greedy policy.
//! `eps = 1e-6 + max(0, -b)` (so `w = 0`, the mean code, is strictly feasible; the codes'
//! measures have many exact zeros, which makes the program degenerate at `eps = 0`);
//! `R = max_z ||w(z)||` (every code lies in the ball). An exact presolve leaves out every entry
//! that holds for all `w` in the ball, `R ||phi_r|| <= b_r + eps_r` (Cauchy-Schwarz; this
//! includes `phi_r = 0`). With the code-mean centre it removed the entries no code reaches
//! (75% at `K = 128`); with the code-blind centre it removes nothing on the four-room (all
//! 23,120 entries stay, `examples/psm_lp_probe.rs`). Solved by row generation
//! ([`crate::numerics::lp`], [`PSM_ROWGEN`]): first the 512 rows most violated at the ball's
//! maximiser of the objective, then up to 256 violated rows per round, and in the first 5
//! rounds rows with residual above 0.1 are dropped from the working set, so it stays near the
//! few rows that bind; the full program gives the same optimum (tested).
//!
//! Two facts keep the program small: every row is an exact 5-fold duplicate (`M(s, a, s+)`
//! depends on `(s, a)` only through the next state `s'`, and each free cell is the next state
//! of exactly 5 pairs), so row generation takes one row per duplicate class per round
//! ([`PsmRep::lp_class`], [`lp::solve_rowgen_grouped`]; the stopping rule still checks every
//! row); and each round goes to a dense primal-dual interior point on the `50 x 50` normal
//! equations ([`lp::solve_dense`]), clarabel being the fallback when it does not converge (e.g.
//! with the ball active). The full program gives the same optimum (tested). The cost of the
//! sub-solver settings is measured side by side by `examples/psm_lp_profile.rs` and, per
//! task, in `results/inference_cost.csv`.
//!
//! State features (for `sf`/`rl`): `phi_state(s+) = U_d Sigma_d`, the top-`d` left singular
//! vectors (scaled) of the `68 x (340 (d + 1))` matrix whose row `s+` lists `phi(., ., s+)`
//! and `b(., ., s+)`; zero rows on walls.
//!
//! # The centre `b` (measured; `PsmParams::centre`)
//!
//! The LP's feasible set `{phi w + b >= 0}` is a small neighbourhood of the centre `b`: the
//! program's optimum sits at `||w*||` of order 1 while the codes' norms are about `sqrt(d)`, so
//! the acting policy is close to greedy on `Q_b = M_b r`, tilted near the rewarded cells. Which
//! centre therefore decides the row:
//! * `CodeMean` (plain affine PCA): `b` is the mean of random deterministic policies' measures.
//!   Such policies get trapped (stay actions, 2-cycles), so from far cells no code, and not their
//!   mean, puts mass on a goal: `Q_b` is about 0 there and goal accuracy collapses
//!   (`results/ablations.md`, `psm_centre`).
//! * `CodeBlind` (default): the fixed point of the reference's bootstrapped loss with a
//!   code-independent model (`d = 0`) is the measure of the code-averaged policy
//!   `pibar(a|s) = Pr_z[pi_z(s) = a]` (about uniform for uniformly random codes), because `M^pi`
//!   is not linear in `pi` (`E_z M^{pi_z} != M^{E_z pi_z}`). We centre there
//!   ([`code_blind_table`]) and take `phi`, `w` as the top-`d` weighted principal directions of
//!   the codes' deviations from it (no re-centring); `results/ablations.md` has both centres
//!   on the table seeds. The reference network
//!   reaching this code-blind solution is a conjecture (no reference run could be inspected),
//!   and the exact projected TD iteration through the rank-`d` model diverged in an independent
//!   re-creation, so we compute the fixed point directly.
//!
//! The program never exploits the state-only relaxation here: the fraction of `(s, a)` whose
//! predicted `Q` exceeds `Q*` is recorded per row (`overshoot_frac`), with the LP's predicted
//! over optimal mean `Q` (`pred_return_ratio`) and the accuracy of greedy on `b` alone
//! (`psm_centre_acc` in the diagnostics). The LP and read-out are guarded by a test: over the
//! affine span of the 68 exact optimal goal measures (`d = 50`) the same program scores 1.0.
//!
//! # Unseen pairs (partial, counted, possibly stochastic datasets)
//!
//! On a state-complete dataset ([`crate::data::Dataset::is_state_complete`]: every action of
//! every dataset state seen, one successor each, inside the dataset's states) the fit is the
//! one above. On any other dataset PSM uses the dataset's empirical model and nothing else:
//! * States: `S_D`, every state that is a source or a successor of some transition (the
//!   tables' rows are `S_D x A`, their columns `S_D`); `A(s)` the seen actions of `s`.
//! * Model: `p_hat(s' | s, a) = c(s, a, s') / n(s, a)` on seen pairs; an unseen pair has no
//!   successor row.
//! * Codes act only among seen actions: `pi_z(s) = A(s)[h(z, s) mod |A(s)|]` with
//!   `h = derive_seed(z, "psm/<s>")` (equal to `pi_z(s)` above when `A(s)` is every action). A
//!   state with `A(s)` empty (reached only as a successor) has no outgoing row: the model is
//!   sub-stochastic and the measure stops there.
//! * Each code's table is its exact fixed point on that model, `P_z(s, t) = p_hat(t | s,
//!   pi_z(s))` (zero row where `A(s)` is empty):
//!   `Y_z(s, a, j) = (1 - gamma) / rho(j) sum_{s'} p_hat(s' | s, a) [(I - gamma P_z)^{-1}](s', j)`
//!   on seen pairs, `Y_z(s, a, .) = 0` on unseen ones, and `Y = 0` on columns with
//!   `rho(j) = 0` (no transition reaches `j`, so no measure does). With one successor per pair
//!   this is the doubling fixed point above.
//! * The code-blind centre is the same formula with `P_pibar = mean_z P_z`.
//! * The affine fit weights entry `(s, a, j)` by `n(s, a) rho(j)` (the squared term of the loss
//!   over the dataset's transitions at a fixed target: a pair seen `n` times counts `n` times),
//!   so an unseen pair has weight 0, `phi = 0` and `b = 0`: it is never a row of the inference
//!   program (the presolve drops `phi_r = 0`) and its predicted measure is 0.
//! * Read-out: `Q(s, a) = M_hat_w(s, a) r` on seen pairs; the greedy policy of a state with a
//!   seen action chooses among `A(s)` only (unseen actions get `Q = -inf` before the argmax);
//!   a state without seen actions (not in the data, or reached only as a successor) keeps its
//!   zero row and takes action 0 (the argmax of a zero row).
//! * The reported loss is the loss above as a mean over the dataset's transitions (each
//!   `(s, a, s')` with its count), the target of a successor without seen actions being 0.
//! * `steps > 0` (Adam on the loss) is not implemented on these datasets (the gradient path
//!   reads the state-major table): training fails with a "not implemented" error.
//!
//! # Ceiling (an exact-learning limit)
//!
//! The best valid occupancy inside the learned affine span, on the true dynamics
//! ([`crate::ceiling::span_occupancy_policy`]): PSM's program with the learned constraints
//! `phi w + b >= -eps` (and the ball) replaced by the true ones, the flow equations with
//! `D >= 0` for every start, `N_w(s0, .)` read from the stay rows of the span
//! ([`PsmRep::ceiling_span`]). The centre (`w = 0`, the code-averaged policy's measure) is
//! feasible, so on the full-coverage table the program is never empty. It is not an upper bound
//! on the row (accuracy is not monotone in the objective). The span-free limit is the
//! `psm-exact` row (the optimum). The program has about 23,000 occupancy variables, too slow to
//! solve for every task of a run, so the tables report no PSM ceiling (—); `examples/psm_ceiling_probe.rs`
//! measures it and `tests/ceilings.rs` checks it against the row on a sample of tasks.
//!
//! # Learning curve
//!
//! PSM has no training steps (`steps = 0`), so its curve (`results/figures/curves_psm.svg`)
//! is over the resource it does consume, the codebook: closed-form fits from the first
//! `K j / 8` codes (`j = 1..8`, at least `d` codes; [`curve_codebook_sizes`]), each scored on
//! the curve subset of tasks like the TD rows' snapshots. The seven extra fits run inside
//! `train` and count in the row's `train_s`; on a state-complete dataset they come from the
//! whole codebook's SVD (`CentredTable::prefix_fit`: a prefix centred at its own centre is a
//! rank-one update of the whole table's first columns, so its SVD is that of a small
//! `(K + 1) x k` core), equal to a direct fit of the prefix up to rounding.
//!
//! # Deviations
//!
//! * Tabular `phi`, `b`, `w` instead of networks (exact for one-hot states, full batch), and
//!   the loss minimised in closed form (fixed-point targets + weighted affine PCA) instead of
//!   by SGD; `w(z)` whitened, not on the sphere of radius `sqrt(d)`.
//! * A fixed codebook of `K` codes instead of a fresh 16-bit code per sample.
//! * The published inference is gradient descent-ascent; we solve the program exactly by row
//!   generation, each round first with the dense interior point ([`lp::solve_dense`]) and with
//!   clarabel where that does not converge, with a norm ball of radius `max_z ||w(z)||` on `w`
//!   (a second-order cone).
use crate::contract::Inferred;
use crate::contract::capabilities;
use crate::contract::{Context, LatentPolicies, Learner, Prepared, Representation, StateFeatures};
use crate::data::{Dataset, StateTable};
use crate::env::N_ACTIONS;
use crate::error::{Error, Result};
use crate::numerics::lp::{self, Program, RowGen, SubSolver, WBound};
use crate::numerics::td::{Table, Tables, TdConfig, train};
use crate::params::{self as check, ParamError, ParamGuard};
use crate::policy::{self, Policy};
use crate::rng::{derive_seed, rng};
use crate::tasks::Task;
use faer::linalg::solvers::Solve;
use faer::{Mat, MatRef};
use rand::RngExt;

/// PSM hyper-parameters. Defaults: `d = 50`, `codes = 512`, `steps = 0`, `lr = 1e-4`,
/// `tau = 0.01`.
///
/// * `d`: dimension of `w` (the paper's 50);
/// * `codes`: codebook size `K` (random deterministic policies);
/// * `steps`: full-batch Adam steps on the reference loss after the closed-form start;
/// * `lr`, `tau`: Adam learning rate and Polyak rate of the target tables for those steps.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PsmParams {
    pub d: usize,
    pub codes: usize,
    pub steps: usize,
    pub lr: f64,
    pub tau: f64,
    /// Where the affine family `phi w + b` is centred (module doc).
    pub centre: PsmCentre,
}

/// The centre `b` of the fitted affine family.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PsmCentre {
    /// The mean of the codes' fixed-point tables (plain affine PCA).
    CodeMean,
    /// The code-blind fixed point of the reference's bootstrapped loss: the measure of the
    /// code-averaged policy `pibar(a|s) = Pr_z[pi_z(s) = a]` (module doc).
    CodeBlind,
}

impl Default for PsmParams {
    fn default() -> Self {
        PsmParams {
            d: 50,
            codes: 512,
            steps: 0,
            lr: 1e-4,
            tau: 0.01,
            centre: PsmCentre::CodeBlind,
        }
    }
}

/// Largest codebook `psm.codes` accepts (each code keeps a fixed-point table of
/// `5 S_free^2` values while fitting).
pub const MAX_CODES: usize = 4096;

/// Largest memory the codes' fixed-point tables may take (bytes).
const MAX_TABLE_BYTES: f64 = 4e9;

impl ParamGuard for PsmParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        check::size("codes", self.codes, 2, MAX_CODES)?;
        if self.d > self.codes {
            // K codes span at most K directions: a larger d adds only zero columns to the
            // inference program.
            return Err(ParamError::invalid(
                "d",
                format!(
                    "d = {} is above the number of codes ({}), which span at most that many \
                     directions; use d <= codes",
                    self.d, self.codes
                ),
            ));
        }
        check::size("d", self.d, 1, MAX_CODES)?;
        check::positive("lr", self.lr)?;
        check::step("tau", self.tau)
    }
}

/// The learned-PSM learner.
#[derive(Clone, Debug)]
pub struct PsmLearner {
    params: PsmParams,
}

impl crate::profile::FromParams for PsmLearner {
    type Params = PsmParams;
    fn from_checked(params: PsmParams) -> Self {
        PsmLearner { params }
    }
}

/// The trained basis.
pub struct PsmRep {
    pub free: Vec<usize>,
    /// `(68*5*68) x d`, row `(i*A + a) * 68 + j` for free indices `i`, `j`.
    pub phi: Mat<f64>,
    pub b: Vec<f64>,
    /// Next-state marginal of the dataset over free states.
    pub rho: Vec<f64>,
    pub gamma: f64,
    pub d: usize,
    pub state_features: Mat<f64>,
    /// The reference loss at the returned tables (targets = the tables themselves).
    pub final_loss: f64,
    pub n_states: usize,
    /// The largest entry of `row_slack`.
    pub slack: f64,
    /// Per-entry slack `eps = SLACK_FLOOR + max(0, -b)` (so `w = 0` is feasible).
    pub row_slack: Vec<f64>,
    /// `max(0, -min_z min (phi w(z) + b))`: how far the codes' own reconstructions dip below 0.
    pub code_violation: f64,
    /// Entries with a non-zero `phi` row (the inference program's rows) and their `phi` rows.
    pub lp_rows: Vec<usize>,
    pub lp_g: Mat<f64>,
    /// Codebook codes `z` (16-bit integers) and their weights `w(z)` (`K x d`).
    pub codes: Vec<u64>,
    pub code_w: Mat<f64>,
    /// Radius of the inference ball: the largest code norm `max_z ||w(z)||`.
    pub radius: f64,
    /// Classes of duplicate program rows (`lp_class[i]` for row `i` of `lp_g`): equal `phi`
    /// rows and offsets up to `1e-9`. Row generation takes one row per class and round.
    pub lp_class: Vec<usize>,
    /// Fits from the first `k` codes of the codebook ([`curve_codebook_sizes`]), for the
    /// learning curve over the codebook size.
    pub checkpoints: Vec<(usize, PsmRep)>,
    /// The unseen `(state, action)` pairs of the states with a seen action: the read-out's
    /// greedy policy never takes them (empty on a state-complete dataset).
    pub unseen: Vec<(usize, usize)>,
}

/// Smallest slack of the nonnegativity constraint (keeps the program strictly feasible: the
/// codes' measures have many exact zeros, which makes the program degenerate at zero slack).
pub const SLACK_FLOOR: f64 = 1e-6;

/// Row-generation settings of the inference program.
pub const PSM_ROWGEN: RowGen = RowGen {
    initial: 512,
    batch: 256,
    tol: 1e-7,
    max_rounds: 200,
    drop_rounds: 5,
    drop_above: 0.1,
    solver: SubSolver::Dense,
};

/// `pi_z(s)` of codebook code `z`.
pub fn code_action(z: u64, s: usize) -> usize {
    (derive_seed(z, &format!("psm/{s}")) % N_ACTIONS as u64) as usize
}

/// The deterministic policy `pi_z` over all `n_states` cells (walls get action 0).
pub fn code_policy(z: u64, n_states: usize, free: &[usize]) -> Policy {
    let mut acts = vec![0; n_states];
    for &s in free {
        acts[s] = code_action(z, s);
    }
    policy::from_actions(&acts)
}

/// The loss (module doc) for codes with weights `w` (`K x d`) and its semi-gradients w.r.t.
/// `phi`, `b` and `w` (the target `phi_t w_t + b_t` is held fixed, as target networks are).
/// `next_row[z][i]` is the row index of `(s'_i, pi_z(s'_i))`, `next_col[i]` the free index of
/// `s'_i`; `phi_t`, `b_t`, `w_t` are the target tables.
#[allow(clippy::too_many_arguments)]
pub fn psm_loss(
    phi: &Mat<f64>,
    b: &[f64],
    w: &Mat<f64>,
    w_t: &Mat<f64>,
    phi_t: &Mat<f64>,
    b_t: &[f64],
    next_col: &[usize],
    next_row: &[Vec<usize>],
    rho_free: &[f64],
    gamma: f64,
) -> (f64, Mat<f64>, Vec<f64>, Mat<f64>) {
    let nf = rho_free.len();
    let n_rows = phi.nrows() / nf;
    let k = w.nrows();
    let m = phi * w.transpose(); // (rows*nf) x K
    let mt = phi_t * w_t.transpose();
    let mut g = Mat::<f64>::zeros(m.nrows(), k);
    let mut loss = 0.0;
    let scale = 1.0 / (n_rows as f64 * k as f64);
    for z in 0..k {
        for i in 0..n_rows {
            let ti = next_row[z][i];
            for j in 0..nf {
                let idx = i * nf + j;
                let val = m[(idx, z)] + b[idx];
                let tv = mt[(ti * nf + j, z)] + b_t[ti * nf + j];
                let r = val - gamma * tv;
                loss += 0.5 * scale * rho_free[j] * r * r;
                g[(idx, z)] += scale * rho_free[j] * r;
            }
            let idx = i * nf + next_col[i];
            loss -= (1.0 - gamma) * scale * (m[(idx, z)] + b[idx]);
            g[(idx, z)] -= (1.0 - gamma) * scale;
        }
    }
    let dphi = &g * w;
    let db: Vec<f64> = (0..g.nrows())
        .map(|r| (0..k).map(|z| g[(r, z)]).sum())
        .collect();
    let dw = g.transpose() * phi;
    (loss, dphi, db, dw)
}

/// The tabular fixed point of the loss for one code: `Y(i, j) = (1 - gamma) N(i, j) / rho(j)`
/// with `N(i, .) = e_{s'_i} + gamma N(next(i), .)` (`next` = `next_row` of the code), i.e.
/// the Bellman target applied `2^12 = 4096` times (by doubling: `N_{2k}(i) = N_k(i) +
/// gamma^k N_k(next^k(i))`, `gamma^4096 < 1e-17`). Returned as a vector over `i * nf + j`.
pub fn code_fixed_point(
    next_col: &[usize],
    next: &[usize],
    rho_free: &[f64],
    gamma: f64,
) -> Vec<f64> {
    let nf = rho_free.len();
    let n_rows = next_col.len();
    let mut n = vec![0.0; n_rows * nf];
    for i in 0..n_rows {
        n[i * nf + next_col[i]] = 1.0;
    }
    let mut f = next.to_vec();
    let mut g = gamma;
    for _ in 0..12 {
        let mut out = n.clone();
        for i in 0..n_rows {
            let (o, src) = (i * nf, f[i] * nf);
            for j in 0..nf {
                out[o + j] += g * n[src + j];
            }
        }
        n = out;
        f = f.iter().map(|&x| f[x]).collect();
        g *= g;
    }
    for i in 0..n_rows {
        for j in 0..nf {
            n[i * nf + j] *= (1.0 - gamma) / rho_free[j];
        }
    }
    n
}

/// The `rho`-weighted affine principal subspace of the code tables: with
/// `X(idx, z) = sqrt(rho_j) Y_z(idx)`, `mu` its mean over codes and `X - mu 1^T = U S V^T`,
/// `b = mu / sqrt(rho)`, `phi = diag(1/sqrt(rho)) U_d S_d / sqrt(K)`, `w(z) = sqrt(K) V_d(z, .)`
/// (whitened codes: `mean_z w w^T = I`, so `mean_z ||w(z)||^2 = d`). This minimises the squared
/// term of the loss at a fixed target. Columns beyond the table's numerical rank (singular
/// values at most [`RANK_TOL`] times the largest) are zero; a `d` above a rank that the map
/// (not the codebook's size) limits is an error naming `psm.d` ([`affine_pca_weighted`]).
pub fn affine_pca(
    y: &[Vec<f64>],
    rho_free: &[f64],
    d: usize,
    centre: Option<Vec<f64>>,
) -> Result<(Mat<f64>, Vec<f64>, Mat<f64>)> {
    affine_pca_weighted(y, rho_free, d, centre, None)
}

/// Relative size below which a singular value of the centred code table is rounding, not a
/// direction (the table's entries are exact to about `1e-15` relative).
pub const RANK_TOL: f64 = 1e-9;

/// The number of singular values (sorted, largest first) above `RANK_TOL` times the largest.
fn numerical_rank(sv: impl Iterator<Item = f64>) -> usize {
    let mut sv = sv.peekable();
    let Some(&top) = sv.peek() else { return 0 };
    sv.take_while(|&s| s > RANK_TOL * top).count()
}

/// [`affine_pca`] with entry `(row, j)` weighted by `row_w[row] rho(j)` instead of `rho(j)`
/// (`None`: every row weight 1, the same arithmetic as [`affine_pca`]). An entry of weight 0
/// gets `phi = 0` (no direction is fitted there; its offset is the centre's).
pub fn affine_pca_weighted(
    y: &[Vec<f64>],
    rho_free: &[f64],
    d: usize,
    centre: Option<Vec<f64>>,
    row_w: Option<&[f64]>,
) -> Result<(Mat<f64>, Vec<f64>, Mat<f64>)> {
    let table = CentredTable::new(y, rho_free, centre, row_w);
    let svd = table.svd()?;
    fit_from_svd(
        svd.u.as_ref(),
        &svd.s,
        svd.v.as_ref(),
        table.mu,
        &table.sq,
        d,
    )
}

/// The fit of [`affine_pca_weighted`] from the SVD of its centred table (centre `mu`, entry
/// weights `sq`): `u` the leading left singular vectors (at least `min(d, rank)` columns), `s`
/// all the singular values, `v` the right singular vectors (one row per code).
fn fit_from_svd(
    u: MatRef<'_, f64>,
    s: &[f64],
    v: MatRef<'_, f64>,
    mu: Vec<f64>,
    sq: &[f64],
    d: usize,
) -> Result<(Mat<f64>, Vec<f64>, Mat<f64>)> {
    let (n_par, k) = (u.nrows(), v.nrows());
    // The thin SVD has min(rows, K) singular values: a tiny map can have fewer than d.
    // Directions beyond the table's numerical rank are rounding: they are left out (zero
    // columns), like those beyond the codebook's size. Where the map, not the codebook,
    // limits the rank (the codes could span `K - 1` or `K` directions), a `d` above it is an error.
    let rank = numerical_rank(s.iter().copied());
    let r = d.min(k).min(s.len()).min(rank);
    if d > rank && rank + 1 < k.min(s.len()) {
        return Err(ParamError::invalid(
            "d",
            format!(
                "d = {d} exceeds the rank {rank} that the {k} codes' centred measures span on \
                 this map (singular values below {RANK_TOL:e} of the largest are rounding): at \
                 most {rank} directions can be fitted; use d <= {rank}"
            ),
        )
        .into());
    }
    let kf = k as f64;
    let phi = Mat::from_fn(n_par, d, |idx, c| {
        if c < r && sq[idx] > 0.0 {
            u[(idx, c)] * s[c] / (kf.sqrt() * sq[idx])
        } else {
            0.0
        }
    });
    let w = Mat::from_fn(k, d, |z, c| if c < r { kf.sqrt() * v[(z, c)] } else { 0.0 });
    Ok((phi, mu, w))
}

/// The mean of the code tables `y`, entry by entry.
fn code_mean(y: &[Vec<f64>]) -> Vec<f64> {
    (0..y[0].len())
        .map(|idx| y.iter().map(|c| c[idx]).sum::<f64>() / y.len() as f64)
        .collect()
}

/// `X(idx, z) = sq(idx) (Y_z(idx) - mu(idx))`, `sq(idx) = sqrt(row_w(row) rho(j))`: the
/// weighted, centred code table of [`affine_pca_weighted`].
struct CentredTable {
    x: Mat<f64>,
    mu: Vec<f64>,
    sq: Vec<f64>,
}

/// The whole codebook's fit `(phi, b, w)` with its centred table (centre and weights) and
/// that table's SVD, from which the prefixes are fitted.
struct WholeFit {
    fit: (Mat<f64>, Vec<f64>, Mat<f64>),
    table: CentredTable,
    svd: ThinSvd,
}

/// A thin SVD `X = U diag(s) V^T`.
struct ThinSvd {
    u: Mat<f64>,
    s: Vec<f64>,
    v: Mat<f64>,
}

impl CentredTable {
    fn new(
        y: &[Vec<f64>],
        rho_free: &[f64],
        centre: Option<Vec<f64>>,
        row_w: Option<&[f64]>,
    ) -> CentredTable {
        let k = y.len();
        let n_par = y[0].len();
        let nf = rho_free.len();
        let sq: Vec<f64> = (0..n_par)
            .map(|idx| match row_w {
                None => rho_free[idx % nf].sqrt(),
                Some(w) => (w[idx / nf] * rho_free[idx % nf]).sqrt(),
            })
            .collect();
        let mu: Vec<f64> = centre.unwrap_or_else(|| code_mean(y));
        let x = Mat::from_fn(n_par, k, |idx, z| sq[idx] * (y[z][idx] - mu[idx]));
        CentredTable { x, mu, sq }
    }

    fn svd(&self) -> Result<ThinSvd> {
        let svd = self
            .x
            .thin_svd()
            .map_err(|e| Error::Failed(format!("psm: svd: {e:?}")))?;
        Ok(ThinSvd {
            u: svd.U().to_owned(),
            s: svd.S().column_vector().iter().copied().collect(),
            v: svd.V().to_owned(),
        })
    }

    /// The fit of the first `k` codes centred at `mu_k` (weights as this table's), from this
    /// table's SVD `X = U S V^T` (all codes, centred at `mu`) instead of a new SVD of the
    /// `n_par x k` table: `X_k = X[:, ..k] + u 1^T` with `u = sq (mu - mu_k)`; writing
    /// `u = U U^T u + nu q` (`q` a unit vector orthogonal to `U`),
    /// `X_k = [U q] C`, `C = [S V_k^T + (U^T u) 1^T; nu 1^T]` (`(K + 1) x k`), and the SVD
    /// `C = P S' Q^T` gives `X_k = ([U q] P) S' Q^T`, the SVD of `X_k` up to rounding.
    fn prefix_fit(
        &self,
        svd: &ThinSvd,
        k: usize,
        mu_k: Vec<f64>,
        d: usize,
    ) -> Result<(Mat<f64>, Vec<f64>, Mat<f64>)> {
        let n_par = self.sq.len();
        let r = svd.s.len();
        let du: Vec<f64> = (0..n_par)
            .map(|i| self.sq[i] * (self.mu[i] - mu_k[i]))
            .collect();
        let du_col = faer::Col::from_fn(n_par, |i| du[i]);
        let proj = svd.u.transpose() * &du_col;
        let resid = &du_col - &svd.u * &proj;
        let nu = resid.norm_l2();
        let extra = nu > 0.0;
        let c = Mat::from_fn(r + usize::from(extra), k, |i, z| {
            if i < r {
                svd.s[i] * svd.v[(z, i)] + proj[i]
            } else {
                nu
            }
        });
        let small = c
            .thin_svd()
            .map_err(|e| Error::Failed(format!("psm: svd: {e:?}")))?;
        let s: Vec<f64> = small.S().column_vector().iter().copied().collect();
        let cols = d.min(s.len());
        let p = small.U();
        let mut u = &svd.u * p.subrows(0, r).subcols(0, cols);
        if extra {
            for c2 in 0..cols {
                let w = p[(r, c2)] / nu;
                for i in 0..n_par {
                    u[(i, c2)] += w * resid[i];
                }
            }
        }
        fit_from_svd(u.as_ref(), &s, small.V(), mu_k, &self.sq, d)
    }
}

/// The code-blind fixed point of the loss (`d = 0`: a model that ignores the code), in the
/// tables' units: `Y(i, j) = (1 - gamma) N(i, j) / rho(j)` with `N(i, .)` the row of
/// `(I - gamma P_pibar)^{-1}` at the successor of row `i`, `P_pibar` the dataset's
/// state-to-state table under `pibar(a|s) = Pr_z[pi_z(s) = a]` over the codebook.
pub fn code_blind_table(
    next_col: &[usize],
    next_row: &[Vec<usize>],
    rho_free: &[f64],
    gamma: f64,
) -> Result<Vec<f64>> {
    let nf = rho_free.len();
    let k = next_row.len() as f64;
    // P_pibar(s, t): code z acts pi_z(s) at free state s, read off the rows whose successor
    // is s (action 0, stay, is one: its successor is s itself).
    let arrive: Vec<usize> = (0..nf)
        .map(|s| {
            (0..next_col.len())
                .find(|&i| next_col[i] == s)
                .ok_or_else(|| Error::Failed(format!("psm: free state {s} is never reached")))
        })
        .collect::<Result<_>>()?;
    let mut p = Mat::<f64>::zeros(nf, nf);
    for rows in next_row {
        for s in 0..nf {
            let a = rows[arrive[s]] % N_ACTIONS;
            p[(s, next_col[s * N_ACTIONS + a])] += 1.0 / k;
        }
    }
    let inv = resolvent(&p, gamma, "the code-averaged policy's measure")?;
    let mut y = vec![0.0; next_col.len() * nf];
    for (i, &c) in next_col.iter().enumerate() {
        for j in 0..nf {
            y[i * nf + j] = (1.0 - gamma) * inv[(c, j)] / rho_free[j];
        }
    }
    Ok(y)
}

/// `(I - gamma P)^{-1}` of a state-to-state table `P`; fails ("psm: <what> is singular") when
/// an entry is not finite.
fn resolvent(p: &Mat<f64>, gamma: f64, what: &str) -> Result<Mat<f64>> {
    let nf = p.nrows();
    let sys = Mat::from_fn(nf, nf, |i, j| {
        (if i == j { 1.0 } else { 0.0 }) - gamma * p[(i, j)]
    });
    let inv = sys
        .partial_piv_lu()
        .solve(Mat::<f64>::identity(nf, nf).as_ref());
    if !(0..nf).all(|i| (0..nf).all(|j| inv[(i, j)].is_finite())) {
        return Err(Error::Failed(format!("psm: {what} is singular")));
    }
    Ok(inv)
}

/// `pi_z(s)` restricted to the seen actions `seen` of `s` (ascending): the
/// `(derive_seed(z, "psm/<s>") mod |seen|)`-th of them, `None` when `seen` is empty. With every
/// action seen it is [`code_action`].
pub fn code_action_among(z: u64, s: usize, seen: &[usize]) -> Option<usize> {
    if seen.is_empty() {
        return None;
    }
    Some(seen[(derive_seed(z, &format!("psm/{s}")) % seen.len() as u64) as usize])
}

/// The dataset's empirical model over `S_D`, every source or successor state (module doc,
/// "Unseen pairs"). Rows `i * A + a` and columns are indices of `free`.
struct CountedModel {
    free: Vec<usize>,
    /// The seen actions of each state of `free`.
    seen: Vec<Vec<usize>>,
    /// `p_hat(. | s, a)` per row (empty: unseen).
    p: Vec<Vec<(usize, f64)>>,
    /// `c(s, a, s')` per row.
    counts: Vec<Vec<(usize, f64)>>,
    /// `n(s, a)` per row.
    n: Vec<f64>,
    /// The dataset's next-state marginal.
    rho: Vec<f64>,
    /// Number of transitions.
    total: f64,
}

impl CountedModel {
    fn new(data: &Dataset) -> Result<CountedModel> {
        if data.is_empty() {
            return Err(Error::Failed("psm: the dataset holds no transition".into()));
        }
        let mut on = vec![false; data.n_states];
        for t in &data.transitions {
            on[t.s] = true;
            on[t.next] = true;
        }
        let free: Vec<usize> = (0..data.n_states).filter(|&s| on[s]).collect();
        let mut index = vec![usize::MAX; data.n_states];
        for (i, &s) in free.iter().enumerate() {
            index[s] = i;
        }
        let nf = free.len();
        let (mut p, mut counts, mut n) = (
            Vec::with_capacity(nf * N_ACTIONS),
            Vec::with_capacity(nf * N_ACTIONS),
            Vec::with_capacity(nf * N_ACTIONS),
        );
        for &s in &free {
            for a in 0..N_ACTIONS {
                p.push(
                    data.p_hat(s, a)
                        .into_iter()
                        .map(|(t, q)| (index[t], q))
                        .collect(),
                );
                counts.push(
                    data.counts(s, a)
                        .iter()
                        .map(|&(t, c)| (index[t], c as f64))
                        .collect(),
                );
                n.push(data.n(s, a) as f64);
            }
        }
        let seen = free.iter().map(|&s| data.seen_actions(s)).collect();
        let mut rho = vec![0.0; nf];
        for t in &data.transitions {
            rho[index[t.next]] += 1.0 / data.len() as f64;
        }
        Ok(CountedModel {
            free,
            seen,
            p,
            counts,
            n,
            rho,
            total: data.len() as f64,
        })
    }

    /// Adds `scale P_z` to `into`, `P_z(s, t) = p_hat(t | s, acts[s])` (zero row where
    /// `acts[s]` is `None`).
    fn add_transition(&self, acts: &[Option<usize>], scale: f64, into: &mut Mat<f64>) {
        for (i, a) in acts.iter().enumerate() {
            if let Some(a) = a {
                for &(t, q) in &self.p[i * N_ACTIONS + a] {
                    into[(i, t)] += scale * q;
                }
            }
        }
    }

    /// The table `Y(s, a, j) = (1 - gamma) / rho(j) sum_{s'} p_hat(s' | s, a)
    /// [(I - gamma P)^{-1}](s', j)` (0 on unseen pairs and on columns with `rho(j) = 0`).
    fn table(&self, p: &Mat<f64>, gamma: f64) -> Result<Vec<f64>> {
        let nf = self.free.len();
        let inv = resolvent(p, gamma, "a policy's measure on the dataset's model")?;
        let mut y = vec![0.0; nf * N_ACTIONS * nf];
        for (r, succ) in self.p.iter().enumerate() {
            for &(t, q) in succ {
                for j in 0..nf {
                    y[r * nf + j] += q * inv[(t, j)];
                }
            }
            for j in 0..nf {
                y[r * nf + j] = if self.rho[j] > 0.0 {
                    (1.0 - gamma) * y[r * nf + j] / self.rho[j]
                } else {
                    0.0
                };
            }
        }
        Ok(y)
    }

    /// The loss (module doc) as a mean over the dataset's transitions, each distinct
    /// `(s, a, s')` weighted by its count; the target of a successor without seen actions is 0.
    fn loss(
        &self,
        phi: &Mat<f64>,
        b: &[f64],
        w: &Mat<f64>,
        acts: &[Vec<Option<usize>>],
        gamma: f64,
    ) -> f64 {
        let nf = self.free.len();
        let k = w.nrows();
        let m = phi * w.transpose();
        let val = |row: usize, j: usize, z: usize| m[(row * nf + j, z)] + b[row * nf + j];
        let mut loss = 0.0;
        for (z, acts_z) in acts.iter().enumerate() {
            for (row, succ) in self.counts.iter().enumerate() {
                for &(t, c) in succ {
                    let target = acts_z[t].map(|a| t * N_ACTIONS + a);
                    let mut sq = 0.0;
                    for j in 0..nf {
                        let tv = target.map_or(0.0, |tr| val(tr, j, z));
                        let r = val(row, j, z) - gamma * tv;
                        sq += self.rho[j] * r * r;
                    }
                    loss +=
                        c / (self.total * k as f64) * (0.5 * sq - (1.0 - gamma) * val(row, t, z));
                }
            }
        }
        loss
    }

    /// The unseen actions of the states with a seen action, as `(state, action)`.
    fn unseen_pairs(&self) -> Vec<(usize, usize)> {
        let mut v = Vec::new();
        for (&s, seen) in self.free.iter().zip(&self.seen) {
            if !seen.is_empty() {
                v.extend((0..N_ACTIONS).filter(|a| !seen.contains(a)).map(|a| (s, a)));
            }
        }
        v
    }
}

impl PsmLearner {
    /// The fit on the dataset's counted model (module doc, "Unseen pairs"): what [`PsmLearner::fit`]
    /// runs on a dataset that is not state-complete (public so it can be compared with the
    /// state-major fit on one that is).
    pub fn fit_counted(&self, ctx: &Context) -> Result<PsmRep> {
        let p = &self.params;
        if p.steps > 0 {
            return Err(Error::Failed(
                "psm: not implemented on this dataset: steps > 0 (Adam on the loss) needs the \
                 state-major table (every action of every dataset state seen, one successor \
                 each); use psm.steps = 0"
                    .into(),
            ));
        }
        let model = CountedModel::new(ctx.data)?;
        let nf = model.free.len();
        let mut rng = rng(ctx.seed, "psm/train");
        let codes: Vec<u64> = (0..p.codes)
            .map(|_| rng.random_range(0..65536u64))
            .collect();
        let acts: Vec<Vec<Option<usize>>> = codes
            .iter()
            .map(|&z| {
                model
                    .free
                    .iter()
                    .zip(&model.seen)
                    .map(|(&s, seen)| code_action_among(z, s, seen))
                    .collect()
            })
            .collect();
        let tables: Vec<Vec<f64>> = acts
            .iter()
            .map(|a| {
                let mut pz = Mat::<f64>::zeros(nf, nf);
                model.add_transition(a, 1.0, &mut pz);
                model.table(&pz, ctx.gamma)
            })
            .collect::<Result<_>>()?;
        let fit_first = |k: usize| -> Result<PsmRep> {
            let centre = match p.centre {
                PsmCentre::CodeMean => None,
                PsmCentre::CodeBlind => {
                    let mut pbar = Mat::<f64>::zeros(nf, nf);
                    for a in &acts[..k] {
                        model.add_transition(a, 1.0 / k as f64, &mut pbar);
                    }
                    Some(model.table(&pbar, ctx.gamma)?)
                }
            };
            let (phi, b, w) =
                affine_pca_weighted(&tables[..k], &model.rho, p.d, centre, Some(&model.n))?;
            let loss = model.loss(&phi, &b, &w, &acts[..k], ctx.gamma);
            let mut rep = PsmRep::assemble(
                model.free.clone(),
                ctx.data.n_states,
                phi,
                b,
                w,
                model.rho.clone(),
                ctx.gamma,
                codes[..k].to_vec(),
                loss,
            )?;
            rep.unseen = model.unseen_pairs();
            Ok(rep)
        };
        let checkpoints = curve_codebook_sizes(p.codes, p.d)
            .into_iter()
            .map(|k| Ok((k, fit_first(k)?)))
            .collect::<Result<Vec<_>>>()?;
        let mut rep = fit_first(p.codes)?;
        rep.checkpoints = checkpoints;
        Ok(rep)
    }
}

impl Learner for PsmLearner {
    fn train(&self, ctx: &Context) -> Result<Box<dyn Representation>> {
        Ok(Box::new(self.fit(ctx)?))
    }
}

impl PsmLearner {
    /// Trains and returns the concrete representation: the closed-form fit (module doc) on a
    /// state-complete dataset, then `steps` Adam steps on the loss; [`PsmLearner::fit_counted`]
    /// on any other.
    pub fn fit(&self, ctx: &Context) -> Result<PsmRep> {
        let p = &self.params;
        if !ctx.data.is_state_complete() {
            return self.fit_counted(ctx);
        }
        let mut codes = CodeTables::new(p, ctx)?;
        // Learning curve over the codebook size (closed-form fits only: with Adam steps the
        // returned basis is not a closed-form fit of any prefix).
        // The prefixes' fits come from the whole codebook's SVD ([`CodeTables::fit_prefix`]).
        let whole = codes.fit_all(p, ctx.gamma)?;
        let mut checkpoints = Vec::new();
        if p.steps == 0 {
            for k in curve_codebook_sizes(p.codes, p.d) {
                let (phi, b, w) = codes.fit_prefix(k, p, ctx.gamma, &whole)?;
                checkpoints.push((k, codes.rep(phi, b, w, k, ctx)?));
            }
        }
        let (phi, b, w) = whole.fit;
        codes.tables = Vec::new();
        let (phi, b, w) = if p.steps > 0 {
            codes.refine(p, ctx.gamma, phi, b, w)?
        } else {
            (phi, b, w)
        };
        let mut rep = codes.rep(phi, b, w, p.codes, ctx)?;
        rep.checkpoints = checkpoints;
        Ok(rep)
    }
}

/// The codebook on a state-complete dataset: its state-major table ([`StateTable`]: rows
/// `i * A + a` over the dataset's states, `next[i]` the successor's index, `rho` the
/// next-state marginal), the codes, each code's target rows `next_row[z][i]` (the row of
/// `(s'_i, pi_z(s'_i))`) and each code's fixed-point table ([`code_fixed_point`]).
struct CodeTables {
    table: StateTable,
    codes: Vec<u64>,
    next_row: Vec<Vec<usize>>,
    tables: Vec<Vec<f64>>,
}

impl CodeTables {
    fn new(p: &PsmParams, ctx: &Context) -> Result<CodeTables> {
        let table = StateTable::new(ctx.data)?;
        let (nf, n_rows) = (table.len(), table.next.len());
        let mut rng = rng(ctx.seed, "psm/train");
        let codes: Vec<u64> = (0..p.codes)
            .map(|_| rng.random_range(0..65536u64))
            .collect();
        let next_row: Vec<Vec<usize>> = codes
            .iter()
            .map(|&z| {
                (0..n_rows)
                    .map(|i| {
                        let j = table.next[i];
                        j * N_ACTIONS + code_action(z, table.free[j])
                    })
                    .collect()
            })
            .collect();
        let table_bytes = (p.codes as f64) * ((n_rows * nf) as f64) * 8.0;
        if table_bytes > MAX_TABLE_BYTES {
            return Err(ParamError::invalid(
                "codes",
                format!(
                    "{} codes on a map of {nf} free states need {:.1} GB of fixed-point tables, above \
                     the limit of {:.1} GB; use fewer codes",
                    p.codes,
                    table_bytes / 1e9,
                    MAX_TABLE_BYTES / 1e9
                ),
            ).into());
        }
        let tables = next_row
            .iter()
            .map(|nr| code_fixed_point(&table.next, nr, &table.rho, ctx.gamma))
            .collect();
        Ok(CodeTables {
            table,
            codes,
            next_row,
            tables,
        })
    }

    /// The centre of the first `k` codes' tables ([`PsmParams::centre`]).
    fn centre_of_first(&self, k: usize, p: &PsmParams, gamma: f64) -> Result<Vec<f64>> {
        let t = &self.table;
        Ok(match p.centre {
            PsmCentre::CodeMean => code_mean(&self.tables[..k]),
            PsmCentre::CodeBlind => code_blind_table(&t.next, &self.next_row[..k], &t.rho, gamma)?,
        })
    }

    /// The closed-form fit `(phi, b, w)` from the whole codebook ([`affine_pca`]), with the
    /// centred table and its SVD kept for the prefixes' fits.
    fn fit_all(&self, p: &PsmParams, gamma: f64) -> Result<WholeFit> {
        let centre = self.centre_of_first(self.tables.len(), p, gamma)?;
        let mut table = CentredTable::new(&self.tables, &self.table.rho, Some(centre), None);
        let svd = table.svd()?;
        table.x = Mat::new(); // the prefixes' fits need only its centre, weights and SVD
        let (u, v) = (svd.u.as_ref(), svd.v.as_ref());
        let fit = fit_from_svd(u, &svd.s, v, table.mu.clone(), &table.sq, p.d)?;
        Ok(WholeFit { fit, table, svd })
    }

    /// The closed-form fit from the first `k` codes ([`affine_pca`] of their tables, centred
    /// at their own centre), from the whole codebook's SVD ([`CentredTable::prefix_fit`]).
    fn fit_prefix(
        &self,
        k: usize,
        p: &PsmParams,
        gamma: f64,
        whole: &WholeFit,
    ) -> Result<(Mat<f64>, Vec<f64>, Mat<f64>)> {
        let centre = self.centre_of_first(k, p, gamma)?;
        whole.table.prefix_fit(&whole.svd, k, centre, p.d)
    }

    /// `steps` full-batch Adam steps on [`psm_loss`] from `(phi, b, w)`, with Polyak target
    /// tables (`tau`), on the shared trainer ([`crate::numerics::td::Tables`]).
    fn refine(
        &self,
        p: &PsmParams,
        gamma: f64,
        phi: Mat<f64>,
        b: Vec<f64>,
        w: Mat<f64>,
    ) -> Result<(Mat<f64>, Vec<f64>, Mat<f64>)> {
        let t = &self.table;
        let mut model = Tables::new(vec![Table::Mat(phi), Table::Vec(b), Table::Mat(w)], p.lr);
        let cfg = TdConfig {
            family: "psm",
            steps: p.steps,
            lr: p.lr,
            lr_final: None,
            tau: p.tau,
        };
        let loss = |m: &mut Tables| {
            let (on, tg) = (&m.online, &m.target);
            let (loss, dphi, db, dw) = psm_loss(
                on[0].mat(),
                on[1].vec(),
                on[2].mat(),
                tg[2].mat(),
                tg[0].mat(),
                tg[1].vec(),
                &t.next,
                &self.next_row,
                &t.rho,
                gamma,
            );
            Ok((loss, vec![Table::Mat(dphi), Table::Vec(db), Table::Mat(dw)]))
        };
        train(&cfg, &mut model, &[], loss, |_, _, _| {})?;
        match <[Table; 3]>::try_from(model.online) {
            Ok([Table::Mat(phi), Table::Vec(b), Table::Mat(w)]) => Ok((phi, b, w)),
            _ => unreachable!("the tables keep their layout"),
        }
    }

    /// The representation of the fit `(phi, b, w)` of the first `k` codes, its loss (targets
    /// the tables themselves) as the reported loss.
    fn rep(
        &self,
        phi: Mat<f64>,
        b: Vec<f64>,
        w: Mat<f64>,
        k: usize,
        ctx: &Context,
    ) -> Result<PsmRep> {
        let t = &self.table;
        let (loss, ..) = psm_loss(
            &phi,
            &b,
            &w,
            &w,
            &phi,
            &b,
            &t.next,
            &self.next_row[..k],
            &t.rho,
            ctx.gamma,
        );
        PsmRep::assemble(
            t.free.clone(),
            ctx.data.n_states,
            phi,
            b,
            w,
            t.rho.clone(),
            ctx.gamma,
            self.codes[..k].to_vec(),
            loss,
        )
    }
}

/// The codebook sizes of PSM's learning curve: `K j / 8` for `j = 1..7`, those of at least `d`
/// codes (fewer cannot span `d` directions); the full codebook is the curve's last point.
pub fn curve_codebook_sizes(codes: usize, d: usize) -> Vec<usize> {
    let mut v: Vec<usize> = (1..8)
        .map(|j| j * codes / 8)
        .filter(|&k| k >= d.max(2) && k < codes)
        .collect();
    v.dedup();
    v
}

/// The inference program's rows after the exact presolve: in the ball `||w|| <= R` the row
/// `phi_r w + b_r + eps_r >= 0` holds for every `w` when `R ||phi_r|| <= b_r + eps_r`
/// (Cauchy-Schwarz; in particular for `phi_r = 0`, entries no code reaches), and only the
/// others are kept. Without codes (an assembled basis) the ball is unbounded and every
/// non-zero row is kept.
fn presolve_rows(
    phi: &Mat<f64>,
    b: &[f64],
    row_slack: &[f64],
    radius: f64,
    n_codes: usize,
) -> Vec<usize> {
    let d = phi.ncols();
    (0..phi.nrows())
        .filter(|&r| {
            let norm = (0..d).map(|c| phi[(r, c)].powi(2)).sum::<f64>().sqrt();
            norm > 0.0 && (n_codes == 0 || radius * norm > b[r] + row_slack[r])
        })
        .collect()
}

/// Classes of duplicate program rows: an entry `M(s, a, s+)` of a fitted table depends on
/// `(s, a)` only through the next state `s'`, so every `(s', s+)` appears once per `(s, a)`
/// leading to `s'` (5 times on the four-room: stay, and each side's neighbour moving in or
/// `s'` bumping into a wall). Keyed on values rounded to `1e-9` (a key only steers row
/// selection).
fn duplicate_classes(
    lp_rows: &[usize],
    lp_g: &Mat<f64>,
    b: &[f64],
    row_slack: &[f64],
) -> Vec<usize> {
    let d = lp_g.ncols();
    let mut ids = std::collections::HashMap::new();
    lp_rows
        .iter()
        .enumerate()
        .map(|(i, &r)| {
            let mut key: Vec<i64> = (0..d)
                .map(|c| (lp_g[(i, c)] * 1e9).round() as i64)
                .collect();
            key.push(((b[r] + row_slack[r]) * 1e9).round() as i64);
            let next = ids.len();
            *ids.entry(key).or_insert(next)
        })
        .collect()
}

/// State features: the top-`d` left singular vectors (scaled) of the per-`s+` table whose row
/// `s+` lists `phi(., ., s+)` and `b(., ., s+)`; zero rows off `free`.
fn state_features_of(
    free: &[usize],
    n_states: usize,
    phi: &Mat<f64>,
    b: &[f64],
) -> Result<Mat<f64>> {
    let (nf, d) = (free.len(), phi.ncols());
    let n_rows = phi.nrows() / nf;
    let width = n_rows * (d + 1);
    let x = Mat::from_fn(nf, width, |j, col| {
        let (row, c) = (col / (d + 1), col % (d + 1));
        let idx = row * nf + j;
        if c < d { phi[(idx, c)] } else { b[idx] }
    });
    let svd = x
        .thin_svd()
        .map_err(|e| Error::Failed(format!("psm: svd: {e:?}")))?;
    let sv = svd.S().column_vector();
    let kf = d.min(nf);
    let mut state_features = Mat::zeros(n_states, d);
    for (j, &s) in free.iter().enumerate() {
        for c in 0..kf {
            state_features[(s, c)] = svd.U()[(j, c)] * sv[c];
        }
    }
    Ok(state_features)
}

impl PsmRep {
    /// The representation of a fitted affine family `M_w = phi w + b` (tables over free
    /// `(s, a)` rows and free `s+` columns, in the loss's units) with code weights `w` (`K x d`,
    /// possibly empty): the inference program's rows and slack, the ball radius and the state
    /// features. `final_loss` is reported as a diagnostic.
    #[allow(clippy::too_many_arguments)]
    pub fn assemble(
        free: Vec<usize>,
        n_states: usize,
        phi: Mat<f64>,
        b: Vec<f64>,
        w: Mat<f64>,
        rho_free: Vec<f64>,
        gamma: f64,
        codes: Vec<u64>,
        final_loss: f64,
    ) -> Result<PsmRep> {
        let (d, n_par, n_codes) = (phi.ncols(), phi.nrows(), w.nrows());
        let mfin = &phi * w.transpose();
        // The codes' own largest violation of M >= 0 (rank-d reconstruction error; a
        // diagnostic) and the per-entry slack that keeps w = 0 feasible.
        let mut code_violation: f64 = 0.0;
        for r in 0..n_par {
            for z in 0..n_codes {
                code_violation = code_violation.max(-(mfin[(r, z)] + b[r]));
            }
        }
        let row_slack: Vec<f64> = b.iter().map(|&v| SLACK_FLOOR + (-v).max(0.0)).collect();
        let slack = row_slack.iter().copied().fold(0.0, f64::max);
        let radius = (0..n_codes)
            .map(|z| (0..d).map(|c| w[(z, c)] * w[(z, c)]).sum::<f64>().sqrt())
            .fold(0.0, f64::max);
        let lp_rows = presolve_rows(&phi, &b, &row_slack, radius, n_codes);
        let lp_g = Mat::from_fn(lp_rows.len(), d, |i, c| phi[(lp_rows[i], c)]);
        let lp_class = duplicate_classes(&lp_rows, &lp_g, &b, &row_slack);
        let state_features = state_features_of(&free, n_states, &phi, &b)?;
        Ok(PsmRep {
            free,
            phi,
            b,
            rho: rho_free,
            gamma,
            d,
            state_features,
            final_loss,
            n_states: n_states,
            slack,
            row_slack,
            code_violation,
            lp_rows,
            lp_g,
            codes,
            code_w: w,
            radius,
            lp_class,
            checkpoints: Vec::new(),
            unseen: Vec::new(),
        })
    }

    fn nf(&self) -> usize {
        self.free.len()
    }
    /// The greedy policy of `Q = m r` among the seen actions of each state (module doc,
    /// "Unseen pairs"; every action on a state-complete dataset).
    fn greedy_seen(&self, m: &Mat<f64>, r: &[f64]) -> Policy {
        let mut q = crate::exact::q_from_measure(m, r);
        for &(s, a) in &self.unseen {
            q[(s, a)] = f64::NEG_INFINITY;
        }
        policy::greedy(&q)
    }
    /// Raw `M_w = phi w + b` over (free row, free column) index `row * 68 + j`.
    fn raw(&self, w: &[f64]) -> Vec<f64> {
        let wv = faer::Col::from_fn(self.d, |c| w[c]);
        let pw = &self.phi * &wv;
        (0..self.phi.nrows()).map(|r| self.b[r] + pw[r]).collect()
    }
    /// `w(z)` of the `k`-th codebook code.
    pub fn code_weights(&self, k: usize) -> Vec<f64> {
        (0..self.d).map(|c| self.code_w[(k, c)]).collect()
    }
    /// The learned family as state measures over free cells, read from the stay rows
    /// (`M_w(s0, stay, s+) = N_w(s0, s+)`: staying keeps `s0`):
    /// `N_w(s0, s+) = (b + phi w)(s0, stay, s+) rho(s+) / (1 - gamma)` (the ceiling's span).
    pub fn ceiling_span(&self) -> crate::ceiling::MeasureSpan {
        let nf = self.nf();
        let scale = |j: usize| self.rho[j] / (1.0 - self.gamma);
        let entry = |i0: usize, j: usize| (i0 * N_ACTIONS) * nf + j;
        crate::ceiling::MeasureSpan {
            centre: Mat::from_fn(nf, nf, |i0, j| self.b[entry(i0, j)] * scale(j)),
            dirs: Mat::from_fn(nf * nf, self.d, |rw, c| {
                let (i0, j) = (rw / nf, rw % nf);
                self.phi[(entry(i0, j), c)] * scale(j)
            }),
        }
    }
    /// The inference program for reward `r` (module doc): objective `c`, constraint offset `h`.
    pub fn program_parts(&self, r: &[f64]) -> (Vec<f64>, Vec<f64>) {
        let nf = self.nf();
        let n_rows = self.phi.nrows() / nf;
        // Weight of raw entry (i, j) in the mean predicted Q: rho_j r_j / ((1 - gamma) n_rows).
        let wt: Vec<f64> = (0..nf)
            .map(|j| self.rho[j] * r[self.free[j]] / ((1.0 - self.gamma) * n_rows as f64))
            .collect();
        let c: Vec<f64> = (0..self.d)
            .map(|k| {
                (0..self.phi.nrows())
                    .map(|idx| self.phi[(idx, k)] * wt[idx % nf])
                    .sum::<f64>()
            })
            .collect();
        let h: Vec<f64> = self
            .lp_rows
            .iter()
            .map(|&r| self.b[r] + self.row_slack[r])
            .collect();
        (c, h)
    }
    /// The inference program's solution `w*` for reward `r`.
    pub fn solve(&self, r: &[f64], row_generation: bool) -> Result<lp::Solution> {
        self.solve_with(r, row_generation.then_some(&PSM_ROWGEN))
    }
    /// As [`PsmRep::solve`], with explicit row-generation settings (`None`: the full program).
    pub fn solve_with(&self, r: &[f64], rg: Option<&RowGen>) -> Result<lp::Solution> {
        let (c, h) = self.program_parts(r);
        let prog = Program {
            c: &c,
            g: &self.lp_g,
            h: &h,
            bound: WBound::Ball {
                radius: self.radius,
            },
        };
        match rg {
            Some(rg) => lp::solve_rowgen_grouped(&prog, rg, Some(&self.lp_class)),
            None => lp::solve_full(&prog),
        }
    }
}

capabilities! {
    PsmRep: native, features, latent, policy_set;
    fn diagnostics(&self) -> Vec<(String, f64)> {
        vec![
            ("psm_loss".into(), self.final_loss),
            ("psm_slack".into(), self.slack),
            ("psm_code_violation".into(), self.code_violation),
        ]
    }
}

impl StateFeatures for PsmRep {
    fn phi(&self) -> &Mat<f64> {
        &self.state_features
    }
}

impl LatentPolicies for PsmRep {
    fn dim(&self) -> usize {
        self.d
    }
    fn infer_z(&self, task: &Task, _ctx: &Context) -> Result<Vec<f64>> {
        Ok(self.solve(&task.reward, true)?.w)
    }
    fn policy(&self, z: &[f64], task: &Task) -> Policy {
        self.policy_and_measure(z, task).0
    }
    fn policy_and_measure(&self, z: &[f64], task: &Task) -> (Policy, Mat<f64>) {
        let m = self.predicted_measure(z);
        let pi = self.greedy_seen(&m, &task.reward);
        (pi, m)
    }
    /// `Q_hat_w(s, a) = sum_{s+} (b + phi w)(s, a, s+) rho(s+) r(s+) / (1 - gamma)` is affine in
    /// `w`: the reward is contracted with `phi` and `b` once per task (`(S A) x d` and `S A` over
    /// the free rows), so each latent costs a product with `w` over 340 rows instead of `phi w`
    /// over all 23,120 entries and the whole measure. The policy is greedy over the seen actions
    /// as in [`LatentPolicies::policy_and_measure`]; equal to `predicted_return` up to rounding.
    fn return_scorer<'a>(
        &'a self,
        task: &'a Task,
        free: &'a [usize],
    ) -> crate::contract::ReturnScorer<'a> {
        let nf = self.nf();
        let rows = self.phi.nrows() / nf;
        let wt: Vec<f64> = (0..nf)
            .map(|j| self.rho[j] * task.reward[self.free[j]] / (1.0 - self.gamma))
            .collect();
        let phi_r = Mat::from_fn(rows, self.d, |row, c| {
            let col = self.phi.col(c);
            (0..nf).map(|j| col[row * nf + j] * wt[j]).sum::<f64>()
        });
        let b_r: Vec<f64> = (0..rows)
            .map(|row| (0..nf).map(|j| self.b[row * nf + j] * wt[j]).sum::<f64>())
            .collect();
        Box::new(move |z: &[f64]| {
            let w = faer::Col::from_fn(self.d, |c| z[c]);
            let qw = &phi_r * &w;
            let mut q = Mat::<f64>::zeros(self.n_states, N_ACTIONS);
            for (i, &s) in self.free.iter().enumerate() {
                for a in 0..N_ACTIONS {
                    q[(s, a)] = b_r[i * N_ACTIONS + a] + qw[i * N_ACTIONS + a];
                }
            }
            let mut masked = q.clone();
            for &(s, a) in &self.unseen {
                masked[(s, a)] = f64::NEG_INFINITY;
            }
            let pi = policy::greedy(&masked);
            free.iter()
                .map(|&s| (0..N_ACTIONS).map(|a| pi[(s, a)] * q[(s, a)]).sum::<f64>())
                .sum::<f64>()
                / free.len() as f64
        })
    }
    /// GPI's members beside the inferred latent: `n` distinct codebook codes (a seeded draw),
    /// each with its own deterministic policy `pi_z` and its fitted measure `phi w(z) + b` (the
    /// prior sphere of radius `sqrt(d)` lies far outside the feasible set, and a latent's greedy
    /// policy is not the policy whose measure it predicts).
    fn prior_members(
        &self,
        _task: &Task,
        rng: &mut rand::rngs::StdRng,
        n: usize,
    ) -> Vec<crate::contract::SetMember> {
        let mut order: Vec<usize> = (0..self.codes.len()).collect();
        let n = n.min(order.len());
        for i in 0..n {
            let j = rng.random_range(i..order.len());
            order.swap(i, j);
        }
        order[..n]
            .iter()
            .map(|&k| crate::contract::SetMember {
                policy: code_policy(self.codes[k], self.n_states, &self.free),
                measure: self.predicted_measure(&self.code_weights(k)),
            })
            .collect()
    }
    /// The program's constraint `phi w + b >= -eps` on its rows, and the ball.
    fn feasible(&self, z: &[f64]) -> bool {
        let w = faer::Col::from_fn(self.d, |c| z[c]);
        let gw = &self.lp_g * &w;
        let norm = z.iter().map(|x| x * x).sum::<f64>().sqrt();
        norm <= self.radius * (1.0 + 1e-9)
            && self
                .lp_rows
                .iter()
                .enumerate()
                .all(|(i, &r)| gw[i] + self.b[r] + self.row_slack[r] >= -1e-9)
    }
    fn predicted_measure(&self, z: &[f64]) -> Mat<f64> {
        let raw = self.raw(z);
        let nf = self.nf();
        let n_states = self.n_states;
        let mut m = Mat::zeros(n_states * N_ACTIONS, n_states);
        for (i, &s) in self.free.iter().enumerate() {
            for a in 0..N_ACTIONS {
                for (j, &t) in self.free.iter().enumerate() {
                    m[(s * N_ACTIONS + a, t)] =
                        raw[(i * N_ACTIONS + a) * nf + j] * self.rho[j] / (1.0 - self.gamma);
                }
            }
        }
        m
    }
}

impl Prepared for PsmRep {
    fn infer(&self, task: &Task, ctx: &Context) -> Result<Inferred> {
        let z = self.infer_z(task, ctx)?;
        let (pi, m) = self.policy_and_measure(&z, task);
        let centre = self.predicted_measure(&vec![0.0; self.d]);
        let mut out = Inferred::new(pi, self.d).with_measure(m);
        out.probe_policies
            .push(("psm_centre", self.greedy_seen(&centre, &task.reward)));
        Ok(out)
    }
    /// No ceiling in the tables: the exact-learning limit (module doc, Ceiling) costs seconds a
    /// task; it is measured outside the lab. (The row's own policy is no ceiling.)
    fn ceiling(&self, _: &Task, _: &Context, _: &Inferred) -> Option<Result<Policy>> {
        None
    }
    /// The fits from the first `k` codes, then the whole codebook: the curve's "step" is the
    /// codebook size (PSM has no training steps; its fit is closed form).
    fn checkpoints(&self) -> Vec<(usize, Box<dyn Prepared + '_>)> {
        let mut v: Vec<(usize, Box<dyn Prepared + '_>)> = self
            .checkpoints
            .iter()
            .map(|(k, r)| (*k, Box::new(r) as Box<dyn Prepared + '_>))
            .collect();
        if !v.is_empty() {
            v.push((self.codes.len(), Box::new(self) as Box<dyn Prepared + '_>));
        }
        v
    }
}

#[cfg(test)]
mod prefix_tests {
    use super::*;

    /// A prefix's fit from the whole codebook's SVD equals the direct fit of the prefix's
    /// tables (the same fitted tables `phi w^T` and offsets: singular vectors are defined up
    /// to sign), for a centre of the prefix's own and for the prefix's mean.
    #[test]
    fn prefix_fit_equals_the_direct_fit_of_the_prefix() {
        let (nf, n_par, codes, d) = (10, 120, 40, 6);
        let rho: Vec<f64> = (0..nf).map(|j| (1 + j % 3) as f64 / 20.0).collect();
        // Tables of rank about 8 plus a little noise, so the prefixes' SVDs are distinct.
        let y: Vec<Vec<f64>> = (0..codes)
            .map(|z| {
                (0..n_par)
                    .map(|i| {
                        let base: f64 = (0..8)
                            .map(|c| {
                                ((i * (c + 1) + z * (c + 3)) as f64 * 0.37).sin() / (c + 1) as f64
                            })
                            .sum();
                        base + 1e-3 * ((i * 31 + z * 17) % 13) as f64
                    })
                    .collect()
            })
            .collect();
        let mean = |k: usize| -> Vec<f64> {
            (0..n_par)
                .map(|i| y[..k].iter().map(|c| c[i]).sum::<f64>() / k as f64)
                .collect()
        };
        let mut whole = CentredTable::new(&y, &rho, Some(mean(codes)), None);
        let svd = whole.svd().unwrap();
        whole.x = Mat::new();
        for k in [12, 25] {
            for centre in [
                mean(k),
                (0..n_par).map(|i| (i as f64 * 0.1).cos()).collect(),
            ] {
                let (phi, b, w) = whole.prefix_fit(&svd, k, centre.clone(), d).unwrap();
                let (phi0, b0, w0) =
                    affine_pca_weighted(&y[..k], &rho, d, Some(centre), None).unwrap();
                assert_eq!(b, b0);
                let (fit, fit0) = (&phi * w.transpose(), &phi0 * w0.transpose());
                let err = (&fit - &fit0).norm_max() / fit0.norm_max();
                assert!(err < 1e-10, "k = {k}: fitted tables differ by {err}");
            }
        }
    }
}
