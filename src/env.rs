//! The tabular gridworld MDP.
//!
//! A map is ASCII: `#` is a wall, a space (or `.`) is a free cell, `T` a terminal free cell
//! (absorbing: every action stays; used by episodic maps such as Deep Sea Treasure) and `S` the
//! free start cell (at most one; maps without one start uniformly over free cells). The
//! four-room map of
//! Touati & Ollivier (2021) is built in ([`FOUR_ROOM`]): 11x11, doors at (row, col) (2,5),
//! (8,5), (5,2), (5,7), 68 free cells.
//!
//! Larger maps: `four-room:N` ([`four_room_text`], N odd, 11 <= N <= 39) is the same layout
//! scaled: an `N x N` border, a full-height wall at column `m = (N-1)/2` and a full-width wall
//! at row `m`, so four square rooms of side `w = (N-3)/2`; one-cell doors at the corresponding
//! positions, offset `round(k (w-1) / 3)` into their room's side for the 11x11 offsets
//! `k` = 1 (upper door of the vertical wall, both doors of the horizontal wall) and `k` = 2
//! (lower door of the vertical wall). `four-room:11` is [`FOUR_ROOM`] exactly. A map spec
//! ([`GridWorld::from_spec`], what `--map` takes) is `four-room`, `four-room:N` or the path of
//! an ASCII map file.
//!
//! Conventions (the README's Conventions): state index `s = row * cols + col` over *all* cells (walls are
//! states that are never visited); actions in the paper's order 0 stay, 1 up, 2 down, 3 left,
//! 4 right; a move into a wall leaves the agent in place. The dense transition matrix `P` has
//! shape `(S*A) x S` with row `s * A + a`.
//!
//! # Dynamics
//!
//! Deterministic by default ([`Slip::None`]): `(s, a)` goes to [`GridWorld::next_state`], the
//! intended move's cell. A slip preset makes the moves stochastic: the executed move is drawn
//! from a distribution over the four moves given the intended one, and a move that would enter
//! a wall leaves the agent in place. Stay is always deterministic; terminal cells and walls
//! stay absorbing. Presets (intended move / each other move):
//!
//! * `sps1999` (Sutton, Precup & Singh 1999): 2/3 intended, 1/9 each of the other three;
//! * `frozenlake`: 1/3 intended, 1/3 each perpendicular move, 0 the opposite one;
//! * `aima` (Russell & Norvig): 0.8 intended, 0.1 each perpendicular move;
//! * a number `p` in [0, 1]: `1 - p` intended, `p / 3` each of the other three.
//!
//! Executed moves that land on the same cell (two moves into walls both stay) are merged into
//! one successor; [`GridWorld::successors`] lists `(next, probability)` with `next` ascending
//! and every probability positive.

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

/// Smallest and largest side of a scaled four-room map.
pub const FOUR_ROOM_SIDES: (usize, usize) = (11, 39);

/// The ASCII text of the scaled four-room map `four-room:n` (module doc); an error unless `n`
/// is odd and in [`FOUR_ROOM_SIDES`].
pub fn four_room_text(n: usize) -> Result<String, String> {
    let (lo, hi) = FOUR_ROOM_SIDES;
    if n.is_multiple_of(2) || !(lo..=hi).contains(&n) {
        return Err(format!(
            "the side {n} must be an odd number from {lo} to {hi}"
        ));
    }
    let m = (n - 1) / 2;
    let w = (n - 3) / 2;
    let offset = |k: usize| (2 * k * (w - 1) + 3) / 6;
    // Doors: (row, col).
    let doors = [
        (1 + offset(1), m),
        (m + 1 + offset(2), m),
        (m, 1 + offset(1)),
        (m, m + 1 + offset(1)),
    ];
    let mut text = String::with_capacity(n * (n + 1));
    for r in 0..n {
        for c in 0..n {
            let wall = r == 0 || c == 0 || r + 1 == n || c + 1 == n || r == m || c == m;
            text.push(if wall && !doors.contains(&(r, c)) {
                '#'
            } else {
                ' '
            });
        }
        if r + 1 < n {
            text.push('\n');
        }
    }
    Ok(text)
}

pub use crate::error::MapError;

/// Slip preset: how an intended move is executed (module doc). Stay is always deterministic;
/// a move that would enter a wall leaves the agent in place.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum Slip {
    /// Deterministic moves.
    #[default]
    None,
    /// Intended 2/3, each other move 1/9 (Sutton, Precup & Singh 1999).
    Sps1999,
    /// Intended 1/3, each perpendicular move 1/3.
    FrozenLake,
    /// Intended 0.8, each perpendicular move 0.1.
    Aima,
    /// Intended `1 - p`, each other move `p / 3`; `p` in [0, 1].
    Uniform(f64),
}

impl Slip {
    /// The preset names accepted by [`FromStr`](std::str::FromStr) besides a number.
    pub const NAMES: [&'static str; 4] = ["none", "sps1999", "frozenlake", "aima"];

    /// Checks that a `Uniform(p)` has `p` in [0, 1].
    pub fn validate(self) -> Result<Self, String> {
        match self {
            Slip::Uniform(p) if !(p.is_finite() && (0.0..=1.0).contains(&p)) => {
                Err(format!("slip probability must lie in [0, 1], got {p}"))
            }
            other => Ok(other),
        }
    }

    /// Probability that intended move `a` (1..=4) executes as move `m` (1..=4).
    fn move_prob(self, a: usize, m: usize) -> f64 {
        // Perpendicular moves: up/down (1, 2) against left/right (3, 4).
        let perpendicular = (a <= 2) != (m <= 2);
        match self {
            Slip::None => f64::from(u8::from(a == m)),
            Slip::Sps1999 => {
                if a == m {
                    2.0 / 3.0
                } else {
                    1.0 / 9.0
                }
            }
            Slip::FrozenLake => {
                if a == m || perpendicular {
                    1.0 / 3.0
                } else {
                    0.0
                }
            }
            Slip::Aima => {
                if a == m {
                    0.8
                } else if perpendicular {
                    0.1
                } else {
                    0.0
                }
            }
            Slip::Uniform(p) => {
                if a == m {
                    1.0 - p
                } else {
                    p / 3.0
                }
            }
        }
    }
}

impl serde::Serialize for Slip {
    fn serialize<S: serde::Serializer>(&self, ser: S) -> Result<S::Ok, S::Error> {
        match self {
            Slip::Uniform(p) => ser.serialize_f64(*p),
            other => ser.serialize_str(&other.to_string()),
        }
    }
}

impl<'de> serde::Deserialize<'de> for Slip {
    fn deserialize<D: serde::Deserializer<'de>>(de: D) -> Result<Self, D::Error> {
        struct V;
        impl serde::de::Visitor<'_> for V {
            type Value = Slip;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                write!(
                    f,
                    "a slip preset ({}) or a probability in [0, 1]",
                    Slip::NAMES.join(", ")
                )
            }
            fn visit_str<E: serde::de::Error>(self, v: &str) -> Result<Slip, E> {
                v.parse().map_err(E::custom)
            }
            fn visit_f64<E: serde::de::Error>(self, v: f64) -> Result<Slip, E> {
                Slip::Uniform(v).validate().map_err(E::custom)
            }
            fn visit_i64<E: serde::de::Error>(self, v: i64) -> Result<Slip, E> {
                self.visit_f64(v as f64)
            }
            fn visit_u64<E: serde::de::Error>(self, v: u64) -> Result<Slip, E> {
                self.visit_f64(v as f64)
            }
        }
        de.deserialize_any(V)
    }
}

/// The `[env]` profile section: the dynamics of the lab's map. At its defaults (deterministic
/// moves) the section serialises empty, so a profile that does not set it resolves (and
/// fingerprints) exactly as before the section existed.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct EnvParams {
    /// Slip preset: `none` (default), `sps1999`, `frozenlake`, `aima`, or a probability `p`.
    #[serde(default, skip_serializing_if = "Slip::is_none")]
    pub slip: Slip,
}

impl Slip {
    /// Whether this is the default, deterministic preset.
    pub fn is_none(&self) -> bool {
        *self == Slip::None
    }
}

impl fmt::Display for Slip {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Slip::None => write!(f, "none"),
            Slip::Sps1999 => write!(f, "sps1999"),
            Slip::FrozenLake => write!(f, "frozenlake"),
            Slip::Aima => write!(f, "aima"),
            Slip::Uniform(p) => write!(f, "{p}"),
        }
    }
}

impl std::str::FromStr for Slip {
    type Err = String;
    fn from_str(text: &str) -> Result<Self, String> {
        let t = text.trim();
        match t.to_ascii_lowercase().as_str() {
            "none" => Ok(Slip::None),
            "sps1999" => Ok(Slip::Sps1999),
            "frozenlake" => Ok(Slip::FrozenLake),
            "aima" => Ok(Slip::Aima),
            _ => match t.parse::<f64>() {
                Ok(p) => Slip::Uniform(p).validate(),
                Err(_) => Err(format!(
                    "unknown slip preset {text:?} (use one of {}, or a probability p in [0, 1])",
                    Slip::NAMES.join(", ")
                )),
            },
        }
    }
}

/// A gridworld with one-hot observations over all cells, deterministic or slippery.
#[derive(Clone, Debug)]
pub struct GridWorld {
    rows: usize,
    cols: usize,
    free: Vec<bool>,
    free_states: Vec<usize>,
    /// Terminal (absorbing) cells.
    terminal: Vec<bool>,
    start: Option<usize>,
    /// `next[s * A + a]`: the intended successor of (s, a). Walls map to themselves.
    next: Vec<usize>,
    slip: Slip,
    /// Successor distributions, row `s * A + a` in `succ[succ_off[row]..succ_off[row + 1]]`.
    succ: Vec<(usize, f64)>,
    succ_off: Vec<usize>,
    deterministic: bool,
}

impl GridWorld {
    /// The built-in four-room map.
    pub fn four_room() -> Self {
        Self::from_map_str(FOUR_ROOM).expect("built-in map is valid")
    }

    /// Reads a map file; errors name the file (and the row and column where the map is wrong).
    pub fn from_map_file(path: &Path) -> crate::error::Result<Self> {
        let text = crate::io::read_text(path)?;
        Self::from_map_str(&text).map_err(|e| e.at(path.display().to_string()))
    }

    /// The map `spec` ([`GridWorld::from_spec`]), or the built-in four-room map when there is
    /// none.
    pub fn from_map_or_four_room(path: Option<&Path>) -> crate::error::Result<Self> {
        match path {
            Some(path) => match path.to_str() {
                Some(spec) if spec.starts_with("four-room") && !path.is_file() => {
                    Self::from_spec(spec)
                }
                _ => Self::from_map_file(path),
            },
            None => Ok(Self::four_room()),
        }
    }

    /// A map spec, as `--map` takes it: `four-room` (the built-in map), `four-room:N` (the
    /// scaled four-room, module doc) or the path of an ASCII map file. Errors name `--map`.
    pub fn from_spec(spec: &str) -> crate::error::Result<Self> {
        let bad = |m: String| crate::error::Error::Input(format!("--map {spec:?}: {m}"));
        if spec == "four-room" {
            return Ok(Self::four_room());
        }
        if let Some(side) = spec.strip_prefix("four-room:") {
            let n: usize = side.trim().parse().map_err(|_| {
                let (lo, hi) = FOUR_ROOM_SIDES;
                bad(format!(
                    "{side:?} is not a side length (use four-room:N, N odd from {lo} to {hi})"
                ))
            })?;
            let text = four_room_text(n).map_err(bad)?;
            return Self::from_map_str(&text).map_err(|e| e.at(format!("--map {spec:?}")));
        }
        Self::from_map_file(Path::new(spec)).map_err(|e| match e {
            crate::error::Error::Map { origin, error } => error.at(format!("--map {origin}")),
            e => crate::error::Error::Input(format!("--map: {e}")),
        })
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
            return Err(MapError::TooLarge {
                rows,
                cols,
                limit: MAX_STATES,
            });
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
        let mut env = GridWorld {
            rows,
            cols,
            free,
            free_states,
            terminal,
            start,
            next,
            slip: Slip::None,
            succ: Vec::new(),
            succ_off: Vec::new(),
            deterministic: true,
        };
        env.build_successors();
        Ok(env)
    }

    /// The same map under slip preset `slip` (module doc); an error when a `Uniform(p)` has `p`
    /// outside [0, 1].
    pub fn with_slip(mut self, slip: Slip) -> crate::error::Result<Self> {
        self.slip = slip
            .validate()
            .map_err(|m| crate::error::Error::param("env", "slip", m))?;
        self.build_successors();
        Ok(self)
    }

    /// The slip preset of the dynamics.
    pub fn slip(&self) -> Slip {
        self.slip
    }

    /// A hash of everything the dynamics consist of (shape, free and terminal cells, start,
    /// successor distributions): equal maps hash equal within a process (`DefaultHasher`),
    /// which keys results memoised across seeds (`learn::pvf`).
    pub fn fingerprint(&self) -> u64 {
        use std::hash::{Hash, Hasher};
        let mut h = std::hash::DefaultHasher::new();
        (self.rows, self.cols, &self.free, &self.terminal, self.start).hash(&mut h);
        (&self.next, &self.succ_off).hash(&mut h);
        for &(t, p) in &self.succ {
            (t, p.to_bits()).hash(&mut h);
        }
        h.finish()
    }

    /// Whether every (state, action) has a single successor.
    pub fn is_deterministic(&self) -> bool {
        self.deterministic
    }

    fn build_successors(&mut self) {
        let rows = self.n_states() * N_ACTIONS;
        self.succ.clear();
        self.succ_off.clear();
        self.succ_off.reserve(rows + 1);
        self.succ_off.push(0);
        let mut merged: Vec<(usize, f64)> = Vec::with_capacity(N_ACTIONS);
        for row in 0..rows {
            let (s, a) = (row / N_ACTIONS, row % N_ACTIONS);
            merged.clear();
            if a == 0 || !self.free[s] || self.terminal[s] || self.slip == Slip::None {
                merged.push((self.next[row], 1.0));
            } else {
                for m in 1..N_ACTIONS {
                    let p = self.slip.move_prob(a, m);
                    if p <= 0.0 {
                        continue;
                    }
                    let t = self.next[s * N_ACTIONS + m];
                    match merged.iter_mut().find(|e| e.0 == t) {
                        Some(e) => e.1 += p,
                        None => merged.push((t, p)),
                    }
                }
                merged.sort_by_key(|e| e.0);
            }
            self.succ.extend_from_slice(&merged);
            self.succ_off.push(self.succ.len());
        }
        self.deterministic = self.succ.len() == rows;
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
    /// The state reward that delivers `r` on arrival at `s`: `r` itself, except on a terminal
    /// cell, whose reward is received once, on arrival (the episode ends there; the same
    /// meaning for task suites and multi-objective problems). Over the terminal cell's
    /// absorbing self-loop a state reward recurs every step, so the reward received once is
    /// the state reward `(1 - gamma) r`, whose discounted sum is exactly `r`.
    pub fn arrival_reward(&self, s: usize, r: f64, gamma: f64) -> f64 {
        if self.terminal[s] {
            (1.0 - gamma) * r
        } else {
            r
        }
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
    /// The intended successor of (s, a): the cell the move reaches without slipping (the
    /// dynamics themselves when they are deterministic; see [`GridWorld::successors`]).
    pub fn next_state(&self, s: usize, a: usize) -> usize {
        self.next[s * N_ACTIONS + a]
    }
    /// Successor distribution of (s, a): `(next state, probability)`, next ascending,
    /// probabilities positive and summing to 1.
    pub fn successors(&self, s: usize, a: usize) -> &[(usize, f64)] {
        let row = s * N_ACTIONS + a;
        &self.succ[self.succ_off[row]..self.succ_off[row + 1]]
    }
    /// A successor of (s, a) drawn with one uniform `u` in [0, 1): the first successor whose
    /// cumulative probability exceeds `u` (the last one when rounding leaves the sum below `u`).
    pub fn sample_next(&self, s: usize, a: usize, u: f64) -> usize {
        let succ = self.successors(s, a);
        let mut cum = 0.0;
        for &(t, p) in succ {
            cum += p;
            if cum > u {
                return t;
            }
        }
        succ[succ.len() - 1].0
    }
    /// Dense transition matrix P, `(S*A) x S`, row `s * A + a`, following the slip. Wall rows
    /// are self-loops so that every row is a distribution; terminal rows are self-loops too
    /// (absorbing). Under state rewards on arrival a terminal cell's reward would recur every
    /// step; the lab receives it once ([`GridWorld::arrival_reward`]).
    pub fn transition_matrix(&self) -> Mat<f64> {
        let s_n = self.n_states();
        let mut p = Mat::zeros(s_n * N_ACTIONS, s_n);
        for row in 0..s_n * N_ACTIONS {
            for &(t, q) in &self.succ[self.succ_off[row]..self.succ_off[row + 1]] {
                p[(row, t)] = q;
            }
        }
        p
    }
    /// The map as ASCII (`#` wall, ` ` free, `T` terminal, `S` start), rows joined by `\n`
    /// with a final newline; [`GridWorld::from_map_str`] reads it back to the same map.
    pub fn to_map_string(&self) -> String {
        let mut text = String::with_capacity(self.rows * (self.cols + 1));
        for s in 0..self.n_states() {
            text.push(
                match (self.free[s], self.terminal[s], self.start == Some(s)) {
                    (false, _, _) => '#',
                    (true, true, _) => 'T',
                    (true, false, true) => 'S',
                    _ => ' ',
                },
            );
            if (s + 1) % self.cols == 0 {
                text.push('\n');
            }
        }
        text
    }
    /// One-hot observations over all cells: the `S x S` identity.
    pub fn observations(&self) -> Mat<f64> {
        Mat::identity(self.n_states(), self.n_states())
    }
    /// Shortest-path distances (in steps, over successors of positive probability) from `from`
    /// to every state (BFS); `usize::MAX` when unreachable.
    pub fn bfs_distances(&self, from: usize) -> Vec<usize> {
        let mut dist = vec![usize::MAX; self.n_states()];
        let mut queue = std::collections::VecDeque::new();
        dist[from] = 0;
        queue.push_back(from);
        while let Some(s) = queue.pop_front() {
            for a in 1..N_ACTIONS {
                for &(t, _) in self.successors(s, a) {
                    if dist[t] == usize::MAX {
                        dist[t] = dist[s] + 1;
                        queue.push_back(t);
                    }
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
    fn slip_presets_give_the_stated_distributions() {
        let env = GridWorld::four_room();
        let (r, c) = (3, 3); // open cell: all four moves free
        let s = env.state(r, c);
        let (up, down, left, right) = (
            env.state(r - 1, c),
            env.state(r + 1, c),
            env.state(r, c - 1),
            env.state(r, c + 1),
        );
        let prob = |e: &GridWorld, a: usize, t: usize| {
            e.successors(s, a)
                .iter()
                .find(|x| x.0 == t)
                .map_or(0.0, |x| x.1)
        };
        let sps = env.clone().with_slip(Slip::Sps1999).unwrap();
        assert!((prob(&sps, 1, up) - 2.0 / 3.0).abs() < 1e-15);
        for t in [down, left, right] {
            assert!((prob(&sps, 1, t) - 1.0 / 9.0).abs() < 1e-15);
        }
        let fl = env.clone().with_slip(Slip::FrozenLake).unwrap();
        assert_eq!(prob(&fl, 1, down), 0.0);
        for t in [up, left, right] {
            assert!((prob(&fl, 1, t) - 1.0 / 3.0).abs() < 1e-15);
        }
        let aima = env.clone().with_slip(Slip::Aima).unwrap();
        assert_eq!(prob(&aima, 4, right), 0.8);
        assert_eq!(prob(&aima, 4, up), 0.1);
        assert_eq!(prob(&aima, 4, left), 0.0);
        let u = env.clone().with_slip(Slip::Uniform(0.3)).unwrap();
        assert!((prob(&u, 2, down) - 0.7).abs() < 1e-15);
        assert!((prob(&u, 2, up) - 0.1).abs() < 1e-15);
        // Stay is deterministic under every preset.
        assert_eq!(sps.successors(s, 0), &[(s, 1.0)]);
        // Corner (1, 1): up and left both stay, so they merge.
        let corner = env.state(1, 1);
        let succ = sps.successors(corner, 1);
        assert_eq!(
            succ.iter().map(|x| x.0).collect::<Vec<_>>(),
            vec![corner, env.state(1, 2), env.state(2, 1)]
        );
        assert!((succ[0].1 - (2.0 / 3.0 + 1.0 / 9.0)).abs() < 1e-15);
        for e in [&sps, &fl, &aima, &u] {
            assert!(!e.is_deterministic());
            let p = e.transition_matrix();
            for i in 0..p.nrows() {
                let sum: f64 = (0..p.ncols()).map(|j| p[(i, j)]).sum();
                assert!((sum - 1.0).abs() < 1e-15, "row {i} sums to {sum}");
            }
            for st in 0..e.n_states() {
                for a in 0..N_ACTIONS {
                    let succ = e.successors(st, a);
                    assert!(succ.windows(2).all(|w| w[0].0 < w[1].0));
                    assert!(succ.iter().all(|x| x.1 > 0.0));
                    if !e.is_free(st) {
                        assert_eq!(succ, &[(st, 1.0)]);
                    }
                }
            }
        }
        // Terminal cells stay absorbing under slip.
        let ep = GridWorld::from_map_str("#####\n#S T#\n#####")
            .unwrap()
            .with_slip(Slip::Sps1999)
            .unwrap();
        let t = ep.state(1, 3);
        assert!((0..N_ACTIONS).all(|a| ep.successors(t, a) == [(t, 1.0)]));
    }

    #[test]
    fn deterministic_and_zero_slip_match_next_state() {
        let env = GridWorld::four_room();
        let zero = env.clone().with_slip(Slip::Uniform(0.0)).unwrap();
        for e in [&env, &zero] {
            assert!(e.is_deterministic());
            for s in 0..e.n_states() {
                for a in 0..N_ACTIONS {
                    assert_eq!(e.successors(s, a), &[(e.next_state(s, a), 1.0)]);
                    assert_eq!(e.sample_next(s, a, 0.999), e.next_state(s, a));
                }
            }
        }
    }

    #[test]
    fn sample_next_follows_cumulative_probabilities() {
        let env = GridWorld::four_room().with_slip(Slip::Aima).unwrap();
        let s = env.state(3, 3);
        // Successors of "right" ascending: up (0.1), right (0.8), down (0.1).
        let succ: Vec<usize> = env.successors(s, 4).iter().map(|x| x.0).collect();
        assert_eq!(
            succ,
            vec![env.state(2, 3), env.state(3, 4), env.state(4, 3)]
        );
        assert_eq!(env.sample_next(s, 4, 0.0), env.state(2, 3));
        assert_eq!(env.sample_next(s, 4, 0.05), env.state(2, 3));
        assert_eq!(env.sample_next(s, 4, 0.5), env.state(3, 4));
        assert_eq!(env.sample_next(s, 4, 0.95), env.state(4, 3));
        assert_eq!(env.sample_next(s, 4, 1.0 - 1e-17), env.state(4, 3));
    }

    #[test]
    fn slip_parses_and_prints() {
        for (text, slip) in [
            ("none", Slip::None),
            ("sps1999", Slip::Sps1999),
            ("FrozenLake", Slip::FrozenLake),
            ("aima", Slip::Aima),
            ("0.25", Slip::Uniform(0.25)),
        ] {
            assert_eq!(text.parse::<Slip>().unwrap(), slip);
            assert_eq!(slip.to_string().parse::<Slip>().unwrap(), slip);
        }
        for bad in ["1.5", "-0.1", "nan", "inf", "slippery", ""] {
            let e = bad.parse::<Slip>().unwrap_err();
            assert!(e.contains("slip"), "{bad}: {e}");
        }
        assert!(
            GridWorld::four_room()
                .with_slip(Slip::Uniform(2.0))
                .is_err()
        );
    }

    #[test]
    fn scaled_four_room_keeps_the_layout() {
        assert_eq!(four_room_text(11).unwrap(), FOUR_ROOM);
        assert_eq!(
            GridWorld::four_room().to_map_string(),
            format!("{FOUR_ROOM}\n")
        );
        let env = GridWorld::from_spec("four-room:11").unwrap();
        assert_eq!(env.free_mask(), GridWorld::four_room().free_mask());
        for n in (11..=39).step_by(2) {
            let env = GridWorld::from_spec(&format!("four-room:{n}")).unwrap();
            assert_eq!((env.rows(), env.cols()), (n, n));
            let w = (n - 3) / 2;
            assert_eq!(env.free_states().len(), 4 * w * w + 4, "four-room:{n}");
            let d = env.bfs_distances(env.state(1, 1));
            assert!(env.free_states().iter().all(|&s| d[s] < usize::MAX), "{n}");
        }
        // The 39-side doors: offsets round(17/3) = 6 and round(34/3) = 11.
        let env = GridWorld::from_spec("four-room:39").unwrap();
        for (r, c) in [(7, 19), (31, 19), (19, 7), (19, 26)] {
            assert!(env.is_free(env.state(r, c)), "door ({r},{c})");
        }
        assert!(env.n_states() <= MAX_STATES);
        for bad in [
            "four-room:12",
            "four-room:9",
            "four-room:41",
            "four-room:x",
            "four-room:",
        ] {
            let e = GridWorld::from_spec(bad).unwrap_err().to_string();
            assert!(e.contains("--map") && e.contains(bad), "{e}");
        }
        let e = GridWorld::from_spec("/nonexistent/map.txt")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("--map") && e.contains("/nonexistent/map.txt"),
            "{e}"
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
