//! What a picture of an environment's state shows, independent of how it is drawn: the
//! animations of `metaprl eval --record` and Gymnasium's `render_mode="rgb_array"` draw it
//! (`report::animation`).

/// One environment state, as a picture describes it.
#[derive(Clone, Debug, PartialEq)]
pub enum Scene {
    /// Tower of Hanoi: each peg's discs (sizes 1 = smallest), bottom first.
    Pegs { discs: usize, pegs: [Vec<usize>; 3] },
    /// A grid world, row-major: Stacking's table (plates, the gripper, the pile) or Hiking's
    /// map (ground, stars, the character).
    Grid {
        rows: usize,
        cols: usize,
        cells: Vec<Cell>,
        /// The cell the gripper or character is on.
        agent: usize,
        /// Stacking's pile, bottom first (sizes), and the largest size.
        pile: Option<(Vec<usize>, usize)>,
    },
    /// CartPole: the cart's position (m) and the pole's angle (rad).
    Cart { x: f32, theta: f32 },
}

/// One grid cell.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cell {
    pub ground: Ground,
    /// A plate of this size (Stacking), or a star (Hiking: 0).
    pub item: Option<usize>,
}

/// What a cell is made of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Ground {
    Table,
    Green,
    Grey,
    Water,
}
