//! The exploration core shared by every process: grids and maps, the sensor model, belief
//! maps, frontiers, planning, coverage, and the wire types and service names of the IPC.
//!
//! Everything here is pure: no process I/O except reading map files and writing images.

pub mod belief;
pub mod choice;
pub mod config;
pub mod coverage;
pub mod frontier;
pub mod grid;
pub mod iox;
pub mod map;
pub mod mapcodec;
pub mod metrics;
pub mod msg;
pub mod plan;
pub mod render;
pub mod rng;
pub mod robot_id;
pub mod rundir;
pub mod scan_skip;
pub mod sensor;
pub mod testing;
pub mod wire;
pub mod zlink;

#[cfg(test)]
mod fuzz_tests;
