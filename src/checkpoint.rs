//! Where the actor checkpoints of the learned policies are, whether one is usable, and
//! what identifies it: the one place `dme explore`, `dme eval` and the tests look them up.

use anyhow::{Context, Result, bail};
use shared::config::PolicyKind;
use std::path::{Path, PathBuf};

/// Where the shipped checkpoints live, under a checkout.
const SHIPPED_DIR: &str = "assets/checkpoints";

/// Where the shipped checkpoint of a learned policy lives: `assets/checkpoints/POLICY`
/// under the current directory if it is there (a binary copied out of the build tree and
/// run from a checkout), else in the source tree the binary was built from. The path is
/// absolute, so that every process of a run finds it whatever its working directory.
pub fn shipped(policy: PolicyKind) -> Option<String> {
    let dir = policy.learned()?.name();
    let local = format!("{SHIPPED_DIR}/{dir}");
    if Path::new(&local).join("meta.json").is_file()
        && let Ok(abs) = std::fs::canonicalize(&local)
    {
        return Some(abs.display().to_string());
    }
    Some(format!(
        "{}/{SHIPPED_DIR}/{dir}",
        env!("CARGO_MANIFEST_DIR")
    ))
}

/// Checks that the checkpoint at `dir` holds actor weights of `policy` that this build
/// can load (a checkpoint of an older observation layout fails here, before any robot
/// process starts, not in every one of them).
pub fn check(policy: PolicyKind, dir: &Path) -> Result<()> {
    let (weights, meta) = robot_agent::checkpoint::resolve(dir);
    if !weights.exists() {
        bail!("no actor weights at {}", weights.display());
    }
    let Some(kind) = policy.learned() else {
        bail!(
            "{} is not a learned policy: it takes no checkpoint",
            policy.name()
        );
    };
    let net = robot_agent::checkpoint::read_net(&meta)?;
    if net.kind != kind {
        bail!(
            "it holds a {} actor, not a {} one",
            net.kind.name(),
            policy.name()
        );
    }
    robot_agent::checkpoint::load_actor(dir)?;
    Ok(())
}

/// FNV-1a, 64 bits: a stable fingerprint of checkpoint weights.
pub fn fnv1a64(bytes: &[u8]) -> u64 {
    const OFFSET: u64 = 0xcbf2_9ce4_8422_2325;
    const PRIME: u64 = 0x0000_0100_0000_01b3;
    bytes
        .iter()
        .fold(OFFSET, |h, &b| (h ^ u64::from(b)).wrapping_mul(PRIME))
}

/// What identifies the checkpoint at `dir`: the FNV-1a of its actor weights, 16 hex digits.
/// Two copies of the same weights in different places have the same fingerprint.
pub fn fingerprint(dir: &Path) -> Result<String> {
    let (weights, _) = robot_agent::checkpoint::resolve(dir);
    let bytes =
        std::fs::read(&weights).with_context(|| format!("reading {}", weights.display()))?;
    Ok(format!("{:016x}", fnv1a64(&bytes)))
}

/// `path` as a record should name it: relative to the current directory when it lies
/// under it, else as it is (so a report does not depend on where the checkout is).
pub fn relative_to_cwd(path: &Path) -> PathBuf {
    let Ok(cwd) = std::env::current_dir() else {
        return path.to_path_buf();
    };
    match path.strip_prefix(&cwd) {
        Ok(rel) if rel.as_os_str().is_empty() => PathBuf::from("."),
        Ok(rel) => rel.to_path_buf(),
        Err(_) => path.to_path_buf(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fnv1a64_matches_the_reference_test_vectors() {
        // From the FNV reference (isthe.com/chongo/tech/comp/fnv): "" and "a".
        assert_eq!(fnv1a64(b""), 0xcbf2_9ce4_8422_2325);
        assert_eq!(fnv1a64(b"a"), 0xaf63_dc4c_8601_ec8c);
    }

    #[test]
    fn only_learned_policies_have_a_shipped_checkpoint() {
        for policy in [PolicyKind::DmeDrl, PolicyKind::Maddpg] {
            let dir = shipped(policy).expect("learned");
            assert!(Path::new(&dir).is_absolute(), "{dir}");
            assert!(dir.ends_with(&format!("{SHIPPED_DIR}/{}", policy.name())));
        }
        assert_eq!(shipped(PolicyKind::Nf), None);
    }

    #[test]
    fn paths_under_the_current_directory_are_recorded_relative_to_it() {
        let cwd = std::env::current_dir().expect("cwd");
        assert_eq!(
            relative_to_cwd(&cwd.join("assets/checkpoints/maddpg")),
            PathBuf::from("assets/checkpoints/maddpg")
        );
        assert_eq!(relative_to_cwd(&cwd), PathBuf::from("."));
        let elsewhere = Path::new("/definitely/not/under/the/cwd");
        assert_eq!(relative_to_cwd(elsewhere), elsewhere.to_path_buf());
        assert_eq!(
            relative_to_cwd(Path::new("runs/x")),
            PathBuf::from("runs/x")
        );
    }

    #[test]
    fn copies_of_the_same_weights_have_the_same_fingerprint() {
        let dir = std::env::temp_dir().join(format!("dme-ckpt-test-{}", std::process::id()));
        let (a, b) = (dir.join("a"), dir.join("b"));
        let shipped = PathBuf::from(shipped(PolicyKind::Maddpg).expect("learned"));
        let (weights, _) = robot_agent::checkpoint::resolve(&shipped);
        let name = weights.file_name().expect("a file");
        for copy in [&a, &b] {
            std::fs::create_dir_all(copy).expect("dir");
            std::fs::copy(&weights, copy.join(name)).expect("copy");
        }
        let fa = fingerprint(&a).expect("a");
        assert_eq!(fa, fingerprint(&b).expect("b"));
        assert_eq!(fa, fingerprint(&shipped).expect("shipped"));
        assert_eq!(fa.len(), 16);
        let _ = std::fs::remove_dir_all(&dir);
    }
}
