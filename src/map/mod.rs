//! Maps: the occupancy grid, its clearance (inflation) and the file loaders.

mod clearance;
mod error;
mod grid;

pub use clearance::ClearanceMap;
pub use error::MapError;
pub use grid::{Cell, CellConvention, CellState, GridError, OccupancyGrid};
