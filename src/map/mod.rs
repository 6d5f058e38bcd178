//! Maps: the occupancy grid, its clearance (inflation) and the file loaders.

mod clearance;
mod error;
mod grid;
mod scen;

pub use clearance::ClearanceMap;
pub use error::MapError;
pub use grid::{Cell, CellConvention, CellState, GridError, OccupancyGrid};
pub use scen::{Scenario, load_scen, parse_scen};
