//! The held-out tuning protocol's suites: tuning tools (`examples/tune_sm.rs`) score on suites
//! that share no task with the tables (`tasks/tuning/`, [`crate::tasks::write_tuning`]) and
//! refuse the table suites by their fingerprint ([`crate::lab::provenance::suite_fingerprint`]).

use crate::env::GridWorld;
use crate::error::{Error, Result};
use crate::lab::provenance::suite_fingerprint;
use crate::tasks::{self, Suite};
use std::path::Path;

/// The fingerprints of the table suites (the committed `tasks/goal.csv` and `tasks/rni.csv`,
/// regenerated: four-room goal suite, RNI suite from `RNI_SEED`).
pub fn table_fingerprints() -> [String; 2] {
    let four = GridWorld::four_room();
    [
        suite_fingerprint(&tasks::goal_suite(&four), four.n_states()),
        suite_fingerprint(
            &tasks::rni_suite(&four, tasks::RNI_TASKS, tasks::RNI_SEED),
            four.n_states(),
        ),
    ]
}

/// `Err` naming `origin` if `suite` (on a map of `n_states` cells) is a table suite.
pub fn refuse_table_suite(suite: &Suite, n_states: usize, origin: &str) -> Result<()> {
    let fp = suite_fingerprint(suite, n_states);
    if table_fingerprints().contains(&fp) {
        return Err(Error::Input(format!(
            "{origin}: this is a table suite (fingerprint {fp}); tuning runs only on suites that \
             share no task with the tables (default tasks/tuning/, written by `urlab tasks --tuning`)"
        )));
    }
    Ok(())
}

/// The tuning suites under `dir`, each with the map it is scored on: `goal.csv` on
/// `three_rooms.txt` (the four-room where that file is absent) and `rni.csv` on the four-room.
/// Refuses a table suite ([`refuse_table_suite`]).
pub fn tuning_suites(dir: &Path) -> Result<Vec<(GridWorld, Suite)>> {
    let four = GridWorld::four_room();
    let map_path = dir.join("three_rooms.txt");
    let goal_map = if map_path.exists() {
        GridWorld::from_map_file(&map_path)?
    } else {
        four.clone()
    };
    let mut out = Vec::new();
    for (file, env) in [("goal.csv", goal_map), ("rni.csv", four)] {
        let path = dir.join(file);
        let suite = tasks::read_csv(&path, env.n_states()).map_err(|e| {
            Error::Input(format!(
                "{e} (write the tuning suites with `urlab tasks --tuning`)"
            ))
        })?;
        refuse_table_suite(&suite, env.n_states(), &path.display().to_string())?;
        out.push((env, suite));
    }
    Ok(out)
}
