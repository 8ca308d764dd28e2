//! Issue 13, case 4: a property suite feeding random bytes and random near-valid files to the
//! map, task, policy and results parsers. Each must return a valid parse or an error that
//! names its origin, never panic.

use proptest::prelude::*;
use urlab::env::{FOUR_ROOM, GridWorld};
use urlab::lab::report;
use urlab::{policy, tasks};

const ORIGIN: &str = "fuzz.csv";

fn four_room_tasks() -> String {
    let env = GridWorld::four_room();
    let mut suite = tasks::rni_suite(&env, 2, 7);
    suite
        .tasks
        .extend(tasks::goal_suite(&env).tasks.into_iter().take(2));
    tasks::to_csv(&suite, env.n_states())
}

fn uniform_policy_csv(n: usize) -> String {
    let mut t = String::from("s,0,1,2,3,4\n");
    for s in 0..n {
        t.push_str(&format!("{s},0.2,0.2,0.2,0.2,0.2\n"));
    }
    t
}

fn raw_results() -> String {
    // A real record, as the runner writes it.
    "table,row,learner,inference,profile,seed,suite,n_tasks,status,accuracy,normalised_return,\
trainable_params,inference_seconds_per_task,sm_error,ceiling,pred_return_ratio,overshoot_frac,\
acc_goal_near,acc_goal_mid,acc_goal_far,curve,diagnostics,train_s,gamma,map_fingerprint,\
goal_fingerprint,rni_fingerprint,profile_fingerprint,n_seeds,urlab_version\n\
3,Oracle,oracle,native,quick,0,goal,8,ok,1.0,1.0,0,0.001,,,,,1.0,1.0,1.0,,,0.01,0.99,9313880e0f6679b2,\
3a614df631e4c2d6,9bae4ca10cba8b8d,b109500d84bdfea4,2,0.1.0\n\
3,GCRL,gcrl,native,quick,0,rni,8,outside task class: RNI tasks are outside GCRL's task class,,,,,,,,,,,,,,,0.99,a,b,c,d,2,0.1.0\n"
        .to_string()
}

/// A near-valid file: `base` with up to a few bytes replaced, inserted or deleted, drawn from
/// characters that matter to these parsers.
fn mutate(base: String) -> impl Strategy<Value = String> {
    let len = base.len().max(1);
    let edit = (
        0..len,
        0u8..3,
        prop::sample::select(vec![
            ',', '\n', '\r', '"', ' ', '#', '.', '-', 'e', '0', '1', '9', 'x', '\u{feff}', '\u{e9}',
        ]),
    );
    prop::collection::vec(edit, 0..6).prop_map(move |edits| {
        let mut chars: Vec<char> = base.chars().collect();
        for (pos, kind, ch) in edits {
            let pos = pos % (chars.len() + 1);
            match kind {
                0 if pos < chars.len() => chars[pos] = ch,
                1 => chars.insert(pos, ch),
                _ if pos < chars.len() => {
                    chars.remove(pos);
                }
                _ => chars.push(ch),
            }
        }
        chars.into_iter().collect()
    })
}

fn located<T>(result: urlab::Result<T>) -> std::result::Result<(), TestCaseError> {
    if let Err(e) = result {
        let msg = e.to_string();
        prop_assert!(msg.contains(ORIGIN), "error without its origin: {msg}");
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 300, ..ProptestConfig::default() })]

    #[test]
    fn map_parser_never_panics_on_random_bytes(bytes in prop::collection::vec(any::<u8>(), 0..400)) {
        let text = String::from_utf8_lossy(&bytes);
        let _ = GridWorld::from_map_str(&text);
    }

    #[test]
    fn map_parser_never_panics_on_near_valid_maps(text in mutate(FOUR_ROOM.to_string())) {
        if let Ok(env) = GridWorld::from_map_str(&text) {
            // A valid parse is a usable MDP: every successor is a state.
            for s in 0..env.n_states() {
                for a in 0..env.n_actions() {
                    prop_assert!(env.next_state(s, a) < env.n_states());
                }
            }
        }
    }

    #[test]
    fn task_parser_never_panics_on_random_bytes(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        let text = String::from_utf8_lossy(&bytes);
        located(tasks::parse_csv(&text, 121, "goal", ORIGIN))?;
        located(tasks::parse_csv(&text, 3, "goal", ORIGIN))?;
    }

    #[test]
    fn task_parser_gives_a_located_error_or_a_valid_suite(text in mutate(four_room_tasks())) {
        let parsed = tasks::parse_csv(&text, 121, "goal", ORIGIN);
        if let Ok(suite) = &parsed {
            for t in &suite.tasks {
                prop_assert_eq!(t.reward.len(), 121);
                prop_assert!(t.reward.iter().all(|r| r.abs() <= tasks::MAX_ABS_REWARD));
            }
        }
        located(parsed)?;
    }

    #[test]
    fn policy_parser_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        let env = GridWorld::four_room();
        let text = String::from_utf8_lossy(&bytes);
        located(policy::parse_csv(&env, &text, ORIGIN))?;
    }

    #[test]
    fn policy_parser_gives_a_located_error_or_a_distribution(text in mutate(uniform_policy_csv(121))) {
        let env = GridWorld::four_room();
        let small = GridWorld::from_map_str("#####\n#   #\n#####").unwrap();
        for env in [&env, &small] {
            let parsed = policy::parse_csv(env, &text, ORIGIN);
            if let Ok(pi) = &parsed {
                prop_assert_eq!(pi.nrows(), env.n_states());
            }
            located(parsed)?;
        }
    }

    #[test]
    fn results_parser_never_panics(bytes in prop::collection::vec(any::<u8>(), 0..600)) {
        located(report::parse_raw(&bytes, ORIGIN))?;
    }

    #[test]
    fn results_parser_gives_a_located_error_or_records(text in mutate(raw_results())) {
        located(report::parse_raw(text.as_bytes(), ORIGIN))?;
    }
}

#[test]
fn the_near_valid_bases_parse() {
    assert_eq!(
        tasks::parse_csv(&four_room_tasks(), 121, "goal", ORIGIN)
            .unwrap()
            .tasks
            .len(),
        4
    );
    let env = GridWorld::four_room();
    policy::parse_csv(&env, &uniform_policy_csv(121), ORIGIN).unwrap();
    let recs = report::parse_raw(raw_results().as_bytes(), ORIGIN).unwrap();
    assert_eq!(recs.len(), 2);
    assert!(recs[1].status.is_outside());
}
