//! Multi-objective evaluation: Deep Sea Treasure's exact fronts against independent
//! computations, OLS against exact value iteration at random weights, and the tabular learners.

use urlab::morl::ccs::{exact_ccs, pareto_front_undiscounted};
use urlab::morl::gpi_ls::{self, Method, MorlParams, Scoring};
use urlab::morl::{MoProblem, dot, dst, metrics};

/// The published DST front (MO-Gymnasium's `CONVEX_FRONT`): treasure and shortest-path steps.
const STEPS: [f64; 10] = [1.0, 3.0, 5.0, 7.0, 8.0, 9.0, 13.0, 14.0, 17.0, 19.0];

/// Independently: each treasure's BFS distance from the start, in reading order.
fn treasure_distances(p: &MoProblem) -> Vec<(f64, usize)> {
    let env = &p.env;
    let d = env.bfs_distances(env.start().unwrap());
    (0..env.n_states())
        .filter(|&s| env.is_terminal(s))
        .map(|s| (p.rewards[s][0], d[s]))
        .collect()
}

/// Points of `front` on the CCS, decided independently for two objectives: the set of
/// `lambda in [0, 1]` where `p . (lambda, 1 - lambda) >= q . (lambda, 1 - lambda)` for every
/// `q` is an interval; `p` is on the CCS when it has positive length.
fn ccs_by_intervals(front: &[Vec<f64>]) -> Vec<Vec<f64>> {
    front
        .iter()
        .filter(|p| {
            let (mut lo, mut hi) = (0.0_f64, 1.0_f64);
            for q in front.iter().filter(|q| q != p) {
                // (p - q) . (l, 1 - l) = (d0 - d1) l + d1 >= 0
                let (d0, d1) = (p[0] - q[0], p[1] - q[1]);
                let slope = d0 - d1;
                if slope.abs() < 1e-15 {
                    if d1 < 0.0 {
                        return false;
                    }
                } else if slope > 0.0 {
                    lo = lo.max(-d1 / slope);
                } else {
                    hi = hi.min(-d1 / slope);
                }
            }
            hi - lo > 1e-9
        })
        .cloned()
        .collect()
}

fn sorted(mut v: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
    v.sort_by(|a, b| a[0].total_cmp(&b[0]));
    v
}

fn assert_same_points(a: &[Vec<f64>], b: &[Vec<f64>], tol: f64) {
    assert_eq!(a.len(), b.len(), "{a:?}\nvs\n{b:?}");
    for (x, y) in sorted(a.to_vec()).iter().zip(&sorted(b.to_vec())) {
        for k in 0..x.len() {
            assert!((x[k] - y[k]).abs() < tol, "{x:?} vs {y:?}");
        }
    }
}

#[test]
fn dst_undiscounted_front_is_the_ten_shortest_path_points() {
    for variant in [dst::Variant::Convex, dst::Variant::Concave] {
        let p = dst::problem(variant).unwrap();
        let front = pareto_front_undiscounted(&p).unwrap();
        let known: Vec<Vec<f64>> = dst::treasures(variant)
            .iter()
            .zip(STEPS)
            .map(|(&t, steps)| vec![t, -steps])
            .collect();
        assert_same_points(&front, &known, 1e-12);
        let by_bfs: Vec<Vec<f64>> = treasure_distances(&p)
            .into_iter()
            .map(|(t, d)| vec![t, -(d as f64)])
            .collect();
        assert_same_points(&front, &by_bfs, 1e-12);
    }
}

#[test]
fn dst_discounted_ccs_by_ols_is_the_hull_of_the_enumerated_front() {
    let gamma: f64 = 0.99;
    for variant in [dst::Variant::Convex, dst::Variant::Concave] {
        let p = dst::problem(variant).unwrap();
        // Treasure t reached in d steps: (gamma^(d-1) t, -(1 - gamma^d) / (1 - gamma)).
        let front: Vec<Vec<f64>> = treasure_distances(&p)
            .into_iter()
            .map(|(t, d)| {
                let d = d as i32;
                vec![
                    gamma.powi(d - 1) * t,
                    -(1.0 - gamma.powi(d)) / (1.0 - gamma),
                ]
            })
            .collect();
        let hull = ccs_by_intervals(&front);
        let ccs: Vec<Vec<f64>> = exact_ccs(&p, gamma)
            .unwrap()
            .into_iter()
            .map(|c| c.value)
            .collect();
        assert_same_points(&ccs, &hull, 1e-8);
        // The convex variant puts every treasure on the CCS; the concave one hides some.
        match variant {
            dst::Variant::Convex => assert_eq!(hull.len(), 10),
            dst::Variant::Concave => assert!(hull.len() >= 2 && hull.len() < 10, "{}", hull.len()),
        }
    }
}

#[test]
fn ols_ccs_attains_the_optimum_at_random_weights_in_three_objectives() {
    // Three objectives on the four-room from the RNI generator, via a task file round trip.
    let env = urlab::env::GridWorld::four_room();
    let suite = urlab::tasks::rni_suite(&env, 3, 7);
    let mut text = String::from("s,a,b,c\n");
    for s in 0..env.n_states() {
        text.push_str(&format!(
            "{s},{},{},{}\n",
            suite.tasks[0].reward[s], suite.tasks[1].reward[s], suite.tasks[2].reward[s]
        ));
    }
    let (names, rewards) = urlab::morl::parse_mo_tasks(&text, &env, "mem").unwrap();
    let p = MoProblem::new("four-room-3", env, names, rewards).unwrap();
    let gamma = 0.95;
    let ccs: Vec<Vec<f64>> = exact_ccs(&p, gamma)
        .unwrap()
        .into_iter()
        .map(|c| c.value)
        .collect();
    assert!(ccs.len() >= 3, "{}", ccs.len());
    for w in metrics::eu_weights(3).iter().take(25) {
        let (_, v) = p.solve(w, gamma).unwrap();
        let best = metrics::utility(&ccs, w);
        assert!(
            (best - dot(&v, w)).abs() < 1e-7 * (1.0 + best.abs()),
            "w {w:?}: CCS {best} vs V* {}",
            dot(&v, w)
        );
    }
}

#[test]
fn learners_are_deterministic_and_bounded_by_the_ccs() {
    let p = MoProblem::builtin("dst").unwrap();
    let gamma = 0.99;
    let ccs: Vec<Vec<f64>> = exact_ccs(&p, gamma)
        .unwrap()
        .into_iter()
        .map(|c| c.value)
        .collect();
    let scoring = Scoring {
        weights: metrics::eu_weights(2),
        reference: metrics::reference_point(&p, &ccs),
        ccs,
    };
    let eu_ccs = metrics::expected_utility(&scoring.ccs, &scoring.weights);
    let params = MorlParams {
        steps: 3000,
        steps_per_weight: 500,
        eval_every: 1000,
        ..MorlParams::default()
    };
    for method in Method::ALL {
        let a = gpi_ls::run(&p, method, &params, gamma, 1, &scoring).unwrap();
        let b = gpi_ls::run(&p, method, &params, gamma, 1, &scoring).unwrap();
        assert_eq!(a.curve, b.curve, "{}", method.name());
        assert_eq!(a.curve.len(), 3);
        for pt in &a.curve {
            assert!(
                pt.eu <= eu_ccs + 1e-9,
                "{}: EU {} > CCS {eu_ccs}",
                method.name(),
                pt.eu
            );
            assert!(pt.mul >= 0.0 && pt.set_size >= 1);
        }
    }
    let bad = MorlParams {
        alpha: 0.0,
        ..MorlParams::default()
    };
    let e = gpi_ls::run(&p, Method::GpiLs, &bad, gamma, 0, &scoring).unwrap_err();
    assert!(e.to_string().contains("alpha"), "{e}");
}
