//! The subcommands of `dme`, one module each.

pub mod explore;
pub mod maps;
