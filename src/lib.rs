//! linemap turns registered 2-D laser logs into global line maps: the walls, doors and
//! furniture edges of a building as a few hundred line segments.
//!
//! The pipeline (Sack & Burgard, "A comparison of methods for line extraction from range
//! data"):
//!
//! 1. [`io::load`] a CARMEN log (or a plain point file);
//! 2. [`grid::filter_dynamic`]: an occupancy grid over all scans; beams ending in free
//!    space hit something that moved, and are dropped;
//! 3. extract segments with one of three [`extract::Method`]s: the incremental per-scan
//!    split-and-merge integrator, the offline global iterative Hough transform, or
//!    fuzzy-k-means EM;
//! 4. [`merge::merge_and_extend`]: merge collinear segments, extend them into corners;
//! 5. [`report::evaluate`]: the per-point approximation error.
//!
//! [`pipeline::run`] does all of it; [`cluster`] splits a batch of logs over the tasks of
//! a job array (Slurm, Kubernetes).

pub mod cells;
pub mod cli;
pub mod cluster;
pub mod compare;
pub mod config;
pub mod error;
pub mod eval;
pub mod export;
pub mod extract;
pub mod geom;
pub mod grid;
pub mod io;
pub mod merge;
pub mod output;
pub mod pipeline;
pub mod point_map;
pub mod progress;
pub mod register;
pub mod render;
pub mod report;
mod rng;
pub mod scan;
pub mod scan_lines;
pub mod segment;
pub mod segment_index;
pub mod synth;
pub mod tiles;

pub use config::Config;
pub use error::{Error, Result};
pub use extract::Method;
pub use geom::{Line, Moments, Point2};
pub use pipeline::{Output, run};
pub use point_map::PointMap;
pub use scan::Scan;
pub use segment::Segment;
