//! Loading a trained actor from a checkpoint, the way a robot process does it.
//!
//! A checkpoint is a directory holding `actor.safetensors` (the online actor's weights)
//! and `meta.json` (whose `net` field is the actor's `NetConfig`); the trainer writes
//! more files beside them (critic, targets, optimiser state, replay) to resume training.
//! A path to the `.safetensors` file itself is accepted too; `meta.json` is then looked for
//! beside it.

use crate::actor::{ActorRuntime, NetConfig};
use std::path::{Path, PathBuf};

/// File name of the actor weights inside a checkpoint directory.
pub const ACTOR_FILE: &str = "actor.safetensors";
/// File name of the metadata inside a checkpoint directory.
pub const META_FILE: &str = "meta.json";

/// Why a checkpoint could not be loaded; each names the file.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// The weights file is missing.
    #[error("checkpoint {checkpoint}: {weights} not found")]
    NoWeights {
        /// The checkpoint as given.
        checkpoint: PathBuf,
        /// Where the weights were looked for.
        weights: PathBuf,
    },
    /// The metadata file could not be read.
    #[error("reading checkpoint metadata {path}: {source}")]
    ReadMeta {
        /// The metadata file.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// The metadata is not JSON.
    #[error("parsing checkpoint metadata {path}: {source}")]
    ParseMeta {
        /// The metadata file.
        path: PathBuf,
        /// The parse error.
        source: serde_json::Error,
    },
    /// The metadata has no `net` field.
    #[error("{path}: no \"net\" field")]
    NoNet {
        /// The metadata file.
        path: PathBuf,
    },
    /// The `net` field is not a network configuration of this build.
    #[error("{path}: the \"net\" field is not a network config: {source}")]
    BadNet {
        /// The metadata file.
        path: PathBuf,
        /// The decoding error.
        source: serde_json::Error,
    },
    /// The weights do not load into the network the metadata describes (another layout,
    /// a truncated file).
    #[error("loading actor weights {path}: {source}")]
    Weights {
        /// The weights file.
        path: PathBuf,
        /// candle's error.
        source: candle_core::Error,
    },
    /// The weights hold a NaN or an infinity (a diverged training run, a corrupt file).
    #[error("actor weights {path}: weight {index} (in sorted-name order) is not a finite number")]
    NotFinite {
        /// The weights file.
        path: PathBuf,
        /// Position in the flat vector of every weight.
        index: usize,
    },
}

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
pub fn read_net(meta: &Path) -> Result<NetConfig, CheckpointError> {
    let path = || meta.to_path_buf();
    let text = std::fs::read_to_string(meta).map_err(|source| CheckpointError::ReadMeta {
        path: path(),
        source,
    })?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|source| CheckpointError::ParseMeta {
            path: path(),
            source,
        })?;
    let net = v
        .get("net")
        .ok_or_else(|| CheckpointError::NoNet { path: path() })?;
    serde_json::from_value(net.clone()).map_err(|source| CheckpointError::BadNet {
        path: path(),
        source,
    })
}

/// Loads the actor of the checkpoint at `path` (a directory or its `.safetensors` file).
pub fn load_actor(path: &Path) -> Result<ActorRuntime, CheckpointError> {
    let (weights, meta) = resolve(path);
    if !weights.exists() {
        return Err(CheckpointError::NoWeights {
            checkpoint: path.to_path_buf(),
            weights,
        });
    }
    let net = read_net(&meta)?;
    let weights_error = |source| CheckpointError::Weights {
        path: weights.clone(),
        source,
    };
    let actor = ActorRuntime::load(&net, &weights).map_err(weights_error)?;
    let flat = crate::actor::flat_params(actor.var_map()).map_err(weights_error)?;
    if let Some(index) = flat.iter().position(|w| !w.is_finite()) {
        return Err(CheckpointError::NotFinite {
            path: weights,
            index,
        });
    }
    Ok(actor)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::actor::LearnedKind;

    fn dir() -> PathBuf {
        let d = std::env::temp_dir().join(format!(
            "dme-ckpt-test-{}-{}",
            std::process::id(),
            std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |t| t.as_nanos())
        ));
        std::fs::create_dir_all(&d).expect("temp dir");
        d
    }

    fn write_meta(d: &Path, net: &NetConfig) {
        let meta = serde_json::json!({ "format": 2, "net": net });
        std::fs::write(d.join(META_FILE), meta.to_string()).expect("meta");
    }

    #[test]
    fn a_saved_actor_loads_from_its_directory_and_from_its_weights_file() {
        let d = dir();
        let net = NetConfig::new(LearnedKind::Maddpg);
        let actor = ActorRuntime::new(&net, 5).expect("actor");
        actor.var_map().save(d.join(ACTOR_FILE)).expect("saves");
        write_meta(&d, &net);
        for path in [d.clone(), d.join(ACTOR_FILE)] {
            let loaded = load_actor(&path).expect("loads");
            assert_eq!(loaded.layout_hash(), actor.layout_hash());
        }
        assert_eq!(resolve(&d), (d.join(ACTOR_FILE), d.join(META_FILE)));
        std::fs::remove_dir_all(&d).ok();
    }

    #[test]
    fn each_broken_part_is_named() {
        let d = dir();
        assert!(matches!(
            load_actor(&d),
            Err(CheckpointError::NoWeights { .. })
        ));
        std::fs::write(d.join(ACTOR_FILE), b"not safetensors").expect("write");
        assert!(matches!(
            load_actor(&d),
            Err(CheckpointError::ReadMeta { .. })
        ));
        std::fs::write(d.join(META_FILE), "{").expect("write");
        assert!(matches!(
            load_actor(&d),
            Err(CheckpointError::ParseMeta { .. })
        ));
        std::fs::write(d.join(META_FILE), "{\"format\": 2}").expect("write");
        assert!(matches!(load_actor(&d), Err(CheckpointError::NoNet { .. })));
        std::fs::write(d.join(META_FILE), "{\"net\": {\"kind\": \"tabular\"}}").expect("write");
        assert!(matches!(
            load_actor(&d),
            Err(CheckpointError::BadNet { .. })
        ));
        write_meta(&d, &NetConfig::new(LearnedKind::Maddpg));
        let err = load_actor(&d).err().expect("refused");
        assert!(matches!(err, CheckpointError::Weights { .. }));
        assert!(err.to_string().contains(ACTOR_FILE), "{err}");
        // Weights of another network (DME-DRL's) under MADDPG's metadata.
        let other = NetConfig::new(LearnedKind::DmeDrl);
        ActorRuntime::new(&other, 1)
            .expect("actor")
            .var_map()
            .save(d.join(ACTOR_FILE))
            .expect("saves");
        assert!(matches!(
            load_actor(&d),
            Err(CheckpointError::Weights { .. })
        ));
        // A diverged run's weights: the right layout, one NaN.
        let net = NetConfig::new(LearnedKind::Maddpg);
        let actor = ActorRuntime::new(&net, 1).expect("actor");
        let mut flat = crate::actor::flat_params(actor.var_map()).expect("flat");
        flat[3] = f32::NAN;
        crate::actor::load_flat(actor.var_map(), &flat).expect("loads into the map");
        actor.var_map().save(d.join(ACTOR_FILE)).expect("saves");
        write_meta(&d, &net);
        assert!(matches!(
            load_actor(&d),
            Err(CheckpointError::NotFinite { index: 3, .. })
        ));
        std::fs::remove_dir_all(&d).ok();
    }
}
