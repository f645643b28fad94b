//! The exploration core shared by every process: grids and maps, the sensor model, belief
//! maps, frontiers, planning, coverage, and the wire types and service names of the IPC.
//!
//! Everything here is pure: no process I/O except reading map files and writing images.

pub mod grid;
pub mod map;
pub mod render;
