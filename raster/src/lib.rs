//! Algorithms on row-major 2D rasters (cell `(x, y)` at index `y * w + x`), shared by the
//! perception pipelines (`mapping`: the UGV occupancy grid's clearances, the UAV road mask)
//! and the simulator (`sim`: its per-platform cost maps). Pure functions on plain slices.

pub mod distance;

pub use distance::squared_distance_transform;
