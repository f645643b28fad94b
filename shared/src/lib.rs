//! The exploration core shared by every process: grids and maps, the sensor model, belief
//! maps, frontiers, planning, coverage, and the wire types and service names of the IPC.
//!
//! Everything here is pure: no process I/O except reading map files and writing images.

pub mod grid;
pub mod map;
pub mod sensor;
pub mod belief;
pub mod frontier;
pub mod plan;
pub mod coverage;
pub mod mapcodec;
pub mod msg;
pub mod rng;
pub mod iox;
pub mod render;
pub mod config;
pub mod metrics;
