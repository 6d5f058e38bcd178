//! Maps: the occupancy grid, its clearance (inflation) and the file loaders.

mod clearance;
mod grid;

pub use clearance::ClearanceMap;
pub use grid::{Cell, CellConvention, CellState, GridError, OccupancyGrid};
