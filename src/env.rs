//! The tabular gridworld MDP.
//!
//! A map is ASCII: `#` is a wall, a space (or `.`) is a free cell, `T` a terminal free cell
//! (absorbing: every action stays; used by episodic maps such as Deep Sea Treasure) and `S` the
//! free start cell (at most one; maps without one start uniformly over free cells). The
//! four-room map of
//! Touati & Ollivier (2021) is built in ([`FOUR_ROOM`]): 11x11, doors at (row, col) (2,5),
//! (8,5), (5,2), (5,7), 68 free cells.
//!
//! Conventions (the README's Conventions): state index `s = row * cols + col` over *all* cells (walls are
//! states that are never visited); actions in the paper's order 0 stay, 1 up, 2 down, 3 left,
//! 4 right; a move into a wall leaves the agent in place; dynamics are deterministic. The dense
//! transition matrix `P` has shape `(S*A) x S` with row `s * A + a`.

use faer::Mat;
use std::fmt;
use std::path::Path;

/// Number of actions: stay, up, down, left, right.
pub const N_ACTIONS: usize = 5;
/// Largest map, in cells (walls included): dense `(S*A) x S` matrices stay near 100 MB.
pub const MAX_STATES: usize = 1600;
/// Names of the actions, in index order.
pub const ACTION_NAMES: [&str; N_ACTIONS] = ["stay", "up", "down", "left", "right"];
/// (d_row, d_col) of each action.
const ACTION_DELTAS: [(isize, isize); N_ACTIONS] = [(0, 0), (-1, 0), (1, 0), (0, -1), (0, 1)];

/// The 11x11 four-room map (Touati & Ollivier 2021, `FOUR_ROOM_TXT`).
pub const FOUR_ROOM: &str = "\
###########
#    #    #
#         #
#    #    #
#    #    #
## #### ###
#    #    #
#    #    #
#         #
#    #    #
###########";

/// A malformed map: what is wrong and where (1-based row and column of the map text).
#[derive(Debug, Clone, PartialEq)]
pub enum MapError {
    Empty,
    /// The text starts with a blank line (a map starts with its first row).
    LeadingBlank,
    Ragged {
        row: usize,
        len: usize,
        expected: usize,
    },
    UnknownChar {
        row: usize,
        col: usize,
        ch: char,
    },
    NoFreeCell,
    TooLarge {
        rows: usize,
        cols: usize,
    },
    TwoStarts {
        row: usize,
        col: usize,
    },
    FreeOnBorder {
        row: usize,
        col: usize,
    },
}

impl fmt::Display for MapError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            MapError::Empty => write!(f, "map is empty"),
            MapError::LeadingBlank => write!(
                f,
                "map row 1 is blank: a map starts with its first row of walls (remove the leading blank lines)"
            ),
            MapError::Ragged { row, len, expected } => write!(
                f,
                "map row {row} has {len} characters, expected {expected} (rows must all have the same length)"
            ),
            MapError::UnknownChar { row, col, ch } => write!(
                f,
                "map row {row}, column {col}: unknown character {ch:?} (use '#' for a wall, ' ' or '.' for a free cell, 'T' for a terminal cell, 'S' for the start)"
            ),
            MapError::TwoStarts { row, col } => write!(
                f,
                "map row {row}, column {col}: a second start cell 'S' (at most one)"
            ),
            MapError::NoFreeCell => write!(f, "map has no free cell"),
            MapError::TooLarge { rows, cols } => write!(
                f,
                "map is {rows}x{cols} = {} cells, more than the limit of {MAX_STATES} cells",
                rows.saturating_mul(*cols)
            ),
            MapError::FreeOnBorder { row, col } => write!(
                f,
                "map row {row}, column {col}: free cell on the border (the map must be enclosed by walls)"
            ),
        }
    }
}
impl std::error::Error for MapError {}

/// A deterministic gridworld with one-hot observations over all cells.
#[derive(Clone, Debug)]
pub struct GridWorld {
    rows: usize,
    cols: usize,
    free: Vec<bool>,
    free_states: Vec<usize>,
    /// Terminal (absorbing) cells.
    terminal: Vec<bool>,
    start: Option<usize>,
    /// `next[s * A + a]`: the successor of (s, a). Walls map to themselves.
    next: Vec<usize>,
}

impl GridWorld {
    /// The built-in four-room map.
    pub fn four_room() -> Self {
        Self::from_map_str(FOUR_ROOM).expect("built-in map is valid")
    }

    /// Reads a map file; errors name the file (and the row and column where the map is wrong).
    pub fn from_map_file(path: &Path) -> crate::error::Result<Self> {
        let text = crate::io::read_text(path)?;
        Self::from_map_str(&text)
            .map_err(|e| crate::error::Error::Input(format!("{}: {e}", path.display())))
    }

    /// The map file `path`, or the built-in four-room map when there is none.
    pub fn from_map_or_four_room(path: Option<&Path>) -> crate::error::Result<Self> {
        match path {
            Some(path) => Self::from_map_file(path),
            None => Ok(Self::four_room()),
        }
    }

    /// Parses an ASCII map. Trailing blank lines are ignored; every other row must have the
    /// same length.
    pub fn from_map_str(text: &str) -> Result<Self, MapError> {
        let lines: Vec<&str> = text
            .trim_end_matches(['\n', '\r'])
            .lines()
            .map(|l| l.trim_end_matches('\r'))
            .collect();
        if lines.is_empty() || lines.iter().all(|l| l.is_empty()) {
            return Err(MapError::Empty);
        }
        if lines[0].trim().is_empty() {
            return Err(MapError::LeadingBlank);
        }
        let cols = lines[0].chars().count();
        let rows = lines.len();
        if rows.saturating_mul(cols) > MAX_STATES {
            return Err(MapError::TooLarge { rows, cols });
        }
        let mut free = Vec::with_capacity(rows * cols);
        let mut terminal = vec![false; rows * cols];
        let mut start = None;
        for (r, line) in lines.iter().enumerate() {
            let len = line.chars().count();
            if len != cols {
                return Err(MapError::Ragged {
                    row: r + 1,
                    len,
                    expected: cols,
                });
            }
            for (c, ch) in line.chars().enumerate() {
                match ch {
                    '#' => free.push(false),
                    ' ' | '.' | 'T' | 'S' => {
                        if r == 0 || c == 0 || r + 1 == rows || c + 1 == cols {
                            return Err(MapError::FreeOnBorder {
                                row: r + 1,
                                col: c + 1,
                            });
                        }
                        if ch == 'T' {
                            terminal[r * cols + c] = true;
                        }
                        if ch == 'S' && start.replace(r * cols + c).is_some() {
                            return Err(MapError::TwoStarts {
                                row: r + 1,
                                col: c + 1,
                            });
                        }
                        free.push(true)
                    }
                    other => {
                        return Err(MapError::UnknownChar {
                            row: r + 1,
                            col: c + 1,
                            ch: other,
                        });
                    }
                }
            }
        }
        let free_states: Vec<usize> = (0..free.len()).filter(|&s| free[s]).collect();
        if free_states.is_empty() {
            return Err(MapError::NoFreeCell);
        }
        let mut next = vec![0; free.len() * N_ACTIONS];
        for s in 0..free.len() {
            let (r, c) = (s / cols, s % cols);
            for (a, (dr, dc)) in ACTION_DELTAS.iter().enumerate() {
                next[s * N_ACTIONS + a] = if !free[s] || terminal[s] {
                    s
                } else {
                    // Free cells are never on the border, so the neighbour is in range.
                    let t = ((r as isize + dr) as usize) * cols + (c as isize + dc) as usize;
                    if free[t] { t } else { s }
                };
            }
        }
        Ok(GridWorld {
            rows,
            cols,
            free,
            free_states,
            terminal,
            start,
            next,
        })
    }

    pub fn rows(&self) -> usize {
        self.rows
    }
    pub fn cols(&self) -> usize {
        self.cols
    }
    /// Number of states, walls included (121 for the four-room map).
    pub fn n_states(&self) -> usize {
        self.free.len()
    }
    pub fn n_actions(&self) -> usize {
        N_ACTIONS
    }
    pub fn is_free(&self, s: usize) -> bool {
        self.free[s]
    }
    /// Free-cell mask over all states.
    pub fn free_mask(&self) -> &[bool] {
        &self.free
    }
    /// Indices of the free states, ascending.
    pub fn free_states(&self) -> &[usize] {
        &self.free_states
    }
    /// Whether `s` is a terminal (absorbing) cell.
    pub fn is_terminal(&self, s: usize) -> bool {
        self.terminal[s]
    }
    /// The start cell `S`, if the map has one.
    pub fn start(&self) -> Option<usize> {
        self.start
    }
    /// (row, col) of a state.
    pub fn coords(&self, s: usize) -> (usize, usize) {
        (s / self.cols, s % self.cols)
    }
    pub fn state(&self, row: usize, col: usize) -> usize {
        row * self.cols + col
    }
    /// The (deterministic) successor of (s, a).
    pub fn next_state(&self, s: usize, a: usize) -> usize {
        self.next[s * N_ACTIONS + a]
    }
    /// Dense transition matrix P, `(S*A) x S`, row `s * A + a`. Wall rows are self-loops so
    /// that every row is a distribution; terminal rows are self-loops too (absorbing). Under
    /// state rewards on arrival a terminal cell's reward recurs every step, so a reward meant
    /// once on arrival, `R_T`, is the state reward `(1 - gamma) R_T` (its discounted sum).
    pub fn transition_matrix(&self) -> Mat<f64> {
        let s_n = self.n_states();
        Mat::from_fn(s_n * N_ACTIONS, s_n, |i, j| {
            if self.next[i] == j { 1.0 } else { 0.0 }
        })
    }
    /// One-hot observations over all cells: the `S x S` identity.
    pub fn observations(&self) -> Mat<f64> {
        Mat::identity(self.n_states(), self.n_states())
    }
    /// Shortest-path distances (in steps) from `from` to every state (BFS); `usize::MAX` when
    /// unreachable.
    pub fn bfs_distances(&self, from: usize) -> Vec<usize> {
        let mut dist = vec![usize::MAX; self.n_states()];
        let mut queue = std::collections::VecDeque::new();
        dist[from] = 0;
        queue.push_back(from);
        while let Some(s) = queue.pop_front() {
            for a in 1..N_ACTIONS {
                let t = self.next_state(s, a);
                if dist[t] == usize::MAX {
                    dist[t] = dist[s] + 1;
                    queue.push_back(t);
                }
            }
        }
        dist
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn four_room_matches_design_card() {
        let env = GridWorld::four_room();
        assert_eq!((env.rows(), env.cols(), env.n_states()), (11, 11, 121));
        assert_eq!(env.free_states().len(), 68);
        for (r, c) in [(2, 5), (8, 5), (5, 2), (5, 7)] {
            assert!(env.is_free(env.state(r, c)), "door ({r},{c}) must be free");
        }
        // Doors connect: every free cell reaches every other.
        let d = env.bfs_distances(env.state(1, 1));
        assert!(env.free_states().iter().all(|&s| d[s] < usize::MAX));
    }

    #[test]
    fn actions_follow_paper_order_and_walls_block() {
        let env = GridWorld::four_room();
        let s = env.state(1, 1);
        assert_eq!(env.next_state(s, 0), s);
        assert_eq!(env.next_state(s, 1), s); // wall above
        assert_eq!(env.next_state(s, 2), env.state(2, 1));
        assert_eq!(env.next_state(s, 3), s); // wall left
        assert_eq!(env.next_state(s, 4), env.state(1, 2));
        let p = env.transition_matrix();
        for i in 0..p.nrows() {
            let sum: f64 = (0..p.ncols()).map(|j| p[(i, j)]).sum();
            assert_eq!(sum, 1.0);
        }
    }

    #[test]
    fn terminal_cells_absorb_and_the_start_is_read() {
        let env = GridWorld::from_map_str("#####\n#S T#\n#####").unwrap();
        let (s, t) = (env.state(1, 1), env.state(1, 3));
        assert_eq!(env.start(), Some(s));
        assert!(env.is_terminal(t) && !env.is_terminal(s));
        assert!((0..N_ACTIONS).all(|a| env.next_state(t, a) == t));
        assert_eq!(env.next_state(env.state(1, 2), 4), t);
        assert_eq!(GridWorld::four_room().start(), None);
        assert_eq!(
            GridWorld::from_map_str("#####\n#S S#\n#####").unwrap_err(),
            MapError::TwoStarts { row: 2, col: 4 }
        );
    }

    #[test]
    fn malformed_maps_name_row_and_column() {
        assert_eq!(GridWorld::from_map_str("").unwrap_err(), MapError::Empty);
        assert_eq!(
            GridWorld::from_map_str("###\n# #\n##\n").unwrap_err(),
            MapError::Ragged {
                row: 3,
                len: 2,
                expected: 3
            }
        );
        assert_eq!(
            GridWorld::from_map_str("###\n#x#\n###").unwrap_err(),
            MapError::UnknownChar {
                row: 2,
                col: 2,
                ch: 'x'
            }
        );
        assert_eq!(
            GridWorld::from_map_str("###\n###\n###").unwrap_err(),
            MapError::NoFreeCell
        );
        assert_eq!(
            GridWorld::from_map_str("# #\n# #\n###").unwrap_err(),
            MapError::FreeOnBorder { row: 1, col: 2 }
        );
        let msg = GridWorld::from_map_str("###\n#x#\n###")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("row 2") && msg.contains("column 2"), "{msg}");
    }
}
