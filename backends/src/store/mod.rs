//! The map store: where map bundles are kept between the phases.
//!
//! The server saves the [`MapBundle`] it prepared; the wearable loads it at start-up; the
//! console lists what is there. Bundles are addressed by a short site name (see
//! [`validate_name`]).
//!
//! **Versions.** Every publish of a site adds a version, numbered 1, 2, 3 … and never
//! changed afterwards; "current" is a pointer to one of them that moves only by a
//! conditional update ([`MapStore::set_current`] with the version the caller last saw),
//! so two publishers never overwrite each other silently: one moves it, the other gets
//! [`StoreError::Conflict`]. Rolling back is moving the pointer to an older version; the
//! versions stay. [`MapStore::save`] is publish-and-make-current, [`MapStore::load`]
//! reads the current version.
//!
//! Backends, picked by [`StoreConfig`]:
//!
//! | `backend` | what | where |
//! |---|---|---|
//! | `dir` | a local directory: versions, a pointer and a copy of the current bundle, each written atomically, publishers locked per site (embedded default) | [`dir`] |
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

/// Where map bundles are published, versioned, loaded and listed (see the module docs).
///
/// Object-safe, `Send` and `Sync`: one store may serve several threads (and several
/// processes may share one store: the `dir` backend locks each site).
pub trait MapStore: Send + Sync {
    /// Adds `bytes` (an encoded bundle; it must decode) as the next version of `site` and
    /// returns that version. It does not move "current". Never replaces a version: two
    /// publishers at once get two versions.
    fn publish(&self, site: &str, bytes: &[u8]) -> Result<VersionInfo, StoreError>;

    /// The versions of `site`, oldest first ([`StoreError::NotFound`] for no such site).
    fn versions(&self, site: &str) -> Result<Vec<VersionInfo>, StoreError>;

    /// The bytes of version `version` of `site`.
    fn fetch(&self, site: &str, version: u64) -> Result<Vec<u8>, StoreError>;

    /// The version "current" points at ([`StoreError::NotFound`] for no such site).
    fn current(&self, site: &str) -> Result<VersionInfo, StoreError>;

    /// Moves "current" of `site` to `version`, if it still points at `expected` (`None`:
    /// only if the site has no current version yet); [`StoreError::Conflict`] otherwise,
    /// with nothing changed. Returns the new current version.
    fn set_current(
        &self,
        site: &str,
        version: u64,
        expected: Option<u64>,
    ) -> Result<VersionInfo, StoreError>;

    /// Every site with a current version, sorted by name.
    fn sites(&self) -> Result<Vec<String>, StoreError>;

    /// Publishes `bundle` as a new version of `name` and makes it current (retrying the
    /// pointer's move if another publisher moved it meanwhile: the newest save wins,
    /// and every save stays as a version). Either succeeds whole or leaves "current" as
    /// it was.
    fn save(&self, name: &str, bundle: &MapBundle) -> Result<(), StoreError> {
        validate_name(name)?;
        let bytes = bundle
            .to_json_bytes()
            .map_err(|source| StoreError::Encode {
                name: name.to_owned(),
                source,
            })?;
        let v = self.publish(name, &bytes)?;
        let mut tries = 0;
        loop {
            let seen = match self.current(name) {
                Ok(c) => Some(c.version),
                Err(StoreError::NotFound { .. }) => None,
                Err(e) => return Err(e),
            };
            match self.set_current(name, v.version, seen) {
                Ok(_) => return Ok(()),
                Err(StoreError::Conflict { .. }) if tries < 8 => tries += 1,
                Err(e) => return Err(e),
            }
        }
    }

    /// Loads the current bundle of `name`.
    fn load(&self, name: &str) -> Result<MapBundle, StoreError> {
        let v = self.current(name)?;
        let bytes = self.fetch(name, v.version)?;
        MapBundle::from_json_bytes(&bytes).map_err(|source| StoreError::Corrupt {
            path: PathBuf::from(format!("{name} version {}", v.version)),
            source,
        })
    }

    /// Every site's current bundle, sorted by name.
    fn list(&self) -> Result<Vec<BundleInfo>, StoreError> {
        let mut out = Vec::new();
        for name in self.sites()? {
            let v = self.current(&name)?;
            out.push(BundleInfo {
                name,
                format_version: v.format_version,
                created_at: v.created_at,
                size_bytes: v.size_bytes,
            });
        }
        Ok(out)
    }
}

/// One version of a site: what [`MapStore::versions`] and [`MapStore::current`] tell.
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct VersionInfo {
    /// Its number: 1, 2, 3 … in publishing order (0: a bundle copied into a `dir`
    /// store by hand, not published).
    pub version: u64,
    /// SHA-256 of its bytes, lower-case hex.
    pub sha256: String,
    /// Size of its bytes.
    pub size_bytes: u64,
    /// The bundle's format version.
    pub format_version: u32,
    /// When the bundle was made (its provenance).
    pub created_at: String,
    /// When it was published (RFC 3339, UTC).
    pub published_at: String,
}

impl VersionInfo {
    /// The record of `bytes` as version `version`, published at `published_at`; the
    /// bytes must decode as a bundle.
    pub fn of(
        version: u64,
        bytes: &[u8],
        published_at: String,
    ) -> Result<Self, waymark_maps::bundle::BundleError> {
        let bundle = MapBundle::from_json_bytes(bytes)?;
        Ok(Self {
            version,
            sha256: sha256_hex(bytes),
            size_bytes: bytes.len() as u64,
            format_version: bundle.format_version,
            created_at: bundle.provenance.created_at,
            published_at,
        })
    }
}

/// SHA-256 of `bytes`, lower-case hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    use sha2::Digest;
    let digest = sha2::Sha256::digest(bytes);
    let mut s = String::with_capacity(64);
    for b in digest {
        s.push_str(&format!("{b:02x}"));
    }
    s
}

/// RFC 3339 UTC of a time since the Unix epoch (`2026-12-12T09:43:00Z`), without a date
/// crate (Howard Hinnant's civil-from-days).
pub fn rfc3339(t: std::time::SystemTime) -> String {
    let secs = t
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}Z",
        rem / 3600,
        (rem % 3600) / 60,
        rem % 60
    )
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
    /// "Current" was not where the caller last saw it: another publisher moved it. Nothing
    /// was changed; read "current" again and decide.
    #[error(
        "map {name:?}: current version is {actual:?}, not {expected:?} as expected (someone \
         else published meanwhile); nothing was changed"
    )]
    Conflict {
        /// The site.
        name: String,
        /// The version the caller expected "current" to be at.
        expected: Option<u64>,
        /// Where it was.
        actual: Option<u64>,
    },
    /// What was to be published is not a bundle this build can read. Nothing was
    /// stored; retrying does not help.
    #[error("map {name:?}: not a valid map bundle")]
    InvalidBundle {
        /// The site.
        name: String,
        /// What the bundle decoder said.
        #[source]
        source: BundleError,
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
