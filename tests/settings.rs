//! The committed settings sweep is accounted for: `results/settings/NOTES.md` is its template
//! `sweeps/settings_notes.md` rendered from the committed `summary.csv` and
//! `temporal_distances.csv`, so every number the notes quote is a committed number; and every
//! cell of `sweeps/settings.toml` has finished (`per_task.csv`) with every row on every seed.

use std::path::Path;
use urlab::lab::sweep;

#[test]
fn settings_notes_are_their_template_rendered_from_the_committed_csvs() {
    let out = Path::new("results/settings");
    let grid = sweep::Grid::load(Path::new("sweeps/settings.toml")).unwrap();
    let rendered =
        sweep::render_committed(&grid, out, Path::new("sweeps/settings_notes.md")).unwrap();
    let committed =
        std::fs::read_to_string(out.join("NOTES.md")).expect("results/settings/NOTES.md");
    assert_eq!(
        committed, rendered,
        "results/settings/NOTES.md differs from its template rendered from the CSVs: run \
         `urlab sweep sweeps/settings.toml --report --notes sweeps/settings_notes.md`"
    );
}

#[test]
fn every_finished_cell_has_every_row_on_every_seed() {
    let grid = sweep::Grid::load(Path::new("sweeps/settings.toml")).unwrap();
    let out = Path::new("results/settings");
    let pending = sweep::pending_cells(&grid, out);
    assert!(
        !pending.iter().any(|c| c == "default"),
        "the default cell, every axis's origin, has not run"
    );
    for cell in grid.cells.iter().filter(|c| !pending.contains(&c.name)) {
        let scores = sweep::read_cell(out, cell).unwrap().unwrap();
        for row in &grid.rows {
            let seeds: std::collections::BTreeSet<usize> = scores
                .iter()
                .filter(|s| &s.row == row)
                .map(|s| s.seed)
                .collect();
            // A row outside the cell's reach (e.g. GCRL on RNI tasks) still has its goal tasks.
            assert_eq!(
                seeds.len(),
                grid.seeds,
                "cell {}: row {row} has scores on {} of {} seeds (failed or not run)",
                cell.name,
                seeds.len(),
                grid.seeds
            );
        }
    }
}
