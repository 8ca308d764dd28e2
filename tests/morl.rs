//! Multi-objective evaluation: Deep Sea Treasure's exact fronts against independent
//! computations, OLS against exact value iteration at random weights, and the tabular learners.

mod common;
use common::urlab;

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

fn tmp(name: &str) -> std::path::PathBuf {
    common::tmp("morl", name)
}

#[test]
fn ccs_command_writes_the_front_and_the_discounted_ccs() {
    let out = tmp("dst1.csv");
    let st = urlab()
        .args(["ccs", "--env", "dst", "--gamma", "1", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let text = std::fs::read_to_string(&out).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines[0], "point,v_treasure,v_time,w_treasure,w_time");
    assert_eq!(lines.len(), 11);
    let t = dst::treasures(dst::Variant::Convex);
    for (k, line) in lines[1..].iter().enumerate() {
        let f: Vec<&str> = line.split(',').collect();
        let (v0, v1): (f64, f64) = (f[1].parse().unwrap(), f[2].parse().unwrap());
        assert_eq!((v0, v1), (t[k], -STEPS[k]), "{line}");
    }
    let out = tmp("dst99.csv");
    let st = urlab()
        .args(["ccs", "--env", "dst", "--gamma", "0.99", "--out"])
        .arg(&out)
        .status()
        .unwrap();
    assert!(st.success());
    let rows: Vec<Vec<f64>> = std::fs::read_to_string(&out)
        .unwrap()
        .lines()
        .skip(1)
        .map(|l| {
            l.split(',')
                .skip(1)
                .take(2)
                .map(|x| x.parse().unwrap())
                .collect()
        })
        .collect();
    let p = MoProblem::builtin("dst").unwrap();
    let ccs: Vec<Vec<f64>> = exact_ccs(&p, 0.99)
        .unwrap()
        .into_iter()
        .map(|c| c.value)
        .collect();
    assert_same_points(&rows, &ccs, 1e-12);
}

#[test]
fn bad_multi_objective_input_is_a_located_error_and_writes_nothing() {
    let map = tmp("line.txt");
    std::fs::write(&map, "#####\n#S T#\n#####\n").unwrap();
    let tasks = tmp("bad.csv");
    let mut text = String::from("s,treasure,time\n");
    for s in 0..15 {
        let r = if s == 8 {
            "5,-1"
        } else if s == 6 {
            "0,oops"
        } else {
            "0,0"
        };
        text.push_str(&format!("{s},{r}\n"));
    }
    std::fs::write(&tasks, &text).unwrap();
    let out = tmp("never.csv");
    let res = urlab()
        .args(["ccs", "--gamma", "0.9", "--map"])
        .arg(&map)
        .arg("--tasks")
        .arg(&tasks)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    assert!(!res.status.success());
    let err = String::from_utf8_lossy(&res.stderr);
    assert!(
        err.contains("bad.csv, line 8, field 3 (time)") && err.contains("not a number"),
        "{err}"
    );
    assert!(!out.exists());
    let res = urlab()
        .args(["ccs", "--env", "nowhere", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(!res.status.success());
    assert!(String::from_utf8_lossy(&res.stderr).contains("unknown environment"));
}

#[test]
fn morl_command_on_a_custom_map_is_deterministic() {
    let map = tmp("room.txt");
    std::fs::write(&map, "#######\n#S    #\n# ##  #\n#    T#\n#######\n").unwrap();
    let env = urlab::env::GridWorld::from_map_file(&map).unwrap();
    let mut text = String::from("s,gold,time\n");
    for s in 0..env.n_states() {
        let r = match (env.is_free(s), env.is_terminal(s)) {
            (false, _) => "0,0",
            (true, true) => "3,-1",
            (true, false) if s == env.state(2, 4) => "1,-1",
            _ => "0,-1",
        };
        text.push_str(&format!("{s},{r}\n"));
    }
    let tasks = tmp("room.csv");
    std::fs::write(&tasks, text).unwrap();
    let run = |dir: &str| {
        let out = tmp(dir);
        let st = urlab()
            .args([
                "morl",
                "--seeds",
                "2",
                "--steps",
                "1000",
                "--profile",
                "quick",
                "--map",
            ])
            .arg(&map)
            .arg("--tasks")
            .arg(&tasks)
            .arg("--out")
            .arg(&out)
            .status()
            .unwrap();
        assert!(st.success());
        for f in [
            "morl.csv",
            "morl_runs.csv",
            "morl.md",
            "figures/morl_eu_room.svg",
            "figures/ccs_room.svg",
        ] {
            assert!(out.join(f).exists(), "{f}");
        }
        std::fs::read_to_string(out.join("morl_runs.csv")).unwrap()
    };
    let a = run("morl_a");
    assert_eq!(a, run("morl_b"));
    assert!(a.lines().count() > 1 + 4);
}
