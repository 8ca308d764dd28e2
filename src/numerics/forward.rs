//! The latent-conditioned TD machinery shared by FB (`learn::fb`) and the successor-feature
//! phase (`infer::sf`), written once below both: the two-headed forward network
//! [`ForwardNet`] `F(s, z)` (or `psi(s, z)`, its layout [`Heads`]) with its "ntanh" input
//! block [`ln_tanh_mlp`], FB's backward network [`backward_net`], the rescaling of latents to
//! the sphere of radius `sqrt(d)` ([`to_sphere`]) and the input rows of a state-major sweep
//! ([`sweep_rows`]); the checks of the parameters they share are [`crate::params::lr`] and
//! [`crate::params::train_gamma`]. Latent sampling lives in [`crate::rng`]; the training loop,
//! its learning-rate schedule and snapshot steps in [`crate::numerics::td`]. Nothing here
//! imports a family or a phase.

use crate::env::N_ACTIONS;
use crate::nn::{Layer, Mlp, padded_zeros};
use crate::numerics::linalg::{col_slice as col, col_slice_mut as col_mut};
use crate::policy::{self, Policy};
use faer::linalg::matmul::matmul;
use faer::{Accum, Par};
use faer::{Mat, MatRef};

/// A two-headed forward network `F(s, z)`: FB's forward map and the `sf` phase's successor
/// features `psi(s, z)`.
#[derive(Clone)]
pub struct ForwardNet {
    pub net: Mlp<f32>,
    pub n_states: usize,
    pub d: usize,
}

/// The input and output layout of a [`ForwardNet`] without its parameters (what a TD step
/// needs while the trainer holds the network): `n_states` one-hot cells, latents of
/// dimension `d`, output columns `(k * A + a) * d + t` for head `k`, action `a`.
#[derive(Clone, Copy, Debug)]
pub struct Heads {
    pub n_states: usize,
    pub d: usize,
}

impl Heads {
    /// Input rows `[onehot(s_i), z_i / sqrt(d)]` (latents on the sphere of radius `sqrt(d)`
    /// enter with unit norm, the scale of the one-hot part), kept as the one-hot indices and
    /// the dense latent block ([`ForwardInput`]).
    pub fn input(&self, states: &[usize], zs: &[Vec<f64>]) -> ForwardInput {
        let c = 1.0 / (self.d as f64).sqrt();
        ForwardInput {
            hot: states.to_vec(),
            tail: Mat::from_fn(states.len(), self.d, |i, k| (c * zs[i][k]) as f32),
            per_tail: 1,
        }
    }
    /// Column offset of head `k`, action `a` in the output.
    pub fn col(&self, k: usize, a: usize) -> usize {
        (k * N_ACTIONS + a) * self.d
    }
    /// `argmax_a min_k F_k(s, a, z)^T z` for output row `i` and its `z`; returns the action and
    /// the head attaining the min there.
    pub fn greedy(&self, out: MatRef<'_, f32>, i: usize, z: &[f64]) -> (usize, usize) {
        greedy_by(|k, a| {
            let c = self.col(k, a);
            (0..self.d).map(|t| out[(i, c + t)] as f64 * z[t]).sum()
        })
    }
    /// The rows `k * |cells| + i` of a state-major sweep (latent `k` times every cell of
    /// `cells`, [`sweep_rows`]) as network input.
    pub fn sweep_input(&self, cells: &[usize], zs: &[Vec<f64>]) -> ForwardInput {
        let (states, zrows) = sweep_rows(cells, zs);
        ForwardInput {
            per_tail: cells.len().max(1),
            ..self.input(&states, &zrows)
        }
    }
}

/// `argmax_a min_k score(k, a)` over the two heads: the action and the head attaining the min
/// there (ties: the first head, the first action).
fn greedy_by(score: impl Fn(usize, usize) -> f64) -> (usize, usize) {
    let mut best = (0, 0, f64::NEG_INFINITY);
    for a in 0..N_ACTIONS {
        let (mut mk, mut mv) = (0, f64::INFINITY);
        for k in 0..2 {
            let v = score(k, a);
            if v < mv {
                mv = v;
                mk = k;
            }
        }
        if mv > best.2 {
            best = (a, mk, mv);
        }
    }
    (best.0, best.1)
}

/// The target side of the `sf` phase's sweep step (FB's sweep reads its target's whole
/// output: there the scores' other rounding moved near-ties, measured in
/// `results/budget_frontier.md`): for every input row `r`, the greedy choice
/// `(a*, k*) = argmax_a min_k F_k(s_r, a, z)^T z` (the order and ties of [`Heads::greedy`]) and
/// the chosen block `F_{k*}(s_r, a*, z)` (`rows x d`).
pub struct GreedyTargets {
    pub choice: Vec<(usize, usize)>,
    pub chosen: Mat<f32>,
}

impl Heads {
    /// [`GreedyTargets`] of the network `net` on `input`, row `r`'s latent `zs[r / per]`,
    /// without its whole output layer. With `h` the last hidden layer's output and `(W, b)`
    /// the output layer, `F_k(s, a, z)^T z = h^T (W_{ka} z) + b_{ka}^T z` (`W_{ka}` the `d`
    /// columns of head `k`, action `a`): `2 A` score columns per latent instead of `2 A d`
    /// outputs; the chosen blocks are `h W_{k*a*} + b_{k*a*}`, one product per block over the
    /// rows that chose it. Equal to reading the whole output up to rounding (the scores are
    /// summed in another order, in f64).
    pub fn greedy_targets(
        &self,
        net: &mut Mlp<f32>,
        input: &ForwardInput,
        zs: &[Vec<f64>],
        per: usize,
    ) -> GreedyTargets {
        let n_layers = net.layers().len();
        let Some(&Layer::Linear(last)) = net.layers().last() else {
            panic!("Heads::greedy_targets: the network must end with a Linear layer");
        };
        let (d, n_blk) = (self.d, 2 * N_ACTIONS);
        assert_eq!(
            last.fan_out,
            n_blk * d,
            "Heads::greedy_targets: output width"
        );
        let hid = net
            .forward_hot_prefix(
                &input.hot,
                input.tail.as_ref(),
                input.per_tail,
                n_layers - 1,
            )
            .to_owned();
        let (rows, width) = (hid.nrows(), hid.ncols());
        assert_eq!(rows, zs.len() * per, "Heads::greedy_targets: rows");
        let p = net.layer_slices(n_layers - 1).0;
        let w = last.weight(p);
        let bias = last.bias.then(|| &p[last.num_weights()..]);
        let mut choice = Vec::with_capacity(rows);
        for (lat, z) in zs.iter().enumerate() {
            // `W_{ka} z` for every block (`width x 2A`) and `b_{ka}^T z`.
            let mut v = Mat::<f64>::zeros(width, n_blk);
            let mut bz = [0.0f64; 2 * N_ACTIONS];
            for (blk, bzb) in bz.iter_mut().enumerate() {
                let vc = col_mut(v.as_mut(), blk);
                for (t, &zt) in z.iter().enumerate() {
                    let wc = col(w, blk * d + t);
                    vc.iter_mut()
                        .zip(wc)
                        .for_each(|(x, &y)| *x += y as f64 * zt);
                    if let Some(b) = bias {
                        *bzb += b[blk * d + t] as f64 * zt;
                    }
                }
            }
            let hb = Mat::<f64>::from_fn(per, width, |i, j| hid[(lat * per + i, j)] as f64);
            let scores = &hb * &v;
            for i in 0..per {
                choice.push(greedy_by(|k, a| {
                    let blk = k * N_ACTIONS + a;
                    scores[(i, blk)] + bz[blk]
                }));
            }
        }
        let mut chosen = Mat::<f32>::zeros(rows, d);
        for blk in 0..n_blk {
            let (k, a) = (blk / N_ACTIONS, blk % N_ACTIONS);
            let idx: Vec<usize> = (0..rows).filter(|&r| choice[r] == (a, k)).collect();
            if idx.is_empty() {
                continue;
            }
            let m = idx.len();
            let mut g = padded_zeros::<f32>(m, width);
            for j in 0..width {
                let (src, dst) = (col(hid.as_ref(), j), col_mut(g.as_mut(), j));
                for (x, &r) in dst.iter_mut().zip(&idx) {
                    *x = src[r];
                }
            }
            let mut out = padded_zeros::<f32>(m, d);
            matmul(
                out.as_mut().subrows_mut(0, m),
                Accum::Replace,
                g.as_ref().subrows(0, m),
                w.subcols(blk * d, d),
                1.0f32,
                Par::Seq,
            );
            for t in 0..d {
                let b = bias.map_or(0.0, |b| b[blk * d + t]);
                let oc = col(out.as_ref(), t);
                let cc = col_mut(chosen.as_mut(), t);
                for (&r, &o) in idx.iter().zip(oc) {
                    cc[r] = if bias.is_some() { o + b } else { o };
                }
            }
        }
        GreedyTargets { choice, chosen }
    }
}

/// A [`ForwardNet`]'s input rows `[onehot(hot_i), tail_i]`: the first layer gathers the
/// one-hot block's weights and multiplies only the `d` latent columns
/// ([`Mlp::forward_hot`]).
pub struct ForwardInput {
    pub hot: Vec<usize>,
    pub tail: Mat<f32>,
    /// Consecutive rows sharing one tail row (a sweep's latent over every state; 1 otherwise):
    /// the first layer forms the latent's product once per group ([`Mlp::forward_hot_tied`]).
    pub per_tail: usize,
}

impl ForwardInput {
    /// The network's output on these rows (no caches).
    pub fn predict(&self, net: &Mlp<f32>) -> Mat<f32> {
        net.predict_hot(&self.hot, self.tail.as_ref())
    }
    /// The training forward pass on these rows (activations kept for the backward pass).
    pub fn forward(&self, net: &mut Mlp<f32>) -> Mat<f32> {
        self.forward_view(net).to_owned()
    }
    /// [`ForwardInput::forward`] as a view of the network's output buffer.
    pub fn forward_view<'n>(&self, net: &'n mut Mlp<f32>) -> MatRef<'n, f32> {
        net.forward_hot_tied(&self.hot, self.tail.as_ref(), self.per_tail)
    }
}

impl ForwardNet {
    pub fn new(n_states: usize, d: usize, hidden: usize, layers: usize, seed: u64) -> Self {
        ForwardNet {
            net: ln_tanh_mlp(n_states + d, hidden, layers, 2 * N_ACTIONS * d, seed),
            n_states,
            d,
        }
    }
    /// The network `net` with the layout `heads`.
    pub fn from_parts(net: Mlp<f32>, heads: Heads) -> Self {
        ForwardNet {
            net,
            n_states: heads.n_states,
            d: heads.d,
        }
    }
    /// The layout ([`Heads`]).
    pub fn heads(&self) -> Heads {
        Heads {
            n_states: self.n_states,
            d: self.d,
        }
    }
    /// [`Heads::input`].
    pub fn input(&self, states: &[usize], zs: &[Vec<f64>]) -> ForwardInput {
        self.heads().input(states, zs)
    }
    /// [`Heads::col`].
    pub fn col(&self, k: usize, a: usize) -> usize {
        self.heads().col(k, a)
    }
    /// [`Heads::greedy`].
    pub fn greedy(&self, out: MatRef<'_, f32>, i: usize, z: &[f64]) -> (usize, usize) {
        self.heads().greedy(out, i, z)
    }
    /// The network's output for latent `z` at every state (one row per state).
    fn outputs(&self, z: &[f64]) -> Mat<f32> {
        let states: Vec<usize> = (0..self.n_states).collect();
        let zs = vec![z.to_vec(); self.n_states];
        self.input(&states, &zs).predict(&self.net)
    }
    fn policy_of(&self, out: &Mat<f32>, z: &[f64]) -> Policy {
        let acts: Vec<usize> = (0..self.n_states)
            .map(|s| self.greedy(out.as_ref(), s, z).0)
            .collect();
        policy::from_actions(&acts)
    }
    fn mean_heads_of(&self, out: &Mat<f32>) -> Mat<f64> {
        Mat::from_fn(self.n_states * N_ACTIONS, self.d, |row, t| {
            let (s, a) = (row / N_ACTIONS, row % N_ACTIONS);
            0.5 * (out[(s, self.col(0, a) + t)] + out[(s, self.col(1, a) + t)]) as f64
        })
    }
    /// The greedy policy of `z` over all states.
    pub fn policy(&self, z: &[f64]) -> Policy {
        self.policy_of(&self.outputs(z), z)
    }
    /// `mean_k F_k(s, a, z)` for every state: `(S*A) x d`.
    pub fn mean_heads(&self, z: &[f64]) -> Mat<f64> {
        self.mean_heads_of(&self.outputs(z))
    }
    /// [`ForwardNet::policy`] and [`ForwardNet::mean_heads`] from one forward pass.
    pub fn policy_and_mean_heads(&self, z: &[f64]) -> (Policy, Mat<f64>) {
        let out = self.outputs(z);
        (self.policy_of(&out, z), self.mean_heads_of(&out))
    }
}

/// `Linear -> LayerNorm -> Tanh -> (Linear -> ReLU) x (layers - 1) -> Linear`: the
/// reference's "ntanh" input block (its `mlp(.., hidden, "ntanh", hidden, "relu", ..)`), which
/// keeps the first hidden layer at unit scale for one-hot inputs.
pub fn ln_tanh_mlp(input: usize, hidden: usize, layers: usize, out: usize, seed: u64) -> Mlp<f32> {
    use crate::nn::{Init, Layer, LayerNorm, Linear, Relu, Tanh};
    let mut l = vec![
        Layer::Linear(Linear::new(input, hidden, true, Init::GlorotUniform)),
        Layer::LayerNorm(LayerNorm::new(hidden)),
        Layer::Tanh(Tanh),
    ];
    for _ in 1..layers {
        l.push(Layer::Linear(Linear::new(
            hidden,
            hidden,
            true,
            Init::HeUniform,
        )));
        l.push(Layer::Relu(Relu));
    }
    l.push(Layer::Linear(Linear::new(
        hidden,
        out,
        true,
        Init::HeUniform,
    )));
    let mut net = Mlp::from_layers(input, l, seed);
    // Zero output layer: every head starts at 0 (a random He-initialised 2*A*d-wide output
    // starts far from the targets' scale and its first large gradients kill ReLU units).
    let n = net.num_params();
    net.params_mut()[n - (hidden * out + out)..].fill(0.0);
    net
}

/// FB's backward network `B(s)` (FB and one-step FB): an MLP over `onehot(s)` with `layers`
/// ReLU layers of width `hidden` and `d` outputs (normalised by the caller,
/// [`crate::numerics::measure_loss::normalise_rows`]).
pub fn backward_net(
    n_states: usize,
    hidden: usize,
    layers: usize,
    d: usize,
    seed: u64,
) -> Mlp<f32> {
    let mut sizes = vec![n_states];
    sizes.extend(std::iter::repeat_n(hidden, layers));
    sizes.push(d);
    crate::nn::MlpBuilder::new(&sizes).build(seed)
}

/// Rescales `z` to norm `sqrt(d)` (zero stays zero).
pub fn to_sphere(z: &[f64]) -> Vec<f64> {
    let n = z.iter().map(|x| x * x).sum::<f64>().sqrt();
    if n < 1e-12 {
        return z.to_vec();
    }
    z.iter().map(|x| x * (z.len() as f64).sqrt() / n).collect()
}

/// The input rows of a state-major sweep: latent `k` times every state of `free`, row
/// `k * |free| + i`.
pub fn sweep_rows(free: &[usize], zs: &[Vec<f64>]) -> (Vec<usize>, Vec<Vec<f64>>) {
    let states = zs.iter().flat_map(|_| free.iter().copied()).collect();
    let zrows = zs
        .iter()
        .flat_map(|z| std::iter::repeat_n(z.clone(), free.len()))
        .collect();
    (states, zrows)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::{rng, sphere_rejecting};

    /// [`Heads::greedy_targets`] gives [`Heads::greedy`]'s choices and the chosen blocks of
    /// the whole output pass, on trained-looking (non-zero output layer) networks.
    #[test]
    fn greedy_targets_equal_the_whole_output_pass() {
        for (hidden, d, seed) in [(128, 50, 1), (192, 50, 2), (64, 8, 3)] {
            let (n_states, nf, k_lat) = (30, 24, 4);
            let mut fnet = ForwardNet::new(n_states, d, hidden, 2, seed);
            // Give the zero-initialised output layer real weights.
            let n = fnet.net.num_params();
            let out_w = hidden * 2 * N_ACTIONS * d + 2 * N_ACTIONS * d;
            for (i, p) in fnet.net.params_mut()[n - out_w..].iter_mut().enumerate() {
                *p = (((i * 2654435761) % 1000) as f32 / 1000.0 - 0.5) * 0.2;
            }
            let h = fnet.heads();
            let mut r = rng(seed, "test/greedy_targets");
            let zs: Vec<Vec<f64>> = (0..k_lat)
                .map(|_| sphere_rejecting(&mut r, d, (d as f64).sqrt()))
                .collect();
            let free: Vec<usize> = (0..nf).map(|i| (i * 7) % n_states).collect();
            let input = h.sweep_input(&free, &zs);
            let full = input.predict(&fnet.net);
            let got = h.greedy_targets(&mut fnet.net, &input, &zs, nf);
            let mut worst = 0.0f32;
            for row in 0..k_lat * nf {
                let (a, k) = h.greedy(full.as_ref(), row, &zs[row / nf]);
                assert_eq!(got.choice[row], (a, k), "row {row} (hidden {hidden})");
                for t in 0..d {
                    let want = full[(row, h.col(k, a) + t)];
                    worst = worst.max((got.chosen[(row, t)] - want).abs());
                }
            }
            assert!(
                worst < 1e-5,
                "chosen blocks differ by {worst} (hidden {hidden})"
            );
        }
    }
}
