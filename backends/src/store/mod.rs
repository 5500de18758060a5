//! The map store: where map bundles are kept between the phases.
//!
//! The server saves the [`MapBundle`] it prepared; the wearable loads it at start-up; the
//! console lists what is there. Bundles are addressed by a short name (see
//! [`validate_name`]).
//!
//! Backends, picked by [`StoreConfig`]:
//!
//! | `backend` | what | where |
//! |---|---|---|
//! | `dir` | one file per bundle in a local directory, saved atomically (embedded default) | [`dir`] |
//! | `http` | the map server over HTTP | not written yet: [`StoreError::NotInBuild`] |
//!
//! A store needs nothing but its config to open ([`StoreConfig::open`]); a store in
//! another crate (the HTTP client of the map server) implements [`MapStore`] and runs
//! `conformance::store_conformance` (feature `testing`).

pub mod conformance;
pub mod dir;

use std::path::PathBuf;

use serde::{Deserialize, Serialize};
use waymark_maps::bundle::{BundleError, MapBundle};

use crate::open::NotInBuild;

pub use dir::DirStore;

/// Where map bundles are saved, loaded and listed.
///
/// Object-safe, `Send` and `Sync`: one store may serve several threads.
pub trait MapStore: Send + Sync {
    /// Saves `bundle` under `name`, replacing any bundle of that name. A save either
    /// succeeds whole or leaves the previous bundle as it was.
    fn save(&self, name: &str, bundle: &MapBundle) -> Result<(), StoreError>;

    /// Loads the bundle saved under `name`.
    fn load(&self, name: &str) -> Result<MapBundle, StoreError>;

    /// Every bundle in the store, sorted by name.
    fn list(&self) -> Result<Vec<BundleInfo>, StoreError>;
}

/// What [`MapStore::list`] tells about one bundle.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BundleInfo {
    /// The name it is saved under.
    pub name: String,
    /// The bundle's format version.
    pub format_version: u32,
    /// When the bundle was made (its provenance), as the bundle records it.
    pub created_at: String,
    /// Size of the stored bundle, bytes.
    pub size_bytes: u64,
}

/// Why a map store operation failed.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum StoreError {
    /// The bundle name is not allowed (see [`validate_name`]). Nothing was touched;
    /// retrying does not help: choose another name.
    #[error("invalid map name {name:?}: {reason}")]
    InvalidName {
        /// The rejected name.
        name: String,
        /// Why it was rejected.
        reason: &'static str,
    },
    /// No bundle is saved under this name. Retrying helps only once one is saved.
    #[error("no map bundle named {name:?}: {path}")]
    NotFound {
        /// The name asked for.
        name: String,
        /// Where it was looked for.
        path: PathBuf,
    },
    /// A stored bundle cannot be read back: it is corrupt, truncated or of an unknown
    /// format version. Retrying does not help: save the bundle again or remove the file.
    #[error("corrupt or unreadable map bundle: {path}")]
    Corrupt {
        /// The offending file.
        path: PathBuf,
        /// What the bundle decoder said.
        #[source]
        source: BundleError,
    },
    /// The bundle could not be encoded for saving. Nothing was written; retrying does
    /// not help: the bundle itself is at fault.
    #[error("cannot encode map bundle {name:?}")]
    Encode {
        /// The name it was to be saved under.
        name: String,
        /// What the bundle encoder said.
        #[source]
        source: BundleError,
    },
    /// The file system failed (permission denied, disk full, directory missing …). A
    /// failed save leaves the previous bundle intact. Retrying helps once the cause is
    /// fixed.
    #[error("cannot {action}: {path}")]
    Io {
        /// What was being done, e.g. `write map bundle`.
        action: &'static str,
        /// The file or directory involved.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// The chosen backend is not compiled into this build (or not written yet).
    /// Retrying does not help: rebuild with the feature it names, or choose another
    /// backend.
    #[error(transparent)]
    NotInBuild(#[from] NotInBuild),
}

/// Picks and configures a map store backend: `[store] backend = "dir"`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "backend", rename_all = "snake_case", deny_unknown_fields)]
pub enum StoreConfig {
    /// A local directory (created if missing).
    Dir {
        /// The directory holding `<name>.waymark.json` files.
        path: PathBuf,
    },
    /// The map server over HTTP (not in this build yet).
    Http {
        /// The server's base URL.
        url: String,
    },
}

impl StoreConfig {
    /// Opens the configured backend.
    pub fn open(&self) -> Result<Box<dyn MapStore>, StoreError> {
        match self {
            Self::Dir { path } => Ok(Box::new(DirStore::open(path)?)),
            Self::Http { .. } => Err(NotInBuild {
                kind: "map store",
                backend: "http",
                feature: None,
            }
            .into()),
        }
    }
}

/// The longest allowed bundle name, characters.
pub const MAX_NAME_LEN: usize = 64;

/// Checks a bundle name: 1 to [`MAX_NAME_LEN`] ASCII letters, digits, `.`, `_` or `-`,
/// starting with a letter or digit, without `..`. So a name is never a path: it holds
/// no separator, cannot climb out of the store, and is never hidden.
pub fn validate_name(name: &str) -> Result<(), StoreError> {
    let reason = if name.is_empty() {
        Some("it is empty")
    } else if name.len() > MAX_NAME_LEN {
        Some("it is longer than 64 characters")
    } else if name.contains(['/', '\\']) {
        Some("it must not contain a path separator")
    } else if name.contains("..") {
        Some("it must not contain \"..\"")
    } else if !name.starts_with(|c: char| c.is_ascii_alphanumeric()) {
        Some("it must start with a letter or a digit")
    } else if !name
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'))
    {
        Some("it may hold only letters, digits, '.', '_' and '-'")
    } else {
        None
    };
    match reason {
        Some(reason) => Err(StoreError::InvalidName {
            name: name.to_owned(),
            reason,
        }),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_checked_with_clear_reasons() {
        for ok in ["demo", "floor-2", "a.b_c", "0", "Building_7.rev3"] {
            validate_name(ok).unwrap();
        }
        let reason = |n: &str| match validate_name(n) {
            Err(StoreError::InvalidName { reason, .. }) => reason,
            other => panic!("{n:?}: {other:?}"),
        };
        assert_eq!(reason(""), "it is empty");
        assert_eq!(reason("a/b"), "it must not contain a path separator");
        assert_eq!(reason("../x"), "it must not contain a path separator");
        assert_eq!(reason("a..b"), "it must not contain \"..\"");
        assert_eq!(reason("-x"), "it must start with a letter or a digit");
        let msg = validate_name("a b").unwrap_err().to_string();
        assert_eq!(
            msg,
            "invalid map name \"a b\": it may hold only letters, digits, '.', '_' and '-'"
        );
    }

    #[test]
    fn http_is_named_but_not_in_this_build() {
        let err = StoreConfig::Http {
            url: "http://localhost".into(),
        }
        .open()
        .err()
        .expect("http opened");
        assert!(matches!(err, StoreError::NotInBuild(_)));
        assert!(
            err.to_string()
                .starts_with("the http map store is not in this build; "),
            "{err}"
        );
    }

    #[test]
    fn config_opens_a_dir_store() {
        let tmp = tempfile::tempdir().unwrap();
        let c: StoreConfig = serde_json::from_value(serde_json::json!({
            "backend": "dir",
            "path": tmp.path().join("maps"),
        }))
        .unwrap();
        let s = c.open().unwrap();
        conformance::store_conformance(s.as_ref());
    }
}
