//! The recorder of a build without the `rerun` feature: it cannot be opened, so none of its
//! methods can ever run (the type has no values); the callers compile the same either way.

use crate::{EpisodeRecording, MergeStats, Role, VizConfig, VizError};
use shared::grid::{Belief, Cell, Truth};
use shared::msg::LinkFlags;
use std::path::Path;

/// A recorder that cannot exist: [`Recorder::open`] always fails with
/// [`VizError::NotBuilt`].
#[derive(Debug)]
pub enum Recorder {}

#[allow(missing_docs, clippy::missing_errors_doc, clippy::too_many_arguments)]
impl Recorder {
    /// Always [`VizError::NotBuilt`].
    pub fn open(_: &VizConfig, _: &EpisodeRecording, _: Role) -> Result<Self, VizError> {
        Err(VizError::NotBuilt)
    }
    pub fn layout(&self, _: usize) {
        match *self {}
    }
    pub fn tick(&self, _: u64) {
        match *self {}
    }
    pub fn map_due(&mut self, _: u64) -> bool {
        match *self {}
    }
    pub fn truth(&self, _: u32, _: u32, _: &[Truth]) {
        match *self {}
    }
    pub fn pose(&mut self, _: usize, _: Cell, _: bool) {
        match *self {}
    }
    pub fn trail(&self, _: usize, _: &[Cell]) {
        match *self {}
    }
    pub fn commitment(&self, _: usize, _: Option<Cell>, _: &[Cell]) {
        match *self {}
    }
    pub fn links(&mut self, _: &[Cell], _: &[(usize, usize, LinkFlags)]) {
        match *self {}
    }
    pub fn message(&self, _: usize, _: &[usize], _: u32, _: u32, _: u64) {
        match *self {}
    }
    pub fn metrics(&mut self, _: f64, _: f64, _: u64) {
        match *self {}
    }
    pub fn flush_columns_if_due(&mut self) {
        match *self {}
    }
    pub fn belief(
        &mut self,
        _: usize,
        _: u32,
        _: u32,
        _: &[Belief],
        _: Cell,
        _: impl Iterator<Item = Cell>,
    ) {
        match *self {}
    }
    pub fn sectors(&self, _: usize, _: &[f32]) {
        match *self {}
    }
    pub fn finish(self) -> Result<(), VizError> {
        match self {}
    }
}

/// Always [`VizError::NotBuilt`].
pub fn spawn_viewer(_port: u16) -> Result<String, VizError> {
    Err(VizError::NotBuilt)
}

/// Always [`VizError::NotBuilt`].
pub fn check_connect(_addr: &str) -> Result<String, VizError> {
    Err(VizError::NotBuilt)
}

/// Always [`VizError::NotBuilt`].
pub fn merge(_parts_dir: &Path, _out: &Path) -> Result<MergeStats, VizError> {
    Err(VizError::NotBuilt)
}
