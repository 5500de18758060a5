//! The directory map store, the embedded default: one file per bundle,
//! `<dir>/<name>.waymark.json`.
//!
//! A save is atomic: the bundle is written to a hidden temporary file in the same
//! directory, flushed to disk, renamed over the old file, and the directory is flushed
//! too. A reader therefore sees the old bundle or the new one, never half of either, and
//! a save that fails at any step leaves the old bundle intact (and removes its temporary
//! file). Files that are not `<valid name>.waymark.json` are ignored by [`list`].
//!
//! [`list`]: super::MapStore::list

use std::fs::{self, File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use waymark_maps::bundle::MapBundle;

use super::{BundleInfo, MapStore, StoreError, validate_name};

/// The file name suffix of a stored bundle.
pub const SUFFIX: &str = ".waymark.json";

/// Distinguishes temporary files of concurrent saves in one process.
static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// A map store in a local directory (see the module docs).
#[derive(Debug)]
pub struct DirStore {
    dir: PathBuf,
    /// Test hook: fail a save after writing this many bytes of the temporary file.
    #[cfg(test)]
    fail_after_bytes: Option<usize>,
}

impl DirStore {
    /// Opens the store in `dir`, creating the directory if it is missing.
    pub fn open(dir: impl Into<PathBuf>) -> Result<Self, StoreError> {
        let dir = dir.into();
        fs::create_dir_all(&dir).map_err(|source| StoreError::Io {
            action: "create the map store directory",
            path: dir.clone(),
            source,
        })?;
        Ok(Self {
            dir,
            #[cfg(test)]
            fail_after_bytes: None,
        })
    }

    /// The directory of this store.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The file a bundle of this name is stored in (the name is validated).
    pub fn path_of(&self, name: &str) -> Result<PathBuf, StoreError> {
        validate_name(name)?;
        Ok(self.dir.join(format!("{name}{SUFFIX}")))
    }

    fn write_temp(&self, temp: &Path, bytes: &[u8]) -> io::Result<()> {
        let mut file = OpenOptions::new().write(true).create_new(true).open(temp)?;
        #[cfg(test)]
        if let Some(n) = self.fail_after_bytes {
            file.write_all(&bytes[..n.min(bytes.len())])?;
            return Err(io::Error::other("injected failure"));
        }
        file.write_all(bytes)?;
        file.sync_all()
    }
}

/// Flushes a directory's entries to disk (a no-op where directories cannot be opened).
fn sync_dir(dir: &Path) -> io::Result<()> {
    #[cfg(unix)]
    {
        File::open(dir)?.sync_all()
    }
    #[cfg(not(unix))]
    {
        let _ = dir;
        Ok(())
    }
}

fn read(path: &Path, name: &str) -> Result<Vec<u8>, StoreError> {
    fs::read(path).map_err(|source| {
        if source.kind() == io::ErrorKind::NotFound {
            StoreError::NotFound {
                name: name.to_owned(),
                path: path.to_owned(),
            }
        } else {
            StoreError::Io {
                action: "read map bundle",
                path: path.to_owned(),
                source,
            }
        }
    })
}

fn decode(path: &Path, bytes: &[u8]) -> Result<MapBundle, StoreError> {
    MapBundle::from_json_bytes(bytes).map_err(|source| StoreError::Corrupt {
        path: path.to_owned(),
        source,
    })
}

impl MapStore for DirStore {
    fn save(&self, name: &str, bundle: &MapBundle) -> Result<(), StoreError> {
        let path = self.path_of(name)?;
        let bytes = bundle
            .to_json_bytes()
            .map_err(|source| StoreError::Encode {
                name: name.to_owned(),
                source,
            })?;
        let temp = self.dir.join(format!(
            ".{name}{SUFFIX}.tmp-{}-{}",
            std::process::id(),
            TEMP_COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        let written = self
            .write_temp(&temp, &bytes)
            .map_err(|source| ("write map bundle", temp.clone(), source))
            .and_then(|()| {
                fs::rename(&temp, &path)
                    .map_err(|source| ("replace map bundle", path.clone(), source))
            });
        if let Err((action, at, source)) = written {
            if let Err(e) = fs::remove_file(&temp)
                && e.kind() != io::ErrorKind::NotFound
            {
                tracing::warn!(error = %e, path = %temp.display(), "cannot remove temporary file");
            }
            return Err(StoreError::Io {
                action,
                path: at,
                source,
            });
        }
        sync_dir(&self.dir).map_err(|source| StoreError::Io {
            action: "flush the map store directory",
            path: self.dir.clone(),
            source,
        })?;
        tracing::debug!(name, bytes = bytes.len(), "saved map bundle");
        Ok(())
    }

    fn load(&self, name: &str) -> Result<MapBundle, StoreError> {
        let path = self.path_of(name)?;
        let bytes = read(&path, name)?;
        decode(&path, &bytes)
    }

    /// Every valid bundle file, sorted by name. A file named like a bundle that cannot
    /// be read back fails the listing with [`StoreError::Corrupt`] naming it.
    fn list(&self) -> Result<Vec<BundleInfo>, StoreError> {
        let io_err = |source| StoreError::Io {
            action: "list the map store directory",
            path: self.dir.clone(),
            source,
        };
        let mut out = Vec::new();
        for entry in fs::read_dir(&self.dir).map_err(io_err)? {
            let entry = entry.map_err(io_err)?;
            let file_name = entry.file_name();
            let Some(name) = file_name
                .to_str()
                .and_then(|f| f.strip_suffix(SUFFIX))
                .filter(|n| validate_name(n).is_ok())
            else {
                continue;
            };
            let path = entry.path();
            if !entry.file_type().map_err(io_err)?.is_file() {
                continue;
            }
            let bytes = read(&path, name)?;
            let bundle = decode(&path, &bytes)?;
            out.push(BundleInfo {
                name: name.to_owned(),
                format_version: bundle.format_version,
                created_at: bundle.provenance.created_at.clone(),
                size_bytes: bytes.len() as u64,
            });
        }
        out.sort_by(|a, b| a.name.cmp(&b.name));
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::store::conformance::{sample_bundle, store_conformance};

    fn files_in(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn dir_store_conformance() {
        let tmp = tempfile::tempdir().unwrap();
        let s = DirStore::open(tmp.path().join("new").join("store")).unwrap();
        store_conformance(&s);
        // No temporary files are left behind.
        assert!(
            files_in(s.dir())
                .iter()
                .all(|f| f.ends_with(SUFFIX) && !f.starts_with('.'))
        );
    }

    #[test]
    fn one_file_per_bundle() {
        let tmp = tempfile::tempdir().unwrap();
        let s = DirStore::open(tmp.path()).unwrap();
        s.save("demo", &sample_bundle("2026-01-01T00:00:00Z"))
            .unwrap();
        assert_eq!(files_in(tmp.path()), ["demo.waymark.json"]);
        assert_eq!(
            s.path_of("demo").unwrap(),
            tmp.path().join("demo.waymark.json")
        );
    }

    #[test]
    fn failed_save_leaves_the_old_bundle_intact() {
        let tmp = tempfile::tempdir().unwrap();
        let mut s = DirStore::open(tmp.path()).unwrap();
        let old = sample_bundle("2026-01-01T00:00:00Z");
        s.save("demo", &old).unwrap();
        let old_bytes = fs::read(s.path_of("demo").unwrap()).unwrap();
        s.fail_after_bytes = Some(1000);
        let err = s
            .save("demo", &sample_bundle("2026-03-03T00:00:00Z"))
            .unwrap_err();
        assert!(
            matches!(
                err,
                StoreError::Io {
                    action: "write map bundle",
                    ..
                }
            ),
            "{err:?}"
        );
        assert_eq!(fs::read(s.path_of("demo").unwrap()).unwrap(), old_bytes);
        assert_eq!(s.load("demo").unwrap(), old);
        assert_eq!(files_in(tmp.path()), ["demo.waymark.json"]);
        // A failed first save leaves nothing at all.
        let err = s.save("other", &old).unwrap_err();
        assert!(matches!(err, StoreError::Io { .. }));
        assert!(matches!(s.load("other"), Err(StoreError::NotFound { .. })));
        assert_eq!(files_in(tmp.path()), ["demo.waymark.json"]);
    }

    #[test]
    fn failed_rename_leaves_the_old_bundle_intact() {
        // A directory squatting on the target makes the rename fail.
        let tmp = tempfile::tempdir().unwrap();
        let s = DirStore::open(tmp.path()).unwrap();
        fs::create_dir(tmp.path().join("demo.waymark.json")).unwrap();
        fs::write(tmp.path().join("demo.waymark.json").join("x"), b"x").unwrap();
        let err = s
            .save("demo", &sample_bundle("2026-01-01T00:00:00Z"))
            .unwrap_err();
        assert!(
            matches!(
                err,
                StoreError::Io {
                    action: "replace map bundle",
                    ..
                }
            ),
            "{err:?}"
        );
        assert_eq!(files_in(tmp.path()), ["demo.waymark.json"]);
        assert!(err.to_string().ends_with("demo.waymark.json"), "{err}");
    }

    #[test]
    fn truncated_or_corrupt_bundles_are_rejected_naming_the_file() {
        let tmp = tempfile::tempdir().unwrap();
        let s = DirStore::open(tmp.path()).unwrap();
        s.save("good", &sample_bundle("2026-01-01T00:00:00Z"))
            .unwrap();
        let path = s.path_of("good").unwrap();
        let bytes = fs::read(&path).unwrap();
        fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let err = s.load("good").unwrap_err();
        assert!(
            matches!(&err, StoreError::Corrupt { path: p, .. } if *p == path),
            "{err:?}"
        );
        let msg = err.to_string();
        assert!(msg.ends_with(&path.display().to_string()), "{msg}");
        assert!(std::error::Error::source(&err).is_some());
        // Listing names the broken file too.
        let err = s.list().unwrap_err();
        assert!(matches!(&err, StoreError::Corrupt { path: p, .. } if *p == path));
        // Garbage and an empty file are rejected as well.
        for junk in [&b""[..], b"not json", b"{\"format_version\": 99}"] {
            fs::write(&path, junk).unwrap();
            assert!(matches!(s.load("good"), Err(StoreError::Corrupt { .. })));
        }
    }

    #[test]
    fn list_ignores_other_files() {
        let tmp = tempfile::tempdir().unwrap();
        let s = DirStore::open(tmp.path()).unwrap();
        s.save("demo", &sample_bundle("2026-01-01T00:00:00Z"))
            .unwrap();
        fs::write(tmp.path().join("notes.txt"), b"hello").unwrap();
        fs::write(tmp.path().join(".demo.waymark.json.tmp-1-2"), b"{").unwrap();
        fs::write(tmp.path().join("bad name.waymark.json"), b"{").unwrap();
        let names: Vec<String> = s.list().unwrap().into_iter().map(|i| i.name).collect();
        assert_eq!(names, ["demo"]);
    }
}
