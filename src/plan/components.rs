//! Connected components of the traversable cells for one robot radius, so a goal the start
//! cannot reach is told apart from a search that ran out of budget (issue 18).
//!
//! Two cells are connected when the search could walk from one to the other: 8-connected
//! moves by [`PassableGrid::can_step`], a diagonal only when both orthogonal neighbours are
//! traversable (no corner cutting), exactly as the A* searches move. Such a diagonal step
//! can always be replaced by two orthogonal ones through a traversable neighbour, so these
//! components are exactly the 4-connected components of the traversable cells.
//! [`Components::new`] finds them over runs: each row's maximal runs of traversable cells
//! are joined (union-find) with the runs of the row below that they overlap, and a cell's
//! component is its run's (a binary search in its row). On open maps a row is one or a few
//! runs, so labelling a 16M-cell map costs about one pass over its cells.
//! [`super::PlanningMap::components`] caches the labelling per radius, as it caches the
//! [`PassableGrid`] masks.

use crate::map::Cell;

use super::PassableGrid;

/// One maximal run of traversable cells in a row.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct Run {
    /// First column.
    start: u32,
    /// One past the last column.
    end: u32,
    /// The run's component, 1 to [`Components::count`] once labelled.
    component: u32,
}

/// The components of a [`PassableGrid`]'s traversable cells: equal labels mean a path
/// exists between the two cells for the search; blocked cells have none.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Components {
    width: usize,
    height: usize,
    /// Every row's runs, left to right, rows from the bottom.
    runs: Vec<Run>,
    /// Where each row's runs begin in `runs` (`height + 1` entries).
    row_start: Vec<usize>,
    count: usize,
}

impl Components {
    /// Labels the components of `grid`'s traversable cells. Time O(cells) to read the
    /// mask plus O(runs · α(runs)); memory 12 bytes per run.
    ///
    /// ```
    /// use fusion_nav::map::Cell;
    /// use fusion_nav::plan::{Components, PassableGrid};
    /// // Two free columns split by a wall; the two cells at the top only touch diagonally
    /// // across the wall's corner, which no move may cut.
    /// let mask = [true, false, true, true, false, true];
    /// let grid = PassableGrid::from_mask(3, 2, &mask);
    /// let components = Components::new(&grid);
    /// assert_eq!(components.count(), 2);
    /// assert!(components.connected(Cell::new(0, 0), Cell::new(0, 1)));
    /// assert!(!components.connected(Cell::new(0, 0), Cell::new(2, 1)));
    /// ```
    pub fn new(grid: &PassableGrid) -> Self {
        let (width, height) = (grid.width(), grid.height());
        let mut runs: Vec<Run> = Vec::new();
        let mut row_start = Vec::with_capacity(height + 1);
        let mut parent: Vec<u32> = Vec::new();
        for y in 0..height {
            row_start.push(runs.len());
            let mut x = 0;
            while x < width {
                if !grid.is_passable(Cell::new(x as i32, y as i32)) {
                    x += 1;
                    continue;
                }
                let start = x;
                while x < width && grid.is_passable(Cell::new(x as i32, y as i32)) {
                    x += 1;
                }
                let id = runs.len() as u32;
                runs.push(Run { start: start as u32, end: x as u32, component: 0 });
                parent.push(id);
            }
            if y > 0 {
                join_rows(&runs, row_start[y - 1]..row_start[y], row_start[y]..runs.len(), &mut parent);
            }
        }
        row_start.push(runs.len());
        let mut count = 0u32;
        let mut root_label = vec![0u32; runs.len()];
        for (i, run) in runs.iter_mut().enumerate() {
            let root = find(&mut parent, i as u32) as usize;
            if root_label[root] == 0 {
                count += 1;
                root_label[root] = count;
            }
            run.component = root_label[root];
        }
        Self { width, height, runs, row_start, count: count as usize }
    }

    /// How many components there are.
    pub fn count(&self) -> usize {
        self.count
    }

    /// The component of a cell, 1 to [`Self::count`]; `None` for a blocked cell or one off
    /// the grid. O(log runs of its row).
    pub fn label(&self, cell: Cell) -> Option<u32> {
        let inside =
            cell.x >= 0 && cell.y >= 0 && (cell.x as usize) < self.width && (cell.y as usize) < self.height;
        if !inside {
            return None;
        }
        let row = &self.runs[self.row_start[cell.y as usize]..self.row_start[cell.y as usize + 1]];
        let x = cell.x as u32;
        let i = row.partition_point(|run| run.end <= x);
        row.get(i).filter(|run| run.start <= x).map(|run| run.component)
    }

    /// Whether the search can walk from `a` to `b` (both traversable and in one component).
    pub fn connected(&self, a: Cell, b: Cell) -> bool {
        matches!((self.label(a), self.label(b)), (Some(la), Some(lb)) if la == lb)
    }
}

/// Joins every run of the row `above` with the runs of the row `below` it overlaps (shares
/// a column with: an orthogonal step joins them). Both ranges index `runs`, left to right.
fn join_rows(runs: &[Run], below: std::ops::Range<usize>, above: std::ops::Range<usize>, parent: &mut [u32]) {
    let (mut i, mut j) = (below.start, above.start);
    while i < below.end && j < above.end {
        let (a, b) = (runs[i], runs[j]);
        if a.start < b.end && b.start < a.end {
            union(parent, i as u32, j as u32);
        }
        // Step past whichever run ends first; the other may overlap the next one.
        if a.end <= b.end {
            i += 1;
        } else {
            j += 1;
        }
    }
}

/// The root of `i`, halving the path on the way.
fn find(parent: &mut [u32], mut i: u32) -> u32 {
    while parent[i as usize] != i {
        let grand = parent[parent[i as usize] as usize];
        parent[i as usize] = grand;
        i = grand;
    }
    i
}

/// Joins the sets of `a` and `b` (the smaller root becomes the parent, so labels are
/// deterministic).
fn union(parent: &mut [u32], a: u32, b: u32) {
    let (ra, rb) = (find(parent, a), find(parent, b));
    if ra != rb {
        let (lo, hi) = if ra < rb { (ra, rb) } else { (rb, ra) };
        parent[hi as usize] = lo;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(rows: &[&str]) -> PassableGrid {
        // rows[0] is the top row, as in `OccupancyGrid::from_ascii`.
        let height = rows.len();
        let width = rows[0].len();
        let mut mask = vec![false; width * height];
        for (r, row) in rows.iter().enumerate() {
            for (x, c) in row.chars().enumerate() {
                mask[(height - 1 - r) * width + x] = c == '.';
            }
        }
        PassableGrid::from_mask(width, height, &mask)
    }

    /// A brute-force oracle: a flood fill from `a` by `can_step`.
    fn reachable(grid: &PassableGrid, a: Cell, b: Cell) -> bool {
        if !grid.is_passable(a) || !grid.is_passable(b) {
            return false;
        }
        let mut seen = vec![false; grid.width() * grid.height()];
        let mut stack = vec![a];
        seen[a.y as usize * grid.width() + a.x as usize] = true;
        while let Some(c) = stack.pop() {
            if c == b {
                return true;
            }
            for dy in -1..=1 {
                for dx in -1..=1 {
                    let n = Cell::new(c.x + dx, c.y + dy);
                    if grid.can_step(c, n) && !seen[n.y as usize * grid.width() + n.x as usize] {
                        seen[n.y as usize * grid.width() + n.x as usize] = true;
                        stack.push(n);
                    }
                }
            }
        }
        false
    }

    #[test]
    fn a_closed_box_is_its_own_component() {
        let g = grid(&["........", ".####...", ".#..#...", ".####...", "........"]);
        let c = Components::new(&g);
        assert_eq!(c.count(), 2);
        assert!(!c.connected(Cell::new(0, 0), Cell::new(2, 2)));
        assert!(c.connected(Cell::new(2, 2), Cell::new(3, 2)));
        assert!(c.connected(Cell::new(0, 0), Cell::new(7, 4)));
        assert_eq!(c.label(Cell::new(1, 1)), None, "a wall cell has no component");
        assert_eq!(c.label(Cell::new(-1, 0)), None);
    }

    #[test]
    fn diagonal_gaps_do_not_connect() {
        // The free cells meet only corner to corner: no move may cut a corner.
        let g = grid(&[".#", "#."]);
        let c = Components::new(&g);
        assert_eq!(c.count(), 2);
        assert!(!c.connected(Cell::new(0, 1), Cell::new(1, 0)));
    }

    #[test]
    fn labels_agree_with_a_flood_fill_on_random_grids() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(18);
        for _ in 0..40 {
            let (width, height) = (rng.random_range(1..14), rng.random_range(1..14));
            let density = rng.random_range(0.1..0.6);
            let mask: Vec<bool> = (0..width * height).map(|_| !rng.random_bool(density)).collect();
            let g = PassableGrid::from_mask(width, height, &mask);
            let c = Components::new(&g);
            let cells: Vec<Cell> =
                (0..height as i32).flat_map(|y| (0..width as i32).map(move |x| Cell::new(x, y))).collect();
            for &a in &cells {
                assert_eq!(c.label(a).is_some(), g.is_passable(a));
                for &b in &cells {
                    assert_eq!(c.connected(a, b), reachable(&g, a, b), "{a:?} {b:?} in {mask:?}");
                }
            }
        }
    }

    #[test]
    fn labels_agree_with_a_flood_fill_on_a_maze() {
        let rows = [
            "..#.....#..",
            ".##.###.#.#",
            "....#.#...#",
            "###.#.####.",
            "..#...#....",
            ".#.#.#..#.#",
            "...#...#...",
        ];
        let g = grid(&rows);
        let c = Components::new(&g);
        let cells: Vec<Cell> = (0..g.height() as i32)
            .flat_map(|y| (0..g.width() as i32).map(move |x| Cell::new(x, y)))
            .collect();
        for &a in &cells {
            for &b in &cells {
                assert_eq!(c.connected(a, b), reachable(&g, a, b), "{a:?} {b:?}");
            }
        }
    }
}
