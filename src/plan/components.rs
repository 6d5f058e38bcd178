//! Connected components of the traversable cells for one robot radius, so a goal the start
//! cannot reach is told apart from a search that ran out of budget (issue 18).
//!
//! Two cells are connected when the search could walk from one to the other: 8-connected
//! moves by [`PassableGrid::can_step`], a diagonal only when both orthogonal neighbours are
//! traversable (no corner cutting), exactly as the A* searches move. That move relation is
//! symmetric, so the components are those of an undirected graph; [`Components::new`]
//! labels them in one raster scan with a union-find over the already scanned neighbours
//! (west, south-west, south, south-east), then a second pass that numbers the roots.
//! [`super::PlanningMap::components`] caches the labelling per radius, as it caches the
//! [`PassableGrid`] masks.

use crate::map::Cell;

use super::PassableGrid;

/// The component label of every cell of a [`PassableGrid`]: equal labels mean a path
/// exists between the two cells for the search; blocked cells have none.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Components {
    width: usize,
    height: usize,
    /// Per cell, row-major from the bottom row: 0 for a blocked cell, else the component
    /// number, 1 to [`Self::count`].
    labels: Vec<u32>,
    count: usize,
}

impl Components {
    /// Labels the components of `grid`'s traversable cells. Time O(cells · α(cells)),
    /// memory 4 bytes per cell.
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
        let mut parent: Vec<u32> = (0..(width * height) as u32).collect();
        // Neighbours scanned before a cell: west, south-west, south, south-east.
        const EARLIER: [(i32, i32); 4] = [(-1, 0), (-1, -1), (0, -1), (1, -1)];
        for y in 0..height {
            for x in 0..width {
                let cell = Cell::new(x as i32, y as i32);
                if !grid.is_passable(cell) {
                    continue;
                }
                let i = (y * width + x) as u32;
                for (dx, dy) in EARLIER {
                    let next = Cell::new(cell.x + dx, cell.y + dy);
                    if grid.can_step(cell, next) {
                        let j = (next.y as usize * width + next.x as usize) as u32;
                        union(&mut parent, i, j);
                    }
                }
            }
        }
        let mut labels = vec![0u32; width * height];
        let mut count = 0u32;
        for i in 0..width * height {
            let cell = Cell::new((i % width) as i32, (i / width) as i32);
            if !grid.is_passable(cell) {
                continue;
            }
            let root = find(&mut parent, i as u32) as usize;
            if labels[root] == 0 {
                count += 1;
                labels[root] = count;
            }
            labels[i] = labels[root];
        }
        Self { width, height, labels, count: count as usize }
    }

    /// How many components there are.
    pub fn count(&self) -> usize {
        self.count
    }

    /// The component of a cell; `None` for a blocked cell or one off the grid.
    pub fn label(&self, cell: Cell) -> Option<u32> {
        let inside =
            cell.x >= 0 && cell.y >= 0 && (cell.x as usize) < self.width && (cell.y as usize) < self.height;
        if !inside {
            return None;
        }
        Some(self.labels[cell.y as usize * self.width + cell.x as usize]).filter(|&l| l != 0)
    }

    /// Whether the search can walk from `a` to `b` (both traversable and in one component).
    pub fn connected(&self, a: Cell, b: Cell) -> bool {
        matches!((self.label(a), self.label(b)), (Some(la), Some(lb)) if la == lb)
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
