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
use crate::nn::Mlp;
use crate::policy::{self, Policy};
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
        }
    }
    /// Column offset of head `k`, action `a` in the output.
    pub fn col(&self, k: usize, a: usize) -> usize {
        (k * N_ACTIONS + a) * self.d
    }
    /// `argmax_a min_k F_k(s, a, z)^T z` for output row `i` and its `z`; returns the action and
    /// the head attaining the min there.
    pub fn greedy(&self, out: MatRef<'_, f32>, i: usize, z: &[f64]) -> (usize, usize) {
        let mut best = (0, 0, f64::NEG_INFINITY);
        for a in 0..N_ACTIONS {
            let (mut mk, mut mv) = (0, f64::INFINITY);
            for k in 0..2 {
                let c = self.col(k, a);
                let v: f64 = (0..self.d).map(|t| out[(i, c + t)] as f64 * z[t]).sum();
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
    /// The rows `k * |cells| + i` of a state-major sweep (latent `k` times every cell of
    /// `cells`, [`sweep_rows`]) as network input.
    pub fn sweep_input(&self, cells: &[usize], zs: &[Vec<f64>]) -> ForwardInput {
        let (states, zrows) = sweep_rows(cells, zs);
        self.input(&states, &zrows)
    }
}

/// A [`ForwardNet`]'s input rows `[onehot(hot_i), tail_i]`: the first layer gathers the
/// one-hot block's weights and multiplies only the `d` latent columns
/// ([`Mlp::forward_hot`]).
pub struct ForwardInput {
    pub hot: Vec<usize>,
    pub tail: Mat<f32>,
}

impl ForwardInput {
    /// The network's output on these rows (no caches).
    pub fn predict(&self, net: &Mlp<f32>) -> Mat<f32> {
        net.predict_hot(&self.hot, self.tail.as_ref())
    }
    /// The training forward pass on these rows (activations kept for the backward pass).
    pub fn forward(&self, net: &mut Mlp<f32>) -> Mat<f32> {
        net.forward_hot(&self.hot, self.tail.as_ref()).to_owned()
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
