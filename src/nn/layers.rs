//! Layer types. Layers are stateless shape descriptions: parameters come in as
//! a slice of the owning network's slab, and the backward pass receives the
//! layer's input `x` and output `y` saved by the forward pass.
//!
//! Forward formulas and gradients are listed in the [module docs](super).

use super::{Scalar, c};
use faer::linalg::matmul::matmul;
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::{Accum, Mat, MatMut, MatRef, Par, unzip, zip};
use rand::RngExt;
use rand::rngs::StdRng;

/// Column `j` of `m` as a slice (callers check `m.row_stride() == 1`).
fn col<T>(m: MatRef<'_, T>, j: usize) -> &[T] {
    m.col(j).try_as_col_major().map_or(&[], |c| c.as_slice())
}

/// Column `j` of `m` as a mutable slice (callers check `m.row_stride() == 1`).
fn col_mut<T>(m: MatMut<'_, T>, j: usize) -> &mut [T] {
    m.col_mut(j)
        .try_as_col_major_mut()
        .map_or(&mut [], |c| c.as_slice_mut())
}

/// Whether every column of these matrices is a contiguous slice (then the elementwise loops
/// below run on slices and vectorise; otherwise they go entry by entry through faer's `zip!`,
/// with the same results).
fn contiguous<T>(ms: &[MatRef<'_, T>]) -> bool {
    ms.iter().all(|m| m.row_stride() == 1 || m.nrows() <= 1)
}

/// Weight initialisation scheme for [`Linear`] (biases start at zero).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Init {
    /// `U(-a, a)`, `a = sqrt(6 / fan_in)` (He/Kaiming uniform, for ReLU).
    HeUniform,
    /// `U(-a, a)`, `a = sqrt(6 / (fan_in + fan_out))` (Glorot/Xavier uniform).
    GlorotUniform,
    /// `U(-a, a)`, `a = 1 / sqrt(fan_in)` (PyTorch's `nn.Linear` default).
    LecunUniform,
}

/// Fully connected layer `Y = X W + 1 bᵀ`.
///
/// Slab layout: `W` (`fan_in x fan_out`, column-major) then `b` (`fan_out`)
/// if `bias`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Linear {
    pub fan_in: usize,
    pub fan_out: usize,
    pub bias: bool,
    pub init: Init,
}

impl Linear {
    pub fn new(fan_in: usize, fan_out: usize, bias: bool, init: Init) -> Self {
        Self {
            fan_in,
            fan_out,
            bias,
            init,
        }
    }

    pub fn num_weights(&self) -> usize {
        self.fan_in * self.fan_out
    }

    pub fn num_params(&self) -> usize {
        self.num_weights() + if self.bias { self.fan_out } else { 0 }
    }

    /// The weight matrix view into this layer's parameter slice.
    pub fn weight<'a, T: Scalar>(&self, p: &'a [T]) -> MatRef<'a, T> {
        MatRef::from_column_major_slice(&p[..self.num_weights()], self.fan_in, self.fan_out)
    }

    pub fn init<T: Scalar>(&self, p: &mut [T], rng: &mut StdRng) {
        let (fi, fo) = (self.fan_in as f64, self.fan_out as f64);
        let a = match self.init {
            Init::HeUniform => (6.0 / fi).sqrt(),
            Init::GlorotUniform => (6.0 / (fi + fo)).sqrt(),
            Init::LecunUniform => 1.0 / fi.sqrt(),
        };
        let nw = self.num_weights();
        for w in &mut p[..nw] {
            *w = c(rng.random_range(-a..a));
        }
        for b in &mut p[nw..] {
            *b = c(0.0);
        }
    }

    pub fn forward<T: Scalar>(&self, p: &[T], x: MatRef<'_, T>, mut y: MatMut<'_, T>) {
        assert_eq!(x.ncols(), self.fan_in, "Linear: input width");
        matmul(
            y.rb_mut(),
            Accum::Replace,
            x,
            self.weight(p),
            c(1.0),
            Par::Seq,
        );
        self.add_bias(p, y);
    }

    /// `Y += 1 bᵀ` when the layer has a bias (column by column, on slices when contiguous).
    fn add_bias<T: Scalar>(&self, p: &[T], mut y: MatMut<'_, T>) {
        if self.bias {
            let b = &p[self.num_weights()..];
            let fast = contiguous(&[y.rb()]);
            for (j, &bj) in b.iter().enumerate() {
                if fast {
                    col_mut(y.rb_mut(), j).iter_mut().for_each(|v| *v += bj);
                } else {
                    zip!(y.rb_mut().col_mut(j)).for_each(|unzip!(v)| *v += bj);
                }
            }
        }
    }

    /// [`Linear::forward`] for the input whose row `i` is `[h_i, tail_i]`: a block of
    /// `fan_in - tail.ncols()` columns holding `per_row` ones at the columns
    /// `hot[i * per_row..(i + 1) * per_row]` and zeros elsewhere, then the dense
    /// `tail`. Row `i` of `Y` is the sum of those rows of `W` (left to right) plus `tail_i W_tail`
    /// plus `b`. Without a tail (`tail.ncols() == 0`) and with `per_row <= 2` this is bit for
    /// bit what the product gives (the `0 w` terms add exact zeros, and a sum of two terms is
    /// rounded once in any order); with a tail the sum is the same up to rounding (the hot
    /// rows are added before the tail's product).
    ///
    /// With `per_tail > 1` the rows come in groups of `per_tail` consecutive rows whose tails
    /// are equal (a latent shared by every state of a sweep): the tail's product is formed once
    /// per group and added to each row of it (each row's sum the same as the whole product's).
    pub fn forward_hot<T: Scalar>(
        &self,
        p: &[T],
        hot: &[usize],
        per_row: usize,
        tail: MatRef<'_, T>,
        per_tail: usize,
        mut y: MatMut<'_, T>,
    ) {
        let w = self.weight(p);
        let n_hot = self.fan_in - tail.ncols();
        assert!(per_row >= 1, "Linear: no hot column per row");
        assert_eq!(
            hot.len(),
            per_row * y.nrows(),
            "Linear: hot columns per row"
        );
        assert!(
            hot.iter().all(|&k| k < n_hot),
            "Linear: one-hot index outside its block"
        );
        let fast = contiguous(&[y.rb()]);
        let identity = is_identity(hot, per_row);
        for j in 0..self.fan_out {
            let wc = &p[j * self.fan_in..j * self.fan_in + n_hot];
            let row = |i: usize| -> T {
                let cols = &hot[i * per_row..(i + 1) * per_row];
                cols[1..].iter().fold(wc[cols[0]], |acc, &k| acc + wc[k])
            };
            if fast {
                let yc = col_mut(y.rb_mut(), j);
                if identity {
                    yc.copy_from_slice(&wc[..yc.len()]);
                } else if per_row == 1 {
                    yc.iter_mut().zip(hot).for_each(|(v, &k)| *v = wc[k]);
                } else {
                    yc.iter_mut().enumerate().for_each(|(i, v)| *v = row(i));
                }
            } else {
                let mut yc = y.rb_mut().col_mut(j);
                for i in 0..yc.nrows() {
                    yc[i] = row(i);
                }
            }
        }
        if tail.ncols() > 0 && per_tail > 1 {
            let n = y.nrows();
            assert_eq!(n % per_tail, 0, "Linear: rows per shared tail");
            let groups = n / per_tail;
            let mut distinct = padded_zeros::<T>(groups, tail.ncols());
            for t in 0..tail.ncols() {
                for g in 0..groups {
                    distinct[(g, t)] = tail[(g * per_tail, t)];
                }
            }
            let mut shared = padded_zeros::<T>(groups, self.fan_out);
            matmul(
                shared.as_mut().subrows_mut(0, groups),
                Accum::Replace,
                distinct.as_ref().subrows(0, groups),
                w.subrows(n_hot, tail.ncols()),
                c(1.0),
                Par::Seq,
            );
            for j in 0..self.fan_out {
                let sc = &col(shared.as_ref(), j)[..groups];
                if fast {
                    let yc = col_mut(y.rb_mut(), j);
                    for (g, &v) in sc.iter().enumerate() {
                        yc[g * per_tail..(g + 1) * per_tail]
                            .iter_mut()
                            .for_each(|x| *x += v);
                    }
                } else {
                    for i in 0..n {
                        y[(i, j)] += sc[i / per_tail];
                    }
                }
            }
        } else if tail.ncols() > 0 {
            matmul(
                y.rb_mut(),
                Accum::Add,
                tail,
                w.subrows(n_hot, tail.ncols()),
                c(1.0),
                Par::Seq,
            );
        }
        self.add_bias(p, y);
    }

    /// The parameter gradients of [`Linear::backward`] for the input of
    /// [`Linear::forward_hot`]: `dW[k, :] += dY[i, :]` for each hot column `k` of row `i`, rows
    /// in ascending order (the product's nonzero terms; bit for bit the product's when every
    /// column is hot in at most one row, as for distinct one-hot rows), `dW_tail += tailᵀ dY`.
    pub fn backward_params_hot<T: Scalar>(
        &self,
        g: &mut [T],
        hot: &[usize],
        per_row: usize,
        tail: MatRef<'_, T>,
        dy: MatRef<'_, T>,
    ) {
        let nw = self.num_weights();
        let n_hot = self.fan_in - tail.ncols();
        let (gw, gb) = g.split_at_mut(nw);
        let identity = is_identity(hot, per_row) && contiguous(&[dy]);
        for j in 0..self.fan_out {
            let (gcol, dcol) = (&mut gw[j * self.fan_in..(j + 1) * self.fan_in], dy.col(j));
            if identity {
                let dcol = col(dy, j);
                gcol[..dcol.len()]
                    .iter_mut()
                    .zip(dcol)
                    .for_each(|(g, &d)| *g += d);
                continue;
            }
            for (cols, i) in hot.chunks_exact(per_row).zip(0..dy.nrows()) {
                for &k in cols {
                    gcol[k] += dcol[i];
                }
            }
        }
        if tail.ncols() > 0 {
            let gw = MatMut::from_column_major_slice_mut(gw, self.fan_in, self.fan_out);
            matmul(
                gw.subrows_mut(n_hot, tail.ncols()),
                Accum::Add,
                tail.transpose(),
                dy,
                c(1.0),
                Par::Seq,
            );
        }
        if self.bias {
            column_sums_into(dy, gb);
        }
    }

    pub fn backward<T: Scalar>(
        &self,
        p: &[T],
        g: &mut [T],
        x: MatRef<'_, T>,
        dy: MatRef<'_, T>,
        dx: Option<MatMut<'_, T>>,
    ) {
        let nw = self.num_weights();
        let (gw, gb) = g.split_at_mut(nw);
        let gw = MatMut::from_column_major_slice_mut(gw, self.fan_in, self.fan_out);
        matmul(gw, Accum::Add, x.transpose(), dy, c(1.0), Par::Seq);
        if self.bias {
            column_sums_into(dy, gb);
        }
        if let Some(dx) = dx {
            matmul(
                dx,
                Accum::Replace,
                dy,
                self.weight(p).transpose(),
                c(1.0),
                Par::Seq,
            );
        }
    }
}

/// Rows are padded to a multiple of this many elements (64 bytes of `f32`).
const ROW_PAD: usize = 16;

/// An `n x d` zero matrix with `n` rounded up to a multiple of `ROW_PAD`; callers use its
/// first `n` rows. faer pads each column of a `Mat` to a SIMD multiple but leaves the padding
/// uninitialised, and its matmul kernels read that padding of the left operand; stale bytes
/// there decode as subnormal floats and slow every product 30x (measured). Allocating the
/// padding as real zero rows keeps the layout, and so every result, bit for bit the same.
pub fn padded_zeros<T: Scalar>(n: usize, d: usize) -> Mat<T> {
    Mat::zeros(n.next_multiple_of(ROW_PAD), d)
}

/// Whether row `i` of a hot block is `e_i` for every row (a column of `Y` is then a slice of
/// a weight column).
fn is_identity(hot: &[usize], per_row: usize) -> bool {
    per_row == 1 && hot.iter().enumerate().all(|(i, &k)| i == k)
}

/// `g[j] += sum_i dy[i, j]`, each column summed top to bottom from zero (the order of a plain
/// loop, so results are bit for bit those of one); eight columns at a time on slices, so the
/// eight dependency chains overlap.
fn column_sums_into<T: Scalar>(dy: MatRef<'_, T>, g: &mut [T]) {
    const LANES: usize = 8;
    let mut j0 = 0;
    if contiguous(&[dy]) {
        while j0 + LANES <= g.len() {
            let cols: [&[T]; LANES] = std::array::from_fn(|l| col(dy, j0 + l));
            let mut s: [T; LANES] = [c(0.0); LANES];
            for i in 0..dy.nrows() {
                for l in 0..LANES {
                    s[l] += cols[l][i];
                }
            }
            for l in 0..LANES {
                g[j0 + l] += s[l];
            }
            j0 += LANES;
        }
    }
    for (j, gj) in g.iter_mut().enumerate().skip(j0) {
        let mut s: T = c(0.0);
        zip!(dy.col(j)).for_each(|unzip!(v)| s += *v);
        *gj += s;
    }
}

/// Rectified linear unit `Y = max(X, 0)`.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Relu;

impl Relu {
    pub fn forward<T: Scalar>(&self, x: MatRef<'_, T>, mut y: MatMut<'_, T>) {
        let zero: T = c(0.0);
        if contiguous(&[x, y.rb()]) {
            for j in 0..x.ncols() {
                let (yc, xc) = (col_mut(y.rb_mut(), j), col(x, j));
                for (y, &x) in yc.iter_mut().zip(xc) {
                    *y = if x > zero { x } else { zero };
                }
            }
        } else {
            zip!(y, x).for_each(|unzip!(y, x)| *y = if *x > zero { *x } else { zero });
        }
    }

    /// Uses the saved output: `Y > 0 ⇔ X > 0`.
    pub fn backward<T: Scalar>(&self, y: MatRef<'_, T>, dy: MatRef<'_, T>, mut dx: MatMut<'_, T>) {
        let zero: T = c(0.0);
        if contiguous(&[y, dy, dx.rb()]) {
            for j in 0..y.ncols() {
                let (dxc, yc, dyc) = (col_mut(dx.rb_mut(), j), col(y, j), col(dy, j));
                for ((dx, &y), &dy) in dxc.iter_mut().zip(yc).zip(dyc) {
                    *dx = if y > zero { dy } else { zero };
                }
            }
        } else {
            zip!(dx, y, dy).for_each(|unzip!(dx, y, dy)| *dx = if *y > zero { *dy } else { zero });
        }
    }
}

/// Hyperbolic tangent `Y = tanh(X)`.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct Tanh;

impl Tanh {
    pub fn forward<T: Scalar>(&self, x: MatRef<'_, T>, mut y: MatMut<'_, T>) {
        if contiguous(&[x, y.rb()]) {
            for j in 0..x.ncols() {
                let (xc, yc) = (col(x, j), col_mut(y.rb_mut(), j));
                yc.iter_mut().zip(xc).for_each(|(y, x)| *y = x.tanh());
            }
        } else {
            zip!(y, x).for_each(|unzip!(y, x)| *y = x.tanh());
        }
    }

    pub fn backward<T: Scalar>(&self, y: MatRef<'_, T>, dy: MatRef<'_, T>, dx: MatMut<'_, T>) {
        let one: T = c(1.0);
        zip!(dx, y, dy).for_each(|unzip!(dx, y, dy)| *dx = *dy * (one - *y * *y));
    }
}

/// Layer normalisation over the feature axis with learnable gain `γ` and
/// bias `β` (initialised to 1 and 0). Slab layout: `γ` (`dim`) then `β` (`dim`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LayerNorm {
    pub dim: usize,
    pub eps: f64,
}

impl LayerNorm {
    pub fn new(dim: usize) -> Self {
        Self { dim, eps: 1e-5 }
    }

    pub fn num_params(&self) -> usize {
        2 * self.dim
    }

    pub fn init<T: Scalar>(&self, p: &mut [T]) {
        let (g, b) = p.split_at_mut(self.dim);
        g.fill(c(1.0));
        b.fill(c(0.0));
    }

    /// Per-row mean and reciprocal standard deviation.
    fn stats<T: Scalar>(&self, x: MatRef<'_, T>) -> (Vec<T>, Vec<T>) {
        let n = x.nrows();
        let inv_d: T = c(1.0 / self.dim as f64);
        let mut mean = vec![c::<T>(0.0); n];
        let mut var = vec![c::<T>(0.0); n];
        for j in 0..x.ncols() {
            let col = x.col(j);
            for (i, m) in mean.iter_mut().enumerate() {
                *m += col[i];
            }
        }
        mean.iter_mut().for_each(|m| *m *= inv_d);
        for j in 0..x.ncols() {
            let col = x.col(j);
            for (i, v) in var.iter_mut().enumerate() {
                let d = col[i] - mean[i];
                *v += d * d;
            }
        }
        let eps: T = c(self.eps);
        let one: T = c(1.0);
        let rstd = var
            .iter()
            .map(|&v| one / (v * inv_d + eps).sqrt())
            .collect();
        (mean, rstd)
    }

    pub fn forward<T: Scalar>(&self, p: &[T], x: MatRef<'_, T>, mut y: MatMut<'_, T>) {
        assert_eq!(x.ncols(), self.dim, "LayerNorm: input width");
        let (mean, rstd) = self.stats(x);
        let (gamma, beta) = p.split_at(self.dim);
        for j in 0..self.dim {
            let (gj, bj) = (gamma[j], beta[j]);
            let xc = x.col(j);
            let mut yc = y.rb_mut().col_mut(j);
            for i in 0..x.nrows() {
                yc[i] = gj * (xc[i] - mean[i]) * rstd[i] + bj;
            }
        }
    }

    pub fn backward<T: Scalar>(
        &self,
        p: &[T],
        g: &mut [T],
        x: MatRef<'_, T>,
        dy: MatRef<'_, T>,
        dx: Option<MatMut<'_, T>>,
    ) {
        let n = x.nrows();
        let (mean, rstd) = self.stats(x);
        let gamma = &p[..self.dim];
        let (ggamma, gbeta) = g.split_at_mut(self.dim);
        let inv_d: T = c(1.0 / self.dim as f64);
        // Row means of ĝ and ĝ ⊙ x̂.
        let mut m1 = vec![c::<T>(0.0); n];
        let mut m2 = vec![c::<T>(0.0); n];
        for j in 0..self.dim {
            let (xc, dc) = (x.col(j), dy.col(j));
            let (mut sg, mut sb): (T, T) = (c(0.0), c(0.0));
            for i in 0..n {
                let xh = (xc[i] - mean[i]) * rstd[i];
                sg += dc[i] * xh;
                sb += dc[i];
                let gh = dc[i] * gamma[j];
                m1[i] += gh;
                m2[i] += gh * xh;
            }
            ggamma[j] += sg;
            gbeta[j] += sb;
        }
        if let Some(mut dx) = dx {
            for (j, &gj) in gamma.iter().enumerate() {
                let (xc, dc) = (x.col(j), dy.col(j));
                let mut out = dx.rb_mut().col_mut(j);
                for i in 0..n {
                    let xh = (xc[i] - mean[i]) * rstd[i];
                    let gh = dc[i] * gj;
                    out[i] = rstd[i] * (gh - m1[i] * inv_d - xh * m2[i] * inv_d);
                }
            }
        }
    }
}

/// One layer of an [`Mlp`](super::Mlp).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Layer {
    Linear(Linear),
    Relu(Relu),
    Tanh(Tanh),
    LayerNorm(LayerNorm),
}

impl Layer {
    /// Trainable scalars (weights, biases, LayerNorm gain and bias).
    pub fn num_params(&self) -> usize {
        match self {
            Layer::Linear(l) => l.num_params(),
            Layer::LayerNorm(l) => l.num_params(),
            Layer::Relu(_) | Layer::Tanh(_) => 0,
        }
    }

    /// Linear weights only (no biases, no LayerNorm parameters).
    pub fn num_weights(&self) -> usize {
        match self {
            Layer::Linear(l) => l.num_weights(),
            _ => 0,
        }
    }

    /// Output width given the input width (asserts it is compatible).
    pub fn out_dim(&self, in_dim: usize) -> usize {
        match self {
            Layer::Linear(l) => {
                assert_eq!(l.fan_in, in_dim, "Linear: input width");
                l.fan_out
            }
            Layer::LayerNorm(l) => {
                assert_eq!(l.dim, in_dim, "LayerNorm: input width");
                l.dim
            }
            Layer::Relu(_) | Layer::Tanh(_) => in_dim,
        }
    }

    pub fn init<T: Scalar>(&self, p: &mut [T], rng: &mut StdRng) {
        match self {
            Layer::Linear(l) => l.init(p, rng),
            Layer::LayerNorm(l) => l.init(p),
            Layer::Relu(_) | Layer::Tanh(_) => {}
        }
    }

    pub fn forward<T: Scalar>(&self, p: &[T], x: MatRef<'_, T>, y: MatMut<'_, T>) {
        match self {
            Layer::Linear(l) => l.forward(p, x, y),
            Layer::Relu(l) => l.forward(x, y),
            Layer::Tanh(l) => l.forward(x, y),
            Layer::LayerNorm(l) => l.forward(p, x, y),
        }
    }

    /// Accumulates parameter gradients into `g` and, if `dx` is given, writes
    /// `dL/dX` into it. `x`/`y` are the input/output of the forward pass.
    pub fn backward<T: Scalar>(
        &self,
        p: &[T],
        g: &mut [T],
        x: MatRef<'_, T>,
        y: MatRef<'_, T>,
        dy: MatRef<'_, T>,
        dx: Option<MatMut<'_, T>>,
    ) {
        match self {
            Layer::Linear(l) => l.backward(p, g, x, dy, dx),
            Layer::LayerNorm(l) => l.backward(p, g, x, dy, dx),
            Layer::Relu(l) => {
                if let Some(dx) = dx {
                    l.backward(y, dy, dx)
                }
            }
            Layer::Tanh(l) => {
                if let Some(dx) = dx {
                    l.backward(y, dy, dx)
                }
            }
        }
    }
}
