//! Loading a trained actor from a checkpoint, the way a robot process does it.
//!
//! A checkpoint is a directory holding `actor.safetensors` (the online actor's weights)
//! and `meta.json` (whose `net` field is the actor's `NetConfig`); the trainer writes
//! more files beside them (critic, targets, optimiser state, replay) to resume training.
//! A path to the `.safetensors` file itself is accepted too; `meta.json` is then looked for
//! beside it.

use crate::actor::{ActorRuntime, NetConfig};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};

/// File name of the actor weights inside a checkpoint directory.
pub const ACTOR_FILE: &str = "actor.safetensors";
/// File name of the metadata inside a checkpoint directory.
pub const META_FILE: &str = "meta.json";

/// The `(weights, metadata)` paths of the checkpoint at `path`.
pub fn resolve(path: &Path) -> (PathBuf, PathBuf) {
    if path.is_dir() {
        (path.join(ACTOR_FILE), path.join(META_FILE))
    } else {
        let dir = path.parent().map_or_else(PathBuf::new, Path::to_path_buf);
        (path.to_path_buf(), dir.join(META_FILE))
    }
}

/// Reads the actor's `NetConfig` from a checkpoint's metadata.
pub fn read_net(meta: &Path) -> Result<NetConfig> {
    let text = std::fs::read_to_string(meta)
        .with_context(|| format!("reading checkpoint metadata {}", meta.display()))?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("parsing checkpoint metadata {}", meta.display()))?;
    let net = v
        .get("net")
        .with_context(|| format!("{}: no \"net\" field", meta.display()))?;
    serde_json::from_value(net.clone()).with_context(|| {
        format!(
            "{}: the \"net\" field is not a network config",
            meta.display()
        )
    })
}

/// Loads the actor of the checkpoint at `path` (a directory or its `.safetensors` file).
pub fn load_actor(path: &Path) -> Result<ActorRuntime> {
    let (weights, meta) = resolve(path);
    if !weights.exists() {
        anyhow::bail!(
            "checkpoint {}: {} not found",
            path.display(),
            weights.display()
        );
    }
    let net = read_net(&meta)?;
    ActorRuntime::load(&net, &weights)
        .with_context(|| format!("loading actor weights {}", weights.display()))
}
