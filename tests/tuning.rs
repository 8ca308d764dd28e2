//! The held-out tuning protocol's suites (`tasks/tuning/`, `urlab tasks --tuning`): committed
//! byte for byte, sharing no task with the tables (a disjoint RNI seed range, goal tasks on
//! another map), and the tuning tool's loader refuses the table suites by fingerprint.

use std::path::Path;
use urlab::env::GridWorld;
use urlab::lab::tuning;
use urlab::tasks;

#[test]
fn tuning_suites_are_committed_byte_for_byte() {
    let dir = std::env::temp_dir().join(format!("urlab-tuning-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for p in tasks::write_tuning(&dir).unwrap() {
        let name = p.file_name().unwrap();
        let committed = std::fs::read(Path::new("tasks/tuning").join(name))
            .unwrap_or_else(|e| panic!("tasks/tuning/{name:?}: {e} (run `urlab tasks --tuning`)"));
        assert_eq!(std::fs::read(&p).unwrap(), committed, "{name:?} differs");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn tuning_suites_share_no_task_with_the_tables() {
    // Task i of a generated RNI suite is seeded seed + i: the tuning range starts MAX_TASKS
    // after the table seed, so no table-seeded suite (at most MAX_TASKS tasks) reaches it.
    assert!(tasks::TUNING_RNI_SEED >= tasks::RNI_SEED + tasks::MAX_TASKS as u64);
    assert!(tasks::RNI_TASKS <= tasks::MAX_TASKS);
    let four = GridWorld::four_room();
    let table_rni = tasks::read_csv(Path::new("tasks/rni.csv"), four.n_states()).unwrap();
    let table_goal = tasks::read_csv(Path::new("tasks/goal.csv"), four.n_states()).unwrap();
    let suites = tuning::tuning_suites(Path::new("tasks/tuning")).unwrap();
    let (goal_map, goal) = &suites[0];
    let (rni_map, rni) = &suites[1];
    assert_eq!(rni_map.free_states(), four.free_states());
    // Goal tasks on another map: a different free set, so no reward vector can coincide with
    // a four-room task's on the same cells.
    assert_ne!(goal_map.free_states(), four.free_states());
    assert_eq!(goal.tasks.len(), goal_map.free_states().len());
    for t in &rni.tasks {
        for u in table_rni.tasks.iter().chain(&table_goal.tasks) {
            assert_ne!(
                t.reward, u.reward,
                "{} equals table task {}",
                t.name, u.name
            );
        }
    }
}

#[test]
fn the_tuning_loader_refuses_the_table_suites() {
    let four = GridWorld::four_room();
    for file in ["tasks/goal.csv", "tasks/rni.csv"] {
        let suite = tasks::read_csv(Path::new(file), four.n_states()).unwrap();
        let e = tuning::refuse_table_suite(&suite, four.n_states(), file).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains(file) && msg.contains("table suite"), "{msg}");
    }
    // The table directory itself (tasks/goal.csv, tasks/rni.csv) is refused as a suite dir.
    let e = tuning::tuning_suites(Path::new("tasks"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("table suite"), "{e}");
}
