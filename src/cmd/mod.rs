//! The subcommands of `dme`, one module each.

pub mod bench;
pub mod eval;
pub mod explore;
pub mod maps;
pub mod train;
