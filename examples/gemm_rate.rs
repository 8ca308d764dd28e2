//! The `f32` matrix-product rate of faer (single thread, the networks' `Par::Seq`) at the
//! shapes the lab's networks multiply, beside a large square product: how close the training
//! arithmetic already runs to the core's peak. Writes `results/gemm_rate.csv`
//! (`shape,m,k,n,gflops` with the median of 7 timings of a batch of products).
//!
//! `cargo run --release --example gemm_rate [-- OUT.csv]`
use faer::linalg::matmul::matmul;
use faer::{Accum, Mat, Par};
use std::time::Instant;

/// Median GFLOP/s of `C = A B` with `A` `m x k`, `B` `k x n`.
fn rate(m: usize, k: usize, n: usize) -> f64 {
    let a = Mat::<f32>::from_fn(m, k, |i, j| ((i * 7 + j * 3) % 11) as f32 * 0.1);
    let b = Mat::<f32>::from_fn(k, n, |i, j| ((i * 5 + j) % 13) as f32 * 0.1);
    let mut c = Mat::<f32>::zeros(m, n);
    let flops = 2.0 * (m * k * n) as f64;
    let reps = (1e9 / flops) as usize + 1;
    let mut rates: Vec<f64> = (0..7)
        .map(|_| {
            let t = Instant::now();
            for _ in 0..reps {
                matmul(
                    c.as_mut(),
                    Accum::Replace,
                    a.as_ref(),
                    b.as_ref(),
                    1.0f32,
                    Par::Seq,
                );
            }
            flops * reps as f64 / t.elapsed().as_secs_f64() / 1e9
        })
        .collect();
    rates.sort_by(f64::total_cmp);
    rates[3]
}

fn main() {
    let out = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "results/gemm_rate.csv".into());
    let shapes = [
        (
            "RL double DQN, hidden layer (68 cells, 64 wide)",
            68,
            64,
            64,
        ),
        (
            "X+RL head, first layer (68 cells, d = 50, 128 wide)",
            68,
            50,
            128,
        ),
        (
            "FB sweep, hidden layer (5 latents x 68 cells, 192 wide)",
            340,
            192,
            192,
        ),
        (
            "FB sweep, output layer (2 heads x 5 actions x d = 50)",
            340,
            192,
            500,
        ),
        (
            "sf sweep, hidden layer (5 latents x 68 cells, 128 wide)",
            340,
            128,
            128,
        ),
        ("square 1024 (reference)", 1024, 1024, 1024),
    ];
    let mut csv = String::from("shape,m,k,n,gflops\n");
    for (name, m, k, n) in shapes {
        let g = rate(m, k, n);
        println!("{name}: {m}x{k}x{n}: {g:.1} GFLOP/s");
        csv.push_str(&format!("\"{name}\",{m},{k},{n},{g:.1}\n"));
    }
    if let Err(e) = urlab::io::write_atomic(std::path::Path::new(&out), csv.as_bytes()) {
        eprintln!("{e}");
        std::process::exit(2);
    }
    println!("wrote {out}");
}
