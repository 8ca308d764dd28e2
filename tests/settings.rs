//! The committed sweeps are accounted for: each sweep's `NOTES.md` is its template rendered from
//! the committed `summary.csv` (and `temporal_distances.csv`, coverage and the paper's numbers),
//! so every number the notes quote is a committed number; and every finished cell has every row
//! on every seed. The sweeps: the settings sweep (`sweeps/settings.toml`, `results/settings/`)
//! and the value rows' learning budgets (`sweeps/value_budget.toml`, `results/value_budget/`).

use std::path::Path;
use urlab::lab::sweep;

/// (grid, output folder, notes template).
const SWEEPS: &[(&str, &str, &str)] = &[
    (
        "sweeps/settings.toml",
        "results/settings",
        "sweeps/settings_notes.md",
    ),
    (
        "sweeps/value_budget.toml",
        "results/value_budget",
        "sweeps/value_budget_notes.md",
    ),
];

#[test]
fn sweep_notes_are_their_templates_rendered_from_the_committed_csvs() {
    for (grid, out, template) in SWEEPS {
        let out = Path::new(out);
        let g = sweep::Grid::load(Path::new(grid)).unwrap();
        let rendered = sweep::render_committed(&g, out, Path::new(template)).unwrap();
        let committed = std::fs::read_to_string(out.join("NOTES.md"))
            .unwrap_or_else(|e| panic!("{}/NOTES.md: {e}", out.display()));
        assert_eq!(
            committed,
            rendered,
            "{}/NOTES.md differs from its template rendered from the CSVs: run \
             `urlab sweep {grid} --out {} --report --notes {template}`",
            out.display(),
            out.display()
        );
    }
}

#[test]
fn every_finished_cell_has_every_row_on_every_seed() {
    for (grid, out, _) in SWEEPS {
        let g = sweep::Grid::load(Path::new(grid)).unwrap();
        let out = Path::new(out);
        let pending = sweep::pending_cells(&g, out);
        assert!(
            pending.len() < g.cells.len(),
            "{grid}: no cell has run into {}",
            out.display()
        );
        assert!(
            !pending.iter().any(|c| c == "default"),
            "the default cell, every axis's origin, has not run"
        );
        for cell in g.cells.iter().filter(|c| !pending.contains(&c.name)) {
            let scores = sweep::read_cell(out, cell).unwrap().unwrap();
            for row in &g.rows {
                let seeds: std::collections::BTreeSet<usize> = scores
                    .iter()
                    .filter(|s| &s.row == row)
                    .map(|s| s.seed)
                    .collect();
                // A row outside the cell's reach (e.g. GCRL on RNI tasks) still has its goal tasks.
                assert_eq!(
                    seeds.len(),
                    g.seeds,
                    "{grid}, cell {}: row {row} has scores on {} of {} seeds (failed or not run)",
                    cell.name,
                    seeds.len(),
                    g.seeds
                );
            }
        }
    }
}
