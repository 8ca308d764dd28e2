//! Deep Sea Treasure (Vamplew et al. 2011), as in MO-Gymnasium's `deep-sea-treasure-v0`: the
//! 11x11 sea with the submarine starting top-left, rocks (walls) under the sea floor and ten
//! treasures on it, each a terminal cell. Objectives `(treasure, time)`: arriving at a treasure
//! gives `(value, -1)`, every other step `(0, -1)`; the episode ends at a treasure.
//!
//! * `dst` (convex, Yang et al. 2019): treasures 0.7, 8.2, 11.5, 14.0, 15.1, 16.1, 19.6, 20.3,
//!   22.4, 23.7;
//! * `dst-concave` (Vamplew et al. 2018): 1, 2, 3, 5, 8, 16, 24, 50, 74, 124.
//!
//! The undiscounted Pareto front is the ten `(value, -steps)` points of the treasures' shortest
//! paths (1, 3, 5, 7, 8, 9, 13, 14, 17, 19 steps; tested).
//!
//! Deviations: the sea is embedded in a wall border (13x13 grid, state `(row + 1) * 13 + col + 1`
//! for sea cell `(row, col)`), because the lab's maps are enclosed by walls; a move off the sea
//! or into a rock leaves the submarine in place, as in MO-Gymnasium. The lab's fifth action
//! (stay) exists and costs a step; it is never optimal for a weight with `w_time > 0` and never
//! strictly better otherwise, so the front and the CCS are those of the four-move original.

use super::MoProblem;
use crate::env::GridWorld;
use crate::error::Result;

/// Which treasure values.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variant {
    Convex,
    Concave,
}

/// The sea, 11x11 (row 0 is the surface): `#` rock, `T` treasure, `S` start, ` ` water.
const SEA: [&str; 11] = [
    "S          ",
    "T          ",
    "#T         ",
    "##T        ",
    "###TTT     ",
    "######     ",
    "######     ",
    "######TT   ",
    "########   ",
    "########T  ",
    "#########T ",
];

/// Treasure values in reading order (row-major) of the `T` cells.
pub fn treasures(variant: Variant) -> [f64; 10] {
    match variant {
        Variant::Convex => [0.7, 8.2, 11.5, 14.0, 15.1, 16.1, 19.6, 20.3, 22.4, 23.7],
        Variant::Concave => [1.0, 2.0, 3.0, 5.0, 8.0, 16.0, 24.0, 50.0, 74.0, 124.0],
    }
}

/// The map text (sea inside a wall border).
pub fn map_text() -> String {
    let width = SEA[0].len() + 2;
    let mut out = "#".repeat(width) + "\n";
    for row in SEA {
        out.push('#');
        out.push_str(row);
        out.push_str("#\n");
    }
    out.push_str(&"#".repeat(width));
    out
}

/// The problem (module doc).
pub fn problem(variant: Variant) -> Result<MoProblem> {
    let env = GridWorld::from_map_str(&map_text())?;
    let values = treasures(variant);
    let mut rewards = vec![vec![0.0, 0.0]; env.n_states()];
    let mut k = 0;
    for s in 0..env.n_states() {
        if !env.is_free(s) {
            continue;
        }
        rewards[s] = if env.is_terminal(s) {
            k += 1;
            vec![values[k - 1], -1.0]
        } else {
            vec![0.0, -1.0]
        };
    }
    let name = match variant {
        Variant::Convex => "dst",
        Variant::Concave => "dst-concave",
    };
    MoProblem::new(name, env, vec!["treasure".into(), "time".into()], rewards)
}
