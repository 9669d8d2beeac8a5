//! The one integration-test binary; a module per area.

// Test helpers outside #[test] functions unwrap too; a failure there is a test failure.
#![allow(clippy::unwrap_used)]

mod bags;
mod blur;
mod cli;
mod cluster;
mod damage;
mod data_sources;
mod em;
mod eval;
mod exports;
mod far_walls;
mod fuzz;
mod fuzz_bag;
mod golden;
mod grid;
mod help;
mod hough;
mod io;
mod layout;
mod pipeline;
mod properties;
mod register;
mod register_unseen;
mod ros2;
mod scan_lines;
mod sets;
mod support;
mod synth;
mod tiles;
