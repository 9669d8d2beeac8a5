//! Seeded simulated worlds with known truth. Placeholder.

use std::path::Path;

use crate::error::{Error, Result};

/// A simulated world.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "snake_case")]
pub enum World {
    /// An office floor: corridor, rooms, doors, furniture.
    Office,
    /// A circular room.
    Circle,
    /// A large hall with people walking.
    Hall,
}

/// Writes `<world>.log` and `<world>.truth.json` into `out_dir`.
pub fn write_world(_world: World, _seed: u64, _out_dir: &Path) -> Result<()> {
    Err(Error::Config("synth not written yet".into()))
}
