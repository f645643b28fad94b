//! The run's secret: only processes that know it may open a Zenoh link to a process of the
//! run (Zenoh's user-password authentication: the accepting side sends a random challenge
//! and checks an HMAC of the secret, so the secret itself never crosses the link).
//!
//! The launcher makes one per run from the operating system's random source (unless
//! [`SECRET_ENV`] gives one) and keeps it in the run directory, which only its user can
//! read; processes it starts read it there, and a process that joins from another host
//! gets it from [`SECRET_ENV`]. It is not part of the run's configuration, so it is never
//! served or written into a result. It is the one random value that does not come
//! from the run's seed: it decides nothing about the run. The launcher prints it (in the
//! join command), and Zenoh's debug log (`RUST_LOG=zenoh=debug`) shows it.

use super::ZenohError;
use std::io::{Read, Write};
use std::os::unix::fs::OpenOptionsExt;
use std::path::{Path, PathBuf};

/// Environment variable that carries the run's secret to `dme agent --connect` (and that
/// a launcher uses instead of making one).
pub const SECRET_ENV: &str = "DME_RUN_SECRET";
/// File of the secret in the run directory.
pub const SECRET_FILE: &str = "zenoh-secret";
/// Shortest secret accepted, in characters: the 32 hex digits of 128 random bits (the
/// challenge and its answer cross the link in the clear, so a short secret could be
/// guessed offline).
pub const MIN_SECRET_LEN: usize = 32;
/// The user name every process of a run presents with the secret.
const USER: &str = "dme";

/// A run's secret (its `Debug` does not show it).
#[derive(Clone, PartialEq, Eq)]
pub struct Secret(String);

impl std::fmt::Debug for Secret {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Secret(***)")
    }
}

impl Secret {
    /// `text` as a secret: at least [`MIN_SECRET_LEN`] printable ASCII characters, no
    /// spaces and no `:` (Zenoh's dictionary separates user and password with it).
    pub fn new(text: &str) -> Result<Self, ZenohError> {
        let bad = |why: &str| ZenohError::new("the run's secret", why);
        if text.len() < MIN_SECRET_LEN {
            return Err(bad(&format!(
                "too short ({} characters, at least {MIN_SECRET_LEN})",
                text.len()
            )));
        }
        if !text.bytes().all(|b| b.is_ascii_graphic() && b != b':') {
            return Err(bad(
                "only printable ASCII without spaces or ':' is accepted",
            ));
        }
        Ok(Self(text.to_string()))
    }

    /// 128 bits from the operating system's random source, in hex.
    pub fn generate() -> Result<Self, ZenohError> {
        let mut bytes = [0u8; 16];
        std::fs::File::open("/dev/urandom")
            .and_then(|mut f| f.read_exact(&mut bytes))
            .map_err(|e| ZenohError::new("making the run's secret from /dev/urandom", e))?;
        Ok(Self(bytes.iter().map(|b| format!("{b:02x}")).collect()))
    }

    /// The secret [`SECRET_ENV`] holds, if it is set.
    pub fn from_env() -> Result<Option<Self>, ZenohError> {
        match std::env::var(SECRET_ENV) {
            Ok(v) => Self::new(v.trim()).map(Some),
            Err(std::env::VarError::NotPresent) => Ok(None),
            Err(e) => Err(ZenohError::new(SECRET_ENV, e)),
        }
    }

    /// The secret kept in run directory `dir`.
    pub fn read_from(dir: &Path) -> Result<Self, ZenohError> {
        let path = dir.join(SECRET_FILE);
        let text = std::fs::read_to_string(&path)
            .map_err(|e| ZenohError::new(format!("reading {}", path.display()), e))?;
        Self::new(text.trim())
    }

    /// The secret of run `run_id`, kept in its run directory on this host.
    pub fn of_run(run_id: &str) -> Result<Self, ZenohError> {
        Self::read_from(Path::new(&crate::rundir::run_dir(run_id)))
    }

    /// Keeps the secret in run directory `dir` (a new file only its owner can read).
    pub fn write_into(&self, dir: &Path) -> Result<(), ZenohError> {
        let path = dir.join(SECRET_FILE);
        private_file(&path)
            .and_then(|mut f| f.write_all(self.0.as_bytes()))
            .map_err(|e| ZenohError::new(format!("writing {}", path.display()), e))
    }

    /// The secret's text (for the join command the launcher prints).
    pub fn reveal(&self) -> &str {
        &self.0
    }

    /// Zenoh's authentication configuration: this process presents the secret, and
    /// accepts links only from processes that present it, listed in the dictionary file
    /// `dictionary` (see [`Dictionary`]).
    pub(super) fn auth_json(&self, dictionary: &Path) -> Result<String, ZenohError> {
        let s = |v: &str| {
            serde_json::to_string(v).map_err(|e| ZenohError::new("writing the secret", e))
        };
        Ok(format!(
            "{{ usrpwd: {{ user: {}, password: {}, dictionary_file: {} }} }}",
            s(USER)?,
            s(&self.0)?,
            s(&dictionary.to_string_lossy())?
        ))
    }
}

/// A new file only its owner can read and write; refuses to follow or reuse anything
/// already at `path`.
fn private_file(path: &Path) -> std::io::Result<std::fs::File> {
    std::fs::OpenOptions::new()
        .write(true)
        .create_new(true)
        .mode(0o600)
        .open(path)
}

/// The dictionary file Zenoh reads the accepted user and secret from while a session
/// opens; removed when dropped (once the session is open).
pub(super) struct Dictionary(PathBuf);

impl Dictionary {
    /// Writes the dictionary of `secret` into a new private file of the temporary
    /// directory.
    pub(super) fn write(secret: &Secret) -> Result<Self, ZenohError> {
        static COUNTER: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let k = COUNTER.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let path = std::env::temp_dir().join(format!(
            "dme-zenoh-{}-{}-{k}.dict",
            nix::unistd::geteuid().as_raw(),
            std::process::id()
        ));
        private_file(&path)
            .and_then(|mut f| writeln!(f, "{USER}:{}", secret.0))
            .map_err(|e| ZenohError::new(format!("writing {}", path.display()), e))?;
        Ok(Self(path))
    }

    /// Its path.
    pub(super) fn path(&self) -> &Path {
        &self.0
    }
}

impl Drop for Dictionary {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.0);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn secrets_are_checked_and_never_shown() {
        assert!(Secret::new("short").is_err());
        assert!(
            Secret::new("0123456789abcdef0123456789abcde").is_err(),
            "31 characters"
        );
        assert!(Secret::new("0123456789abcdef0123456789abcdef").is_ok());
        assert!(Secret::new("has:a:colon-in-it-here-and-long-enough").is_err());
        assert!(Secret::new("has a space in it, too, and is long enough").is_err());
        let s = Secret::generate().expect("random");
        assert_eq!(s.reveal().len(), 32);
        assert_ne!(s, Secret::generate().expect("random"), "two draws differ");
        assert_eq!(Secret::new(s.reveal()).expect("valid"), s);
        assert!(!format!("{s:?}").contains(s.reveal()));
    }

    #[test]
    fn the_secret_file_is_private_and_never_overwritten() {
        use std::os::unix::fs::PermissionsExt;
        let dir = std::env::temp_dir().join(format!("dme-secret-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let s = Secret::generate().expect("random");
        s.write_into(&dir).expect("written");
        let mode = std::fs::metadata(dir.join(SECRET_FILE))
            .expect("meta")
            .permissions()
            .mode();
        assert_eq!(mode & 0o777, 0o600);
        assert_eq!(Secret::read_from(&dir).expect("read"), s);
        assert!(
            Secret::generate()
                .expect("random")
                .write_into(&dir)
                .is_err()
        );
        let d = Dictionary::write(&s).expect("dictionary");
        let path = d.path().to_path_buf();
        assert!(
            std::fs::read_to_string(&path)
                .expect("dict")
                .contains(s.reveal())
        );
        drop(d);
        assert!(
            !path.exists(),
            "the dictionary is removed once the session is open"
        );
        std::fs::remove_dir_all(&dir).expect("cleanup");
    }
}
