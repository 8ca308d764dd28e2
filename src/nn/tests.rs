use super::gradcheck::{EPS, TOL, check_gradient, check_loss, check_mlp, to_flat};
use super::loss::*;
use super::*;
use faer::{Mat, MatRef};
use rand::rngs::StdRng;
use rand::{RngExt, SeedableRng};

fn rand_mat(rng: &mut StdRng, n: usize, m: usize, scale: f64) -> Mat<f64> {
    Mat::from_fn(n, m, |_, _| rng.random_range(-scale..scale))
}

/// `L = Σ R ⊙ Y + ½ Σ Y²`: an arbitrary upstream gradient `R + Y`.
fn probe_loss(r: Mat<f64>) -> impl Fn(MatRef<'_, f64>) -> (f64, Mat<f64>) {
    move |y| {
        let mut l = 0.0;
        let g = Mat::from_fn(y.nrows(), y.ncols(), |i, j| {
            l += r[(i, j)] * y[(i, j)] + 0.5 * y[(i, j)] * y[(i, j)];
            r[(i, j)] + y[(i, j)]
        });
        (l, g)
    }
}

/// Build a single-purpose f64 net, randomise *all* its parameters (so
/// biases / LayerNorm gains are not at their trivial init), and check it.
fn check_layers(input_dim: usize, layers: Vec<Layer>, seed: u64) {
    let mut rng = StdRng::seed_from_u64(seed);
    let mut net: Mlp<f64> = Mlp::from_layers(input_dim, layers, seed);
    let p: Vec<f64> = (0..net.num_params())
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    net.set_params_flat(&p);
    let x = rand_mat(&mut rng, 5, input_dim, 1.5);
    let r = rand_mat(&mut rng, 5, net.output_dim(), 1.0);
    let (gp, gx) = check_mlp(&net, x.as_ref(), probe_loss(r), EPS, TOL);
    eprintln!("{gp}\n{gx}");
    assert!(gp.passed(), "params {gp}");
    assert!(gx.passed(), "input {gx}");
    assert_eq!(gx.checked, 5 * input_dim);
}

#[test]
fn nn_linear_bias_gradcheck() {
    check_layers(
        4,
        vec![Layer::Linear(Linear::new(4, 3, true, Init::HeUniform))],
        1,
    );
}

#[test]
fn nn_linear_no_bias_gradcheck() {
    let l = Linear::new(4, 3, false, Init::GlorotUniform);
    assert_eq!(l.num_params(), 12);
    check_layers(4, vec![Layer::Linear(l)], 2);
}

#[test]
fn nn_relu_gradcheck() {
    check_layers(6, vec![Layer::Relu(Relu)], 3);
}

#[test]
fn nn_tanh_gradcheck() {
    check_layers(6, vec![Layer::Tanh(Tanh)], 4);
}

#[test]
fn nn_layernorm_gradcheck() {
    check_layers(7, vec![Layer::LayerNorm(LayerNorm::new(7))], 5);
}

#[test]
fn nn_mlp_end_to_end_gradcheck() {
    let mut rng = StdRng::seed_from_u64(6);
    for (act, bias, ln) in [
        (Activation::Relu, true, false),
        (Activation::Relu, true, true),
        (Activation::Tanh, false, true),
        (Activation::Tanh, true, false),
    ] {
        let net: Mlp<f64> = MlpBuilder::new(&[5, 8, 7, 3])
            .activation(act)
            .bias(bias)
            .layer_norm_tanh_output(ln)
            .build(7);
        let x = rand_mat(&mut rng, 6, 5, 1.0);
        let t = rand_mat(&mut rng, 6, 3, 1.0);
        let loss = move |y: MatRef<'_, f64>| mse(y, t.as_ref());
        let (gp, gx) = check_mlp(&net, x.as_ref(), loss, EPS, TOL);
        assert!(gp.passed(), "{act:?} bias={bias} ln={ln} params {gp}");
        assert!(gx.passed(), "{act:?} bias={bias} ln={ln} input {gx}");
    }
}

#[test]
fn nn_param_counts() {
    let b = MlpBuilder::new(&[121, 256, 256, 5]);
    let net: Mlp<f32> = b.clone().build(0);
    let w = 121 * 256 + 256 * 256 + 256 * 5;
    assert_eq!(net.num_weights(), w);
    assert_eq!(net.num_params(), w + 256 + 256 + 5);
    let net: Mlp<f32> = b.bias(false).layer_norm_tanh_output(true).build(0);
    assert_eq!(net.num_weights(), w);
    assert_eq!(net.num_params(), w + 2 * 5);
}

#[test]
fn nn_f32_backward_matches_f64() {
    let mut rng = StdRng::seed_from_u64(8);
    let net32: Mlp<f32> = MlpBuilder::new(&[6, 16, 4])
        .layer_norm_tanh_output(true)
        .build(9);
    let net64: Mlp<f64> = MlpBuilder::new(&[6, 16, 4])
        .layer_norm_tanh_output(true)
        .build(9);
    for (a, b) in net32.params().iter().zip(net64.params()) {
        assert!((*a as f64 - b).abs() < 1e-6);
    }
    let x = rand_mat(&mut rng, 10, 6, 1.0);
    let t = rand_mat(&mut rng, 10, 4, 1.0);
    let mut n64 = net32.cast::<f64>();
    let mut n32 = net32.clone();
    let (_, g64) = mse(n64.forward(x.as_ref()).as_ref(), t.as_ref());
    n64.backward_params(g64.as_ref());
    let x32 = Mat::<f32>::from_fn(10, 6, |i, j| x[(i, j)] as f32);
    let t32 = Mat::<f32>::from_fn(10, 4, |i, j| t[(i, j)] as f32);
    let (_, g32) = mse(n32.forward(x32.as_ref()).as_ref(), t32.as_ref());
    n32.backward_params(g32.as_ref());
    for (a, b) in n32.grads().iter().zip(n64.grads()) {
        assert!(
            (*a as f64 - b).abs() <= 1e-4 * b.abs().max(1.0),
            "{a} vs {b}"
        );
    }
}

#[test]
fn nn_losses_gradcheck() {
    let mut rng = StdRng::seed_from_u64(10);
    let p = rand_mat(&mut rng, 6, 4, 3.0);
    let t = rand_mat(&mut rng, 6, 4, 3.0);
    let r = check_loss(|y| mse(y, t.as_ref()), p.as_ref(), EPS, TOL);
    assert!(r.passed(), "mse {r}");
    // Residuals in [-6, 6] exercise both Huber branches.
    for delta in [1.0, 0.5, 2.0] {
        let r = check_loss(|y| huber(y, t.as_ref(), delta), p.as_ref(), EPS, TOL);
        assert!(r.passed(), "huber {delta} {r}");
    }
    let labels = [0, 3, 1, 2, 3, 0];
    let r = check_loss(|y| softmax_cross_entropy(y, &labels), p.as_ref(), EPS, TOL);
    assert!(r.passed(), "ce {r}");
    let probs = softmax_rows(t.as_ref());
    let r = check_loss(
        |y| soft_cross_entropy(y, probs.as_ref()),
        p.as_ref(),
        EPS,
        TOL,
    );
    assert!(r.passed(), "soft ce {r}");
    let targets: Vec<f64> = (0..6).map(|_| rng.random_range(-4.0..4.0)).collect();
    for kind in [TdLoss::Mse, TdLoss::SMOOTH_L1, TdLoss::Huber { delta: 0.3 }] {
        let r = check_loss(
            |y| q_gather_loss(y, &labels, &targets, kind),
            p.as_ref(),
            EPS,
            TOL,
        );
        assert!(r.passed(), "q-gather {kind:?} {r}");
        let (_, g) = q_gather_loss(p.as_ref(), &labels, &targets, kind);
        for i in 0..6 {
            for j in 0..4 {
                if j != labels[i] {
                    assert_eq!(g[(i, j)], 0.0);
                }
            }
        }
    }
}

#[test]
fn nn_loss_values() {
    let p = Mat::from_fn(2, 2, |i, j| (i + 2 * j) as f64); // [[0,2],[1,3]]
    let t = Mat::<f64>::zeros(2, 2);
    assert!((mse(p.as_ref(), t.as_ref()).0 - (0.0 + 4.0 + 1.0 + 9.0) / 4.0).abs() < 1e-12);
    // smooth L1: 0, 1.5, 0.5, 2.5
    assert!((huber(p.as_ref(), t.as_ref(), 1.0).0 - 4.5 / 4.0).abs() < 1e-12);
    let s = softmax_rows(p.as_ref());
    for i in 0..2 {
        assert!((s[(i, 0)] + s[(i, 1)] - 1.0).abs() < 1e-12);
    }
    let ls = log_softmax_rows(p.as_ref());
    assert!((ls[(0, 0)] - s[(0, 0)].ln()).abs() < 1e-12);
    let (ce, _) = softmax_cross_entropy(p.as_ref(), &[1, 0]);
    assert!((ce - 0.5 * (-ls[(0, 1)] - ls[(1, 0)])).abs() < 1e-12);
    let (m, a) = max_rows(p.as_ref());
    assert_eq!((m, a), (vec![2.0, 3.0], vec![1, 1]));
    assert_eq!(gather(p.as_ref(), &[0, 1]), vec![0.0, 3.0]);
    // Stable for large logits.
    let big = Mat::from_fn(1, 2, |_, j| 1000.0 * j as f64);
    assert!(log_softmax_rows(big.as_ref())[(0, 0)].is_finite());
}

#[test]
fn nn_gradcheck_rejects_wrong_gradients() {
    // A slightly wrong analytic gradient of a correct network.
    let mut rng = StdRng::seed_from_u64(11);
    let net: Mlp<f64> = MlpBuilder::new(&[3, 5, 2]).build(12);
    let x = rand_mat(&mut rng, 4, 3, 1.0);
    let t = rand_mat(&mut rng, 4, 2, 1.0);
    let mut work = net.clone();
    let (_, g) = mse(work.forward(x.as_ref()).as_ref(), t.as_ref());
    work.backward_params(g.as_ref());
    let mut grads = work.grads().to_vec();
    let f = |p: &[f64]| {
        let mut n = net.clone();
        n.set_params_flat(p);
        mse(n.predict(x.as_ref()).as_ref(), t.as_ref()).0
    };
    let ok = check_gradient(f, net.params(), &grads, EPS, TOL);
    assert!(ok.passed(), "{ok}");
    grads[7] += 1e-3;
    let bad = check_gradient(f, net.params(), &grads, EPS, TOL);
    assert!(!bad.passed(), "{bad}");
    assert_eq!(bad.worst_index, 7);

    // A plausible-looking but wrong derivative: d tanh = 1 - y instead of 1 - y².
    let x: Vec<f64> = (0..8).map(|_| rng.random_range(-2.0..2.0)).collect();
    let wrong: Vec<f64> = x.iter().map(|v| 1.0 - v.tanh()).collect();
    let right: Vec<f64> = x.iter().map(|v| 1.0 - v.tanh().powi(2)).collect();
    let f = |v: &[f64]| v.iter().map(|v| v.tanh()).sum::<f64>();
    assert!(check_gradient(f, &x, &right, EPS, TOL).passed());
    assert!(!check_gradient(f, &x, &wrong, EPS, TOL).passed());
    // NaN gradients fail too.
    let nan = vec![f64::NAN; 8];
    assert!(!check_gradient(f, &x, &nan, EPS, TOL).passed());
    let mut one_nan = right.clone();
    one_nan[0] = f64::NAN;
    let r = check_gradient(f, &x, &one_nan, EPS, TOL);
    assert!(!r.passed() && r.worst_index == 0, "{r}");
}

#[test]
fn nn_same_seed_same_params() {
    let b = MlpBuilder::new(&[121, 32, 5]).layer_norm_tanh_output(true);
    let a: Mlp<f32> = b.build(42);
    let c: Mlp<f32> = b.build(42);
    let d: Mlp<f32> = b.build(43);
    assert_eq!(a.params(), c.params());
    assert_ne!(a.params(), d.params());
}

fn one_hot_table(seed: u64) -> (Mat<f32>, Mat<f32>) {
    let mut rng = StdRng::seed_from_u64(seed);
    let x = Mat::from_fn(121, 121, |i, j| if i == j { 1.0 } else { 0.0 });
    let t = Mat::from_fn(121, 5, |_, _| rng.random_range(-1.0..1.0));
    (x, t)
}

#[test]
fn nn_adam_fits_one_hot_table() {
    let (x, t) = one_hot_table(13);
    let mut net: Mlp<f32> = MlpBuilder::new(&[121, 64, 5]).build(14);
    let mut opt = Adam::for_mlp(&net, 1e-2).with_clip_norm(10.0);
    let first = mse(net.predict(x.as_ref()).as_ref(), t.as_ref()).0;
    let mut last = first;
    for _ in 0..500 {
        net.zero_grad();
        let (l, g) = mse(net.forward_view(x.as_ref()), t.as_ref());
        net.backward_params(g.as_ref());
        opt.step(&mut net);
        last = l;
    }
    let fin = mse(net.predict(x.as_ref()).as_ref(), t.as_ref()).0;
    assert!(first > 0.1, "{first}");
    assert!(fin < 1e-4, "loss {first} -> {last} -> {fin}");
    assert_eq!(opt.steps(), 500);
}

#[test]
fn nn_adam_clipping_and_first_step() {
    // First Adam step moves every parameter by ≈ lr·sign(g).
    let mut p = vec![0.0f64; 3];
    let g = vec![3.0, -0.5, 1e-3];
    let mut opt = Adam::<f64>::new(3, 0.1);
    let norm = opt.step_slices(&mut p, &g);
    assert!((norm - (9.0f64 + 0.25 + 1e-6).sqrt()).abs() < 1e-12);
    for (p, g) in p.iter().zip(&g) {
        assert!((p + 0.1 * g.signum()).abs() < 1e-4, "{p}");
    }
    // Clipping scales the gradient but Adam is scale-invariant: same step.
    let mut q = vec![0.0f64; 3];
    let mut opt = Adam::<f64>::new(3, 0.1).with_clip_norm(0.01);
    opt.step_slices(&mut q, &g);
    for (p, q) in p.iter().zip(&q) {
        assert!((p - q).abs() < 1e-3);
    }
}

#[test]
fn nn_polyak_and_hard_copy() {
    let online: Mlp<f32> = MlpBuilder::new(&[4, 8, 2]).build(1);
    let mut target: Mlp<f32> = MlpBuilder::new(&[4, 8, 2]).build(2);
    let before = target.params_flat();
    polyak(&mut target, &online, 0.25);
    for ((t, b), o) in target.params().iter().zip(&before).zip(online.params()) {
        assert!((t - (0.75 * b + 0.25 * o)).abs() < 1e-6);
    }
    hard_copy(&mut target, &online);
    assert_eq!(target.params(), online.params());
    let clone = online.clone();
    assert_eq!(clone.params(), online.params());
}

#[test]
fn nn_forward_predict_agree_and_batch_resize() {
    let mut rng = StdRng::seed_from_u64(15);
    let mut net: Mlp<f64> = MlpBuilder::new(&[3, 6, 2])
        .layer_norm_tanh_output(true)
        .build(3);
    for n in [4, 9, 1] {
        let x = rand_mat(&mut rng, n, 3, 1.0);
        let a = net.forward(x.as_ref());
        let b = net.predict(x.as_ref());
        assert_eq!(to_flat(a.as_ref()), to_flat(b.as_ref()));
        let gx = net.backward(Mat::<f64>::ones(n, 2).as_ref());
        assert_eq!((gx.nrows(), gx.ncols()), (n, 3));
    }
}

/// `cargo test --release nn_bench -- --ignored --nocapture`
#[test]
#[ignore]
fn nn_bench_steps_per_sec() {
    use std::time::Instant;
    let mut rng = StdRng::seed_from_u64(0);
    let mut net: Mlp<f32> = MlpBuilder::new(&[121, 256, 256, 5]).build(0);
    let mut opt = Adam::for_mlp(&net, 1e-3);
    let x = Mat::<f32>::from_fn(256, 121, |i, j| if (i * 7) % 121 == j { 1.0 } else { 0.0 });
    let actions: Vec<usize> = (0..256).map(|_| rng.random_range(0..5)).collect();
    let targets: Vec<f32> = (0..256).map(|_| rng.random_range(-1.0..1.0)).collect();
    let mut step = |net: &mut Mlp<f32>| {
        net.zero_grad();
        let (_, g) = q_gather_loss(
            net.forward_view(x.as_ref()),
            &actions,
            &targets,
            TdLoss::SMOOTH_L1,
        );
        net.backward_params(g.as_ref());
        opt.step(net);
    };
    for _ in 0..50 {
        step(&mut net);
    }
    let n = 1000;
    let t0 = Instant::now();
    for _ in 0..n {
        step(&mut net);
    }
    let dt = t0.elapsed().as_secs_f64();
    println!(
        "121-256-256-5, batch 256, fwd+bwd+Adam: {:.1} steps/s",
        n as f64 / dt
    );
}

#[test]
fn nn_chained_encoder_head_gradcheck() {
    // head(enc(x)): the head's input gradient drives the encoder's backward.
    let mut rng = StdRng::seed_from_u64(16);
    let enc: Mlp<f64> = MlpBuilder::new(&[4, 6, 3])
        .layer_norm_tanh_output(true)
        .build(17);
    let head: Mlp<f64> = MlpBuilder::new(&[3, 5, 2]).build(18);
    let x = rand_mat(&mut rng, 5, 4, 1.0);
    let t = rand_mat(&mut rng, 5, 2, 1.0);
    let (mut e, mut h) = (enc.clone(), head.clone());
    let z = e.forward(x.as_ref());
    let (_, g) = mse(h.forward(z.as_ref()).as_ref(), t.as_ref());
    let gz = h.backward(g.as_ref());
    e.backward_params(gz.as_ref());
    let f = |p: &[f64]| {
        let mut e = enc.clone();
        e.set_params_flat(p);
        mse(
            head.predict(e.predict(x.as_ref()).as_ref()).as_ref(),
            t.as_ref(),
        )
        .0
    };
    let r = check_gradient(f, enc.params(), e.grads(), EPS, TOL);
    assert!(r.passed(), "{r}");
}

#[test]
fn nn_one_hot_input_is_bit_identical_to_the_dense_product() {
    let hot = vec![7, 0, 120, 33, 5, 64, 2];
    let x = Mat::<f32>::from_fn(hot.len(), 121, |i, j| if hot[i] == j { 1.0 } else { 0.0 });
    let mut dense: Mlp<f32> = MlpBuilder::new(&[121, 32, 16, 5]).build(3);
    let mut sparse = dense.clone();
    let dy = Mat::<f32>::from_fn(hot.len(), 5, |i, j| ((i * 5 + j) as f32 - 17.0) * 0.013);
    let bits = |m: MatRef<'_, f32>| -> Vec<u32> {
        (0..m.ncols())
            .flat_map(|j| (0..m.nrows()).map(move |i| m[(i, j)].to_bits()))
            .collect()
    };
    assert_eq!(
        bits(dense.predict(x.as_ref()).as_ref()),
        bits(sparse.predict_one_hot(&hot).as_ref())
    );
    dense.zero_grad();
    sparse.zero_grad();
    let a = bits(dense.forward_view(x.as_ref()));
    let b = bits(sparse.forward_one_hot(&hot));
    assert_eq!(a, b);
    dense.backward_params(dy.as_ref());
    sparse.backward_params(dy.as_ref());
    let gb = |g: &[f32]| g.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    assert_eq!(gb(dense.grads()), gb(sparse.grads()));
    assert!(dense.grads().iter().any(|&g| g != 0.0));
    // With the input gradient wanted, the one-hot input is materialised: same results.
    sparse.forward_one_hot(&hot);
    dense.forward_view(x.as_ref());
    assert_eq!(
        bits(dense.backward(dy.as_ref()).as_ref()),
        bits(sparse.backward(dy.as_ref()).as_ref())
    );
}

#[test]
fn nn_tanh_f32_is_accurate() {
    // Every f32 in [-10, 10] on a fine grid, and the clamp and small-|x| branches.
    let mut worst: f64 = 0.0;
    let mut i = -1_000_000i32;
    while i <= 1_000_000 {
        let x = i as f32 * 1e-5;
        let exact = (x as f64).tanh();
        let got = tanh_f32(x) as f64;
        // Error in units of f32's spacing at the exact value (ulps).
        let ulp = (f32::EPSILON as f64) * exact.abs().max(f32::MIN_POSITIVE as f64);
        worst = worst.max((got - exact).abs() / ulp);
        assert!(got.abs() <= 1.0, "tanh_f32({x}) = {got} outside [-1, 1]");
        assert_eq!(tanh_f32(-x), -tanh_f32(x), "tanh_f32 is odd at {x}");
        i += 7;
    }
    assert!(worst < 4.0, "tanh_f32: {worst} ulps");
    assert_eq!(tanh_f32(50.0), 1.0);
    assert_eq!(tanh_f32(-1e30), -1.0);
    assert_eq!(tanh_f32(1e-7), 1e-7);
    assert!(tanh_f32(f32::NAN).is_nan());
}

#[test]
fn nn_one_hot_block_with_dense_tail_matches_the_dense_input() {
    // Rows [e_hot, tail] with repeated indices (a state-major sweep repeats every state once
    // per latent), in f64 so only rounding can separate the two paths; through the ntanh
    // block (Linear -> LayerNorm -> Tanh) the FB forward network uses.
    let mut rng = StdRng::seed_from_u64(11);
    let hot = vec![3, 0, 9, 3, 5, 9, 9, 1];
    let tail = rand_mat(&mut rng, hot.len(), 4, 1.0);
    let x = Mat::<f64>::from_fn(hot.len(), 14, |i, j| {
        if j < 10 {
            if hot[i] == j { 1.0 } else { 0.0 }
        } else {
            tail[(i, j - 10)]
        }
    });
    let layers = vec![
        Layer::Linear(Linear::new(14, 12, true, Init::GlorotUniform)),
        Layer::LayerNorm(LayerNorm::new(12)),
        Layer::Tanh(Tanh),
        Layer::Linear(Linear::new(12, 6, true, Init::HeUniform)),
    ];
    let mut dense: Mlp<f64> = Mlp::from_layers(14, layers, 5);
    let mut sparse = dense.clone();
    let dy = rand_mat(&mut rng, hot.len(), 6, 1.0);
    let close = |a: MatRef<'_, f64>, b: MatRef<'_, f64>| {
        assert_eq!((a.nrows(), a.ncols()), (b.nrows(), b.ncols()));
        for i in 0..a.nrows() {
            for j in 0..a.ncols() {
                assert!((a[(i, j)] - b[(i, j)]).abs() < 1e-12, "({i}, {j})");
            }
        }
    };
    close(
        dense.predict(x.as_ref()).as_ref(),
        sparse.predict_hot(&hot, tail.as_ref()).as_ref(),
    );
    dense.zero_grad();
    sparse.zero_grad();
    let a = dense.forward_view(x.as_ref()).to_owned();
    close(a.as_ref(), sparse.forward_hot(&hot, tail.as_ref()));
    dense.backward_params(dy.as_ref());
    sparse.backward_params(dy.as_ref());
    let (gd, gs) = (dense.grads().to_vec(), sparse.grads().to_vec());
    assert!(gd.iter().any(|&g| g.abs() > 1e-3));
    for (k, (d, s)) in gd.iter().zip(&gs).enumerate() {
        assert!(
            (d - s).abs() < 1e-12,
            "gradient {k}: dense {d}, one-hot block {s}"
        );
    }
    // The input gradient materialises the one-hot block beside the kept tail.
    sparse.forward_hot(&hot, tail.as_ref());
    dense.forward_view(x.as_ref());
    close(
        dense.backward(dy.as_ref()).as_ref(),
        sparse.backward(dy.as_ref()).as_ref(),
    );
}

/// Two ones per row (`one-hot(s) ++ one-hot(g)`, GCRL's input) through `forward_multi_hot`: the
/// forward pass is bit for bit the dense one, the weight gradients equal the product's up to
/// rounding (a weight row sums several rows' terms), and a wrong column breaks both.
#[test]
fn nn_multi_hot_rows_match_the_dense_input() {
    let mut rng = StdRng::seed_from_u64(41);
    let (n_s, rows) = (9, 27);
    let hot: Vec<usize> = (0..rows)
        .flat_map(|r| [r % n_s, n_s + (r / n_s + r) % n_s])
        .collect();
    let x = Mat::from_fn(rows, 2 * n_s, |i, j| {
        if hot[2 * i] == j || hot[2 * i + 1] == j {
            1.0f32
        } else {
            0.0
        }
    });
    let mut dense: Mlp<f32> = MlpBuilder::new(&[2 * n_s, 16, 16, 5]).build(3);
    let mut sparse = dense.clone();
    let dy = Mat::from_fn(rows, 5, |_, _| rng.random_range(-1.0f32..1.0));
    dense.zero_grad();
    sparse.zero_grad();
    let a = dense.forward_view(x.as_ref()).to_owned();
    let b = sparse.forward_multi_hot(&hot, 2).to_owned();
    assert!(
        a.as_ref() == b.as_ref(),
        "forward differs from the dense pass"
    );
    dense.backward_params(dy.as_ref());
    sparse.backward_params(dy.as_ref());
    let worst = dense
        .grads()
        .iter()
        .zip(sparse.grads())
        .map(|(d, s)| (d - s).abs())
        .fold(0.0f32, f32::max);
    assert!(worst < 1e-5, "weight gradients differ by {worst}");
    assert!(dense.grads().iter().any(|g| g.abs() > 1e-2));
    // A goal column shifted by one: the outputs and gradients move.
    let mut wrong = hot.clone();
    wrong[1] = n_s + (wrong[1] + 1 - n_s) % n_s;
    let mut broken = dense.clone();
    broken.zero_grad();
    let c = broken.forward_multi_hot(&wrong, 2).to_owned();
    assert!(c.as_ref() != a.as_ref());
}

/// Rows in groups sharing one dense tail (a sweep's latent over every state): the first layer's
/// tail product formed once per group gives the whole product's output bit for bit; a wrong
/// group size reads other rows' tails.
#[test]
fn nn_tied_tail_rows_match_the_whole_product() {
    let mut rng = StdRng::seed_from_u64(43);
    let (cells, groups, d) = (7, 3, 5);
    let hot: Vec<usize> = (0..groups).flat_map(|_| 0..cells).collect();
    let latents: Vec<Vec<f32>> = (0..groups)
        .map(|_| (0..d).map(|_| rng.random_range(-1.0f32..1.0)).collect())
        .collect();
    let tail = Mat::from_fn(groups * cells, d, |i, k| latents[i / cells][k]);
    let mut net: Mlp<f32> = MlpBuilder::new(&[cells + d, 16, 6]).build(9);
    let whole = net.forward_hot(&hot, tail.as_ref()).to_owned();
    let tied = net.forward_hot_tied(&hot, tail.as_ref(), cells).to_owned();
    assert!(
        whole.as_ref() == tied.as_ref(),
        "tied tail differs from the product"
    );
    let wrong = net
        .forward_hot_tied(&hot, tail.as_ref(), 3 * cells)
        .to_owned();
    assert!(wrong.as_ref() != whole.as_ref());
}
