//! The one integration-test binary; a module per area.

mod cli;
mod em;
mod eval;
mod grid;
mod hough;
mod io;
mod pipeline;
mod support;
mod synth;
