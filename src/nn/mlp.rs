//! Multi-layer perceptron: a stack of [`Layer`]s over one parameter slab.

use super::layers::{Init, Layer, LayerNorm, Linear, Relu, Tanh, padded_zeros};
use super::{Scalar, c};
use faer::{Mat, MatRef};
use rand::SeedableRng;
use rand::rngs::StdRng;

/// Hidden-layer activation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Activation {
    Relu,
    Tanh,
}

/// Builder for the usual `Linear → act → … → Linear [→ LayerNorm → Tanh]` stack.
///
/// ```
/// use urlab::nn::{Activation, MlpBuilder, Mlp};
/// let q: Mlp<f32> = MlpBuilder::new(&[121, 256, 256, 5]).build(0);
/// let enc: Mlp<f32> = MlpBuilder::new(&[121, 64, 16])
///     .activation(Activation::Relu)
///     .layer_norm_tanh_output(true)
///     .build(1);
/// assert_eq!(q.num_params(), 121 * 256 + 256 + 256 * 256 + 256 + 256 * 5 + 5);
/// assert_eq!(enc.output_dim(), 16);
/// ```
#[derive(Clone, Debug, PartialEq)]
pub struct MlpBuilder {
    sizes: Vec<usize>,
    activation: Activation,
    bias: bool,
    ln_tanh_output: bool,
    init: Option<Init>,
}

impl MlpBuilder {
    /// `sizes = [in, h1, …, out]`; defaults: ReLU, bias, no output LayerNorm,
    /// He-uniform init for ReLU and Glorot-uniform for Tanh.
    pub fn new(sizes: &[usize]) -> Self {
        assert!(sizes.len() >= 2, "MlpBuilder: need at least [in, out]");
        Self {
            sizes: sizes.to_vec(),
            activation: Activation::Relu,
            bias: true,
            ln_tanh_output: false,
            init: None,
        }
    }

    pub fn activation(mut self, a: Activation) -> Self {
        self.activation = a;
        self
    }

    /// Whether the Linear layers have biases.
    pub fn bias(mut self, bias: bool) -> Self {
        self.bias = bias;
        self
    }

    /// Append `LayerNorm(out) → Tanh` after the last Linear (encoder head).
    pub fn layer_norm_tanh_output(mut self, on: bool) -> Self {
        self.ln_tanh_output = on;
        self
    }

    /// Override the weight initialisation of every Linear layer.
    pub fn init(mut self, init: Init) -> Self {
        self.init = Some(init);
        self
    }

    pub fn layers(&self) -> Vec<Layer> {
        let init = self.init.unwrap_or(match self.activation {
            Activation::Relu => Init::HeUniform,
            Activation::Tanh => Init::GlorotUniform,
        });
        let n = self.sizes.len() - 1;
        let mut layers = Vec::new();
        for (k, w) in self.sizes.windows(2).enumerate() {
            layers.push(Layer::Linear(Linear::new(w[0], w[1], self.bias, init)));
            if k + 1 < n {
                layers.push(match self.activation {
                    Activation::Relu => Layer::Relu(Relu),
                    Activation::Tanh => Layer::Tanh(Tanh),
                });
            }
        }
        if self.ln_tanh_output {
            layers.push(Layer::LayerNorm(LayerNorm::new(self.sizes[n])));
            layers.push(Layer::Tanh(Tanh));
        }
        layers
    }

    pub fn build<T: Scalar>(&self, seed: u64) -> Mlp<T> {
        Mlp::from_layers(self.sizes[0], self.layers(), seed)
    }
}

/// A feed-forward network with its parameter/gradient slabs and the
/// activation buffers of the last training forward pass.
///
/// Training step: [`zero_grad`](Mlp::zero_grad), [`forward`](Mlp::forward),
/// loss, [`backward`](Mlp::backward) (or [`backward_params`](Mlp::backward_params)),
/// optimiser step. `Clone` gives an independent copy (e.g. a target network).
#[derive(Clone, Debug)]
pub struct Mlp<T: Scalar> {
    layers: Vec<Layer>,
    /// `dims[i]` = width entering layer `i`; `dims[L]` = output width.
    dims: Vec<usize>,
    /// Layer `i` owns `params[offsets[i]..offsets[i + 1]]`.
    offsets: Vec<usize>,
    params: Vec<T>,
    grads: Vec<T>,
    /// `acts[0]` = input, `acts[i + 1]` = output of layer `i` (rows padded, see
    /// [`padded_zeros`]; the first `cached_rows` rows are the batch).
    acts: Vec<Mat<T>>,
    /// `dacts[i]` = dL/d`acts[i]` for `i < L`; `dacts[L]` = a padded copy of `dL/d(output)`.
    dacts: Vec<Mat<T>>,
    /// Batch size of the cached forward pass, if any.
    cached_rows: Option<usize>,
    /// Batch size the buffers are allocated for.
    batch_rows: usize,
    /// The hot columns of the cached forward pass's input, if it had a hot block
    /// (`hot_per_row` per row; its last `tail_cols` input columns dense, kept in `acts[0]`).
    hot: Option<Vec<usize>>,
    hot_per_row: usize,
    tail_cols: usize,
}

/// The `hot.len() / per_row x width` matrix whose row `i` has ones at the columns
/// `hot[i * per_row..(i + 1) * per_row]`.
fn one_hot<T: Scalar>(hot: &[usize], per_row: usize, width: usize) -> Mat<T> {
    let mut m = Mat::zeros(hot.len() / per_row, width);
    for (i, cols) in hot.chunks_exact(per_row).enumerate() {
        for &j in cols {
            m[(i, j)] = c(1.0);
        }
    }
    m
}

impl<T: Scalar> Mlp<T> {
    /// Network from an explicit layer list; parameters are drawn from
    /// `StdRng::seed_from_u64(seed)` (in f64, so f32 and f64 nets agree).
    pub fn from_layers(input_dim: usize, layers: Vec<Layer>, seed: u64) -> Self {
        assert!(!layers.is_empty(), "Mlp: needs at least one layer");
        let mut dims = vec![input_dim];
        let mut offsets = vec![0];
        for l in &layers {
            let d = l.out_dim(*dims.last().unwrap_or(&input_dim));
            dims.push(d);
            offsets.push(offsets.last().copied().unwrap_or(0) + l.num_params());
        }
        let n = offsets.last().copied().unwrap_or(0);
        let mut params = vec![c::<T>(0.0); n];
        let mut rng = StdRng::seed_from_u64(seed);
        for (i, l) in layers.iter().enumerate() {
            l.init(&mut params[offsets[i]..offsets[i + 1]], &mut rng);
        }
        Self {
            layers,
            dims,
            offsets,
            params,
            grads: vec![c::<T>(0.0); n],
            acts: Vec::new(),
            dacts: Vec::new(),
            cached_rows: None,
            batch_rows: 0,
            hot: None,
            hot_per_row: 1,
            tail_cols: 0,
        }
    }

    pub fn layers(&self) -> &[Layer] {
        &self.layers
    }

    pub fn input_dim(&self) -> usize {
        self.dims[0]
    }

    pub fn output_dim(&self) -> usize {
        self.dims[self.layers.len()]
    }

    /// All trainable scalars (weights, biases, LayerNorm gain/bias).
    pub fn num_params(&self) -> usize {
        self.params.len()
    }

    /// Linear weights only.
    pub fn num_weights(&self) -> usize {
        self.layers.iter().map(Layer::num_weights).sum()
    }

    pub fn params(&self) -> &[T] {
        &self.params
    }

    pub fn params_mut(&mut self) -> &mut [T] {
        &mut self.params
    }

    pub fn grads(&self) -> &[T] {
        &self.grads
    }

    pub fn grads_mut(&mut self) -> &mut [T] {
        &mut self.grads
    }

    /// Parameters and gradients together (for optimisers).
    pub fn params_and_grads_mut(&mut self) -> (&mut [T], &[T]) {
        (&mut self.params, &self.grads)
    }

    /// Layer `i`'s (parameters, gradients); empty for activations.
    pub fn layer_slices(&self, i: usize) -> (&[T], &[T]) {
        let r = self.offsets[i]..self.offsets[i + 1];
        (&self.params[r.clone()], &self.grads[r])
    }

    /// The network whose first Linear layer keeps only the weight rows `rows` (its input width
    /// `rows.len()`, column `i` standing for the input column `rows[i]`), every other parameter
    /// copied: on an input that is zero outside those columns it computes what `self` does.
    /// Panics if the first layer is not Linear or a row is out of range.
    pub fn with_input_rows(&self, rows: &[usize]) -> Mlp<T> {
        let Some(Layer::Linear(first)) = self.layers.first().copied() else {
            panic!("Mlp::with_input_rows: needs a Linear first layer");
        };
        assert!(
            rows.iter().all(|&r| r < first.fan_in),
            "Mlp::with_input_rows: row"
        );
        let mut layers = self.layers.clone();
        layers[0] = Layer::Linear(Linear {
            fan_in: rows.len(),
            ..first
        });
        let mut net = Mlp::from_layers(rows.len(), layers, 0);
        let (old, new) = (&self.params, &mut net.params);
        let (k, nw) = (rows.len(), first.num_weights());
        for j in 0..first.fan_out {
            for (i, &r) in rows.iter().enumerate() {
                new[j * k + i] = old[j * first.fan_in + r];
            }
        }
        new[k * first.fan_out..].copy_from_slice(&old[nw..]);
        net
    }

    /// The inverse of [`with_input_rows`](Mlp::with_input_rows): `compact`'s parameters written
    /// back, its first layer's weight rows into the rows `rows` (the other rows kept).
    pub fn set_from_input_rows(&mut self, rows: &[usize], compact: &Mlp<T>) {
        let Some(Layer::Linear(first)) = self.layers.first().copied() else {
            panic!("Mlp::set_from_input_rows: needs a Linear first layer");
        };
        let (k, nw) = (rows.len(), first.num_weights());
        assert_eq!(
            compact.params.len(),
            self.params.len() - nw + k * first.fan_out,
            "Mlp::set_from_input_rows: shapes"
        );
        for j in 0..first.fan_out {
            for (i, &r) in rows.iter().enumerate() {
                self.params[j * first.fan_in + r] = compact.params[j * k + i];
            }
        }
        self.params[nw..].copy_from_slice(&compact.params[k * first.fan_out..]);
    }

    pub fn params_flat(&self) -> Vec<T> {
        self.params.clone()
    }

    pub fn set_params_flat(&mut self, p: &[T]) {
        assert_eq!(p.len(), self.params.len(), "set_params_flat: length");
        self.params.copy_from_slice(p);
    }

    pub fn zero_grad(&mut self) {
        self.grads.fill(c(0.0));
    }

    /// Same architecture and parameters in another precision (caches dropped).
    pub fn cast<U: Scalar>(&self) -> Mlp<U> {
        Mlp {
            layers: self.layers.clone(),
            dims: self.dims.clone(),
            offsets: self.offsets.clone(),
            params: self
                .params
                .iter()
                .map(|v| U::from_f64(v.to_f64()))
                .collect(),
            grads: self.grads.iter().map(|v| U::from_f64(v.to_f64())).collect(),
            acts: Vec::new(),
            dacts: Vec::new(),
            cached_rows: None,
            batch_rows: 0,
            hot: None,
            hot_per_row: 1,
            tail_cols: 0,
        }
    }

    fn ensure_buffers(&mut self, n: usize) {
        let ok = !self.acts.is_empty() && self.batch_rows == n;
        if !ok {
            self.acts = self.dims.iter().map(|&d| padded_zeros(n, d)).collect();
            self.dacts = self.dims.iter().map(|&d| padded_zeros(n, d)).collect();
            self.batch_rows = n;
        }
    }

    /// Training forward pass; keeps activations for [`backward`](Mlp::backward)
    /// and returns a view of the output (no allocation once warm).
    pub fn forward_view(&mut self, x: MatRef<'_, T>) -> MatRef<'_, T> {
        assert_eq!(x.ncols(), self.input_dim(), "Mlp::forward: input width");
        let n = x.nrows();
        self.ensure_buffers(n);
        self.acts[0].as_mut().subrows_mut(0, n).copy_from(x);
        for (i, layer) in self.layers.iter().enumerate() {
            let (lo, hi) = self.acts.split_at_mut(i + 1);
            let p = &self.params[self.offsets[i]..self.offsets[i + 1]];
            layer.forward(
                p,
                lo[i].as_ref().subrows(0, n),
                hi[0].as_mut().subrows_mut(0, n),
            );
        }
        self.cached_rows = Some(n);
        self.hot = None;
        self.acts[self.layers.len()].as_ref().subrows(0, n)
    }

    /// The output of layer `i - 1` (`acts[i]`; `i = 0` is the input) of the last training
    /// forward pass. Panics without one.
    pub fn cached_activation(&self, i: usize) -> MatRef<'_, T> {
        let n = self
            .cached_rows
            .expect("Mlp::cached_activation: needs a training forward pass");
        self.acts[i].as_ref().subrows(0, n)
    }

    /// The forward pass from layer `first` on, given that layer's input `a` (the output of
    /// layer `first - 1`, e.g. a first layer's output maintained by the caller); reuses the
    /// training buffers but leaves no pass to differentiate (a backward pass after it panics).
    pub fn forward_from(&mut self, first: usize, a: MatRef<'_, T>) -> MatRef<'_, T> {
        assert_eq!(
            a.ncols(),
            self.dims[first],
            "Mlp::forward_from: input width"
        );
        let n = a.nrows();
        self.ensure_buffers(n);
        self.acts[first].as_mut().subrows_mut(0, n).copy_from(a);
        for (i, layer) in self.layers.iter().enumerate().skip(first) {
            let (lo, hi) = self.acts.split_at_mut(i + 1);
            let p = &self.params[self.offsets[i]..self.offsets[i + 1]];
            layer.forward(
                p,
                lo[i].as_ref().subrows(0, n),
                hi[0].as_mut().subrows_mut(0, n),
            );
        }
        self.cached_rows = None;
        self.hot = None;
        self.acts[self.layers.len()].as_ref().subrows(0, n)
    }

    /// [`forward_view`](Mlp::forward_view) for the one-hot input whose row `i` is
    /// `e_{hot[i]}` (each `< input_dim`): the first Linear gathers rows of its weights
    /// instead of multiplying, and the backward pass scatters into them; with distinct `hot`
    /// results are bit for bit those of the dense input.
    pub fn forward_one_hot(&mut self, hot: &[usize]) -> MatRef<'_, T> {
        self.forward_hot(hot, MatRef::from_column_major_slice(&[], hot.len(), 0))
    }

    /// [`forward_view`](Mlp::forward_view) for the input whose row `i` has `per_row` ones, at
    /// the columns `hot[i * per_row..(i + 1) * per_row]` (each `< input_dim`), and
    /// zeros elsewhere (e.g. `one-hot(s) ++ one-hot(g)`): the first Linear sums rows of its
    /// weights instead of multiplying ([`Linear::forward_hot`]; bit for bit the dense pass for
    /// `per_row <= 2`), and the backward pass scatters into them (the same sums in row order).
    pub fn forward_multi_hot(&mut self, hot: &[usize], per_row: usize) -> MatRef<'_, T> {
        let n = hot.len() / per_row.max(1);
        let tail = MatRef::from_column_major_slice(&[], n, 0);
        self.forward_hot_layers(hot, per_row, tail, 1, self.layers.len())
    }

    /// [`forward_view`](Mlp::forward_view) for the input whose row `i` is `[e_{hot[i]},
    /// tail_i]`: a one-hot block of `input_dim - tail.ncols()` columns, then the dense `tail`
    /// ([`Linear::forward_hot`]: the one-hot block is gathered, only the tail is multiplied;
    /// equal to the dense input's pass up to rounding).
    pub fn forward_hot(&mut self, hot: &[usize], tail: MatRef<'_, T>) -> MatRef<'_, T> {
        self.forward_hot_layers(hot, 1, tail, 1, self.layers.len())
    }

    /// [`forward_hot`](Mlp::forward_hot) for rows in groups of `per_tail` consecutive rows
    /// with equal tails (a latent shared by every state of a sweep): the first layer forms the
    /// tail's product once per group ([`Linear::forward_hot`]; the same values).
    pub fn forward_hot_tied(
        &mut self,
        hot: &[usize],
        tail: MatRef<'_, T>,
        per_tail: usize,
    ) -> MatRef<'_, T> {
        self.forward_hot_layers(hot, 1, tail, per_tail, self.layers.len())
    }

    /// The first `n_layers` layers of [`forward_hot`](Mlp::forward_hot): the output of layer
    /// `n_layers - 1`, the same values as in the whole pass. A shorter prefix leaves no pass to
    /// differentiate (a backward pass after it panics).
    /// `per_tail` as in [`forward_hot_tied`](Mlp::forward_hot_tied) (1: no groups).
    pub fn forward_hot_prefix(
        &mut self,
        hot: &[usize],
        tail: MatRef<'_, T>,
        per_tail: usize,
        n_layers: usize,
    ) -> MatRef<'_, T> {
        assert!(
            (1..=self.layers.len()).contains(&n_layers),
            "Mlp::forward_hot_prefix: layer count"
        );
        self.forward_hot_layers(hot, 1, tail, per_tail, n_layers)
    }

    fn forward_hot_layers(
        &mut self,
        hot: &[usize],
        per_row: usize,
        tail: MatRef<'_, T>,
        per_tail: usize,
        n_layers: usize,
    ) -> MatRef<'_, T> {
        assert!(per_row >= 1, "Mlp::forward_hot: no hot column per row");
        let n = hot.len() / per_row;
        assert_eq!(tail.nrows(), n, "Mlp::forward_hot: tail rows");
        let Some(Layer::Linear(first)) = self.layers.first().copied() else {
            assert_eq!(
                n_layers,
                self.layers.len(),
                "Mlp::forward_hot_prefix: needs a Linear first layer"
            );
            return self.forward_view(self.dense_input(hot, per_row, tail).as_ref());
        };
        self.ensure_buffers(n);
        let n_hot = self.dims[0] - tail.ncols();
        // The tail stays in the input buffer for the backward pass.
        self.acts[0]
            .as_mut()
            .subrows_mut(0, n)
            .subcols_mut(n_hot, tail.ncols())
            .copy_from(tail);
        let (lo, hi) = self.acts.split_at_mut(1);
        first.forward_hot(
            &self.params[self.offsets[0]..self.offsets[1]],
            hot,
            per_row,
            lo[0].as_ref().subrows(0, n).subcols(n_hot, tail.ncols()),
            per_tail,
            hi[0].as_mut().subrows_mut(0, n),
        );
        for (i, layer) in self.layers.iter().enumerate().take(n_layers).skip(1) {
            let (lo, hi) = self.acts.split_at_mut(i + 1);
            let p = &self.params[self.offsets[i]..self.offsets[i + 1]];
            layer.forward(
                p,
                lo[i].as_ref().subrows(0, n),
                hi[0].as_mut().subrows_mut(0, n),
            );
        }
        let whole = n_layers == self.layers.len();
        self.cached_rows = whole.then_some(n);
        self.hot = whole.then(|| hot.to_vec());
        self.hot_per_row = per_row;
        self.tail_cols = tail.ncols();
        self.acts[n_layers].as_ref().subrows(0, n)
    }

    /// [`predict`](Mlp::predict) for a one-hot input (see [`Mlp::forward_one_hot`]).
    pub fn predict_one_hot(&self, hot: &[usize]) -> Mat<T> {
        self.predict_hot(hot, MatRef::from_column_major_slice(&[], hot.len(), 0))
    }

    /// [`predict`](Mlp::predict) for a one-hot block and a dense tail (see
    /// [`Mlp::forward_hot`]).
    pub fn predict_hot(&self, hot: &[usize], tail: MatRef<'_, T>) -> Mat<T> {
        let n = hot.len();
        assert_eq!(tail.nrows(), n, "Mlp::predict_hot: tail rows");
        let Some(Layer::Linear(first)) = self.layers.first().copied() else {
            return self.predict(self.dense_input(hot, 1, tail).as_ref());
        };
        let mut cur = padded_zeros(n, self.dims[1]);
        let mut padded_tail = padded_zeros(n, tail.ncols());
        padded_tail.as_mut().subrows_mut(0, n).copy_from(tail);
        first.forward_hot(
            &self.params[self.offsets[0]..self.offsets[1]],
            hot,
            1,
            padded_tail.as_ref().subrows(0, n),
            1,
            cur.as_mut().subrows_mut(0, n),
        );
        for (i, layer) in self.layers.iter().enumerate().skip(1) {
            let mut next = padded_zeros(n, self.dims[i + 1]);
            let p = &self.params[self.offsets[i]..self.offsets[i + 1]];
            layer.forward(
                p,
                cur.as_ref().subrows(0, n),
                next.as_mut().subrows_mut(0, n),
            );
            cur = next;
        }
        cur.as_ref().subrows(0, n).to_owned()
    }

    /// The dense input `[hot block, tail]` (`input_dim` columns; [`one_hot`]).
    fn dense_input(&self, hot: &[usize], per_row: usize, tail: MatRef<'_, T>) -> Mat<T> {
        let n_hot = self.dims[0] - tail.ncols();
        let mut x = Mat::zeros(hot.len() / per_row, self.dims[0]);
        x.as_mut()
            .subcols_mut(0, n_hot)
            .copy_from(one_hot::<T>(hot, per_row, n_hot));
        x.as_mut().subcols_mut(n_hot, tail.ncols()).copy_from(tail);
        x
    }

    /// Training forward pass (caches activations); returns an owned output.
    pub fn forward(&mut self, x: MatRef<'_, T>) -> Mat<T> {
        self.forward_view(x).to_owned()
    }

    /// Inference forward pass: no caches, `&self`.
    pub fn predict(&self, x: MatRef<'_, T>) -> Mat<T> {
        assert_eq!(x.ncols(), self.input_dim(), "Mlp::predict: input width");
        let n = x.nrows();
        let mut cur = padded_zeros(n, x.ncols());
        cur.as_mut().subrows_mut(0, n).copy_from(x);
        for (i, layer) in self.layers.iter().enumerate() {
            let mut next = padded_zeros(n, self.dims[i + 1]);
            let p = &self.params[self.offsets[i]..self.offsets[i + 1]];
            layer.forward(
                p,
                cur.as_ref().subrows(0, n),
                next.as_mut().subrows_mut(0, n),
            );
            cur = next;
        }
        cur.as_ref().subrows(0, n).to_owned()
    }

    fn backward_impl(&mut self, dy: MatRef<'_, T>, want_input_grad: bool) {
        let l = self.layers.len();
        assert_eq!(
            self.cached_rows,
            Some(dy.nrows()),
            "Mlp::backward: needs a forward pass with the same batch size"
        );
        assert_eq!(dy.ncols(), self.output_dim(), "Mlp::backward: grad width");
        let n = dy.nrows();
        self.dacts[l].as_mut().subrows_mut(0, n).copy_from(dy);
        for i in (0..l).rev() {
            let (lo, hi) = self.dacts.split_at_mut(i + 1);
            let dx = if i > 0 || want_input_grad {
                Some(lo[i].as_mut().subrows_mut(0, n))
            } else {
                None
            };
            let r = self.offsets[i]..self.offsets[i + 1];
            if let (0, Some(hot), Layer::Linear(first), None) =
                (i, &self.hot, self.layers[0], dx.as_ref())
            {
                let tail_cols = self.tail_cols;
                first.backward_params_hot(
                    &mut self.grads[r],
                    hot,
                    self.hot_per_row,
                    self.acts[0]
                        .as_ref()
                        .subrows(0, n)
                        .subcols(self.dims[0] - tail_cols, tail_cols),
                    hi[0].as_ref().subrows(0, n),
                );
                continue;
            }
            if i == 0
                && let Some(hot) = &self.hot
            {
                // The input gradient is wanted: materialise the one-hot block once.
                let n_hot = self.dims[0] - self.tail_cols;
                let block = one_hot::<T>(hot, self.hot_per_row, n_hot);
                self.acts[0]
                    .as_mut()
                    .subrows_mut(0, n)
                    .subcols_mut(0, n_hot)
                    .copy_from(block.as_ref());
            }
            self.layers[i].backward(
                &self.params[r.clone()],
                &mut self.grads[r],
                self.acts[i].as_ref().subrows(0, n),
                self.acts[i + 1].as_ref().subrows(0, n),
                hi[0].as_ref().subrows(0, n),
                dx,
            );
        }
    }

    /// Backward pass from `dL/d(output)` of the last [`forward`](Mlp::forward):
    /// accumulates parameter gradients and returns `dL/d(input)` as a view.
    pub fn backward_view(&mut self, grad_out: MatRef<'_, T>) -> MatRef<'_, T> {
        self.backward_impl(grad_out, true);
        let n = grad_out.nrows();
        self.dacts[0].as_ref().subrows(0, n)
    }

    /// Like [`backward_view`](Mlp::backward_view) but returns an owned matrix.
    pub fn backward(&mut self, grad_out: MatRef<'_, T>) -> Mat<T> {
        self.backward_view(grad_out).to_owned()
    }

    /// Backward pass that only accumulates parameter gradients (skips the
    /// input-gradient product of the first layer).
    pub fn backward_params(&mut self, grad_out: MatRef<'_, T>) {
        self.backward_impl(grad_out, false);
    }
}
