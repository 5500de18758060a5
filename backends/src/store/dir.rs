//! The directory map store, the embedded default.
//!
//! ```text
//! <dir>/<site>.waymark.json                   the current bundle (a copy): what
//!                                             `--bundle` and a rig's map folder read
//! <dir>/.versions/<site>/<n>.waymark.json     version n, written once, never replaced
//! <dir>/.versions/<site>/current              the number "current" points at
//! <dir>/.versions/<site>/.lock                the site's lock (publishers in several
//!                                             processes take turns)
//! ```
//!
//! Every file is written atomically: to a hidden temporary file in the same directory,
//! flushed to disk, then renamed into place (a version is hard-linked into place, which
//! fails rather than replace one), and the directory is flushed too. A reader therefore
//! sees the old file or the new one, never half of either, and a write that fails at any
//! step leaves the old state (and removes its temporary file).
//!
//! Moving "current" (under the site's lock): the expected version is checked, the
//! version's bytes replace `<site>.waymark.json`, then the pointer file is replaced. A
//! crash between the two leaves the copy one version ahead of the pointer — each whole;
//! [`MapStore::load`] reads the version the pointer names.
//!
//! A `<site>.waymark.json` with no `.versions/<site>/current` (copied in by hand, or
//! saved by an older waymark) is version 0 of its site; the first publish to the site
//! keeps it, as version 1, so nothing is lost. Files that are not `<valid
//! name>.waymark.json` are ignored by [`list`].
//!
//! [`list`]: super::MapStore::list

use std::fs::{self, File, OpenOptions};
use std::io::{self, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use waymark_maps::bundle::MapBundle;

use super::{MapStore, StoreError, VersionInfo, rfc3339, validate_name};

/// The file name suffix of a stored bundle.
pub const SUFFIX: &str = ".waymark.json";

/// The folder of the versions, inside the store's directory.
pub const VERSIONS: &str = ".versions";

/// Distinguishes temporary files of concurrent saves in one process.
static TEMP_COUNTER: AtomicU64 = AtomicU64::new(0);

/// A map store in a local directory (see the module docs).
#[derive(Debug)]
pub struct DirStore {
    dir: PathBuf,
    /// Test hook: fail a write after writing this many bytes of the temporary file.
    #[cfg(test)]
    fail_after_bytes: Option<usize>,
}

/// A site's lock, held while it lives.
struct SiteLock(File);

impl Drop for SiteLock {
    fn drop(&mut self) {
        if let Err(e) = self.0.unlock() {
            tracing::warn!(error = %e, "cannot unlock a map site");
        }
    }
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

    /// The file the current bundle of a site is copied to (the name is validated).
    pub fn path_of(&self, name: &str) -> Result<PathBuf, StoreError> {
        validate_name(name)?;
        Ok(self.dir.join(format!("{name}{SUFFIX}")))
    }

    /// The folder of a site's versions (the name is validated).
    fn versions_dir(&self, name: &str) -> Result<PathBuf, StoreError> {
        validate_name(name)?;
        Ok(self.dir.join(VERSIONS).join(name))
    }

    /// The file of version `version` of a site (0: the copy, see the module docs).
    pub fn version_path(&self, name: &str, version: u64) -> Result<PathBuf, StoreError> {
        if version == 0 {
            return self.path_of(name);
        }
        Ok(self.versions_dir(name)?.join(format!("{version}{SUFFIX}")))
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

    /// Writes `bytes` to `path` atomically: by renaming over it, or (`replace` false) by
    /// a hard link that fails if `path` exists.
    fn write_atomic(
        &self,
        path: &Path,
        bytes: &[u8],
        replace: bool,
        action: &'static str,
    ) -> Result<(), StoreError> {
        let dir = path.parent().unwrap_or(&self.dir);
        let file = path
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        let temp = dir.join(format!(
            ".{file}.tmp-{}-{}",
            std::process::id(),
            TEMP_COUNTER.fetch_add(1, Ordering::Relaxed)
        ));
        let written = self
            .write_temp(&temp, bytes)
            .map_err(|source| (action, temp.clone(), source))
            .and_then(|()| {
                if replace {
                    fs::rename(&temp, path)
                } else {
                    fs::hard_link(&temp, path)
                }
                .map_err(|source| (action, path.to_owned(), source))
            });
        if let Err(e) = fs::remove_file(&temp)
            && e.kind() != io::ErrorKind::NotFound
        {
            tracing::warn!(error = %e, path = %temp.display(), "cannot remove temporary file");
        }
        if let Err((action, at, source)) = written {
            return Err(StoreError::Io {
                action,
                path: at,
                source,
            });
        }
        sync_dir(dir).map_err(|source| StoreError::Io {
            action: "flush the map store directory",
            path: dir.to_owned(),
            source,
        })
    }

    /// Takes the site's lock (waiting for another publisher), creating its folder.
    fn lock(&self, name: &str) -> Result<SiteLock, StoreError> {
        let dir = self.versions_dir(name)?;
        fs::create_dir_all(&dir).map_err(|source| StoreError::Io {
            action: "create the map site's folder",
            path: dir.clone(),
            source,
        })?;
        let path = dir.join(".lock");
        let io_err = |source| StoreError::Io {
            action: "lock the map site",
            path: path.clone(),
            source,
        };
        let file = OpenOptions::new()
            .create(true)
            .truncate(false)
            .write(true)
            .open(&path)
            .map_err(io_err)?;
        file.lock().map_err(io_err)?;
        Ok(SiteLock(file))
    }

    /// The number in the site's pointer file, if it has one.
    fn pointer(&self, name: &str) -> Result<Option<u64>, StoreError> {
        let path = self.versions_dir(name)?.join("current");
        match fs::read_to_string(&path) {
            Ok(text) => text.trim().parse().map(Some).map_err(|_| StoreError::Io {
                action: "read the map site's current version",
                path,
                source: io::Error::new(io::ErrorKind::InvalidData, "not a version number"),
            }),
            Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(None),
            Err(source) => Err(StoreError::Io {
                action: "read the map site's current version",
                path,
                source,
            }),
        }
    }

    /// Where "current" is: the pointer, or 0 for a copy with no pointer, or nothing.
    fn current_number(&self, name: &str) -> Result<Option<u64>, StoreError> {
        if let Some(n) = self.pointer(name)? {
            return Ok(Some(n));
        }
        Ok(self.path_of(name)?.is_file().then_some(0))
    }

    /// The numbers of a site's versions, ascending.
    fn numbers(&self, name: &str) -> Result<Vec<u64>, StoreError> {
        let dir = self.versions_dir(name)?;
        let entries = match fs::read_dir(&dir) {
            Ok(e) => e,
            Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(Vec::new()),
            Err(source) => {
                return Err(StoreError::Io {
                    action: "list the map site's versions",
                    path: dir,
                    source,
                });
            }
        };
        let mut out: Vec<u64> = entries
            .flatten()
            .filter_map(|e| {
                e.file_name()
                    .to_str()?
                    .strip_suffix(SUFFIX)?
                    .parse::<u64>()
                    .ok()
                    .filter(|&n| n > 0)
            })
            .collect();
        out.sort_unstable();
        Ok(out)
    }

    /// The record of one version, read from its file.
    fn info(&self, name: &str, version: u64) -> Result<VersionInfo, StoreError> {
        let path = self.version_path(name, version)?;
        let bytes = read(&path, name)?;
        let published = fs::metadata(&path)
            .and_then(|m| m.modified())
            .map(rfc3339)
            .unwrap_or_default();
        VersionInfo::of(version, &bytes, published)
            .map_err(|source| StoreError::Corrupt { path, source })
    }

    /// Adds a version under the lock already held.
    fn add_version(&self, name: &str, bytes: &[u8]) -> Result<u64, StoreError> {
        let next = self.numbers(name)?.last().copied().unwrap_or(0) + 1;
        let path = self.version_path(name, next)?;
        self.write_atomic(&path, bytes, false, "write map bundle")?;
        Ok(next)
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
    fn publish(&self, site: &str, bytes: &[u8]) -> Result<VersionInfo, StoreError> {
        validate_name(site)?;
        MapBundle::from_json_bytes(bytes).map_err(|source| StoreError::InvalidBundle {
            name: site.to_owned(),
            source,
        })?;
        let _lock = self.lock(site)?;
        // A copy with no pointer (version 0) is kept as version 1 first.
        let flat = self.path_of(site)?;
        if self.pointer(site)?.is_none() && self.numbers(site)?.is_empty() && flat.is_file() {
            let old = read(&flat, site)?;
            let kept = self.add_version(site, &old)?;
            self.write_atomic(
                &self.versions_dir(site)?.join("current"),
                format!("{kept}\n").as_bytes(),
                true,
                "write the map site's current version",
            )?;
        }
        let n = self.add_version(site, bytes)?;
        tracing::debug!(
            site,
            version = n,
            bytes = bytes.len(),
            "published map bundle"
        );
        self.info(site, n)
    }

    fn versions(&self, site: &str) -> Result<Vec<VersionInfo>, StoreError> {
        let numbers = self.numbers(site)?;
        if numbers.is_empty() {
            return match self.current_number(site)? {
                Some(0) => Ok(vec![self.info(site, 0)?]),
                _ => Err(StoreError::NotFound {
                    name: site.to_owned(),
                    path: self.path_of(site)?,
                }),
            };
        }
        numbers.into_iter().map(|n| self.info(site, n)).collect()
    }

    fn fetch(&self, site: &str, version: u64) -> Result<Vec<u8>, StoreError> {
        if version == 0 && self.pointer(site)?.is_some() {
            return Err(StoreError::NotFound {
                name: site.to_owned(),
                path: self.version_path(site, 0)?,
            });
        }
        read(&self.version_path(site, version)?, site)
    }

    fn current(&self, site: &str) -> Result<VersionInfo, StoreError> {
        match self.current_number(site)? {
            Some(n) => self.info(site, n),
            None => Err(StoreError::NotFound {
                name: site.to_owned(),
                path: self.path_of(site)?,
            }),
        }
    }

    fn set_current(
        &self,
        site: &str,
        version: u64,
        expected: Option<u64>,
    ) -> Result<VersionInfo, StoreError> {
        validate_name(site)?;
        let _lock = self.lock(site)?;
        let actual = self.current_number(site)?;
        if actual != expected {
            return Err(StoreError::Conflict {
                name: site.to_owned(),
                expected,
                actual,
            });
        }
        if version == 0 {
            // Version 0 is the copy itself: nothing to move.
            return self.current(site);
        }
        let path = self.version_path(site, version)?;
        let bytes = read(&path, site)?;
        let info = self.info(site, version)?;
        self.write_atomic(&self.path_of(site)?, &bytes, true, "replace map bundle")?;
        self.write_atomic(
            &self.versions_dir(site)?.join("current"),
            format!("{version}\n").as_bytes(),
            true,
            "write the map site's current version",
        )?;
        tracing::debug!(site, version, "current map version moved");
        Ok(info)
    }

    fn sites(&self) -> Result<Vec<String>, StoreError> {
        let io_err = |source| StoreError::Io {
            action: "list the map store directory",
            path: self.dir.clone(),
            source,
        };
        let mut out = std::collections::BTreeSet::new();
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
            if entry.file_type().map_err(io_err)?.is_file() {
                out.insert(name.to_owned());
            }
        }
        if let Ok(entries) = fs::read_dir(self.dir.join(VERSIONS)) {
            for entry in entries.flatten() {
                if let Some(name) = entry.file_name().to_str()
                    && validate_name(name).is_ok()
                    && self.pointer(name)?.is_some()
                {
                    out.insert(name.to_owned());
                }
            }
        }
        Ok(out.into_iter().collect())
    }

    /// The current version, naming its file when it cannot be read back.
    fn load(&self, name: &str) -> Result<MapBundle, StoreError> {
        let n = self
            .current_number(name)?
            .ok_or_else(|| StoreError::NotFound {
                name: name.to_owned(),
                path: self.dir.join(format!("{name}{SUFFIX}")),
            })?;
        let path = self.version_path(name, n)?;
        let bytes = read(&path, name)?;
        decode(&path, &bytes)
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
        let mut dirs = vec![s.dir().to_path_buf()];
        while let Some(d) = dirs.pop() {
            for e in fs::read_dir(&d).unwrap().flatten() {
                let name = e.file_name().to_string_lossy().into_owned();
                assert!(
                    !name.contains(".tmp-"),
                    "left behind: {}",
                    e.path().display()
                );
                if e.file_type().unwrap().is_dir() {
                    dirs.push(e.path());
                }
            }
        }
    }

    #[test]
    fn one_file_per_bundle() {
        let tmp = tempfile::tempdir().unwrap();
        let s = DirStore::open(tmp.path()).unwrap();
        s.save("demo", &sample_bundle("2026-01-01T00:00:00Z"))
            .unwrap();
        assert_eq!(files_in(tmp.path()), [".versions", "demo.waymark.json"]);
        assert_eq!(
            s.path_of("demo").unwrap(),
            tmp.path().join("demo.waymark.json")
        );
        assert_eq!(
            files_in(&tmp.path().join(".versions").join("demo")),
            [".lock", "1.waymark.json", "current"]
        );
        // The copy is the current version's bytes.
        assert_eq!(
            fs::read(s.path_of("demo").unwrap()).unwrap(),
            s.fetch("demo", 1).unwrap()
        );
    }

    #[test]
    fn a_bundle_copied_in_by_hand_is_version_0_and_kept_by_the_first_publish() {
        let tmp = tempfile::tempdir().unwrap();
        let s = DirStore::open(tmp.path()).unwrap();
        let by_hand = sample_bundle("2025-05-05T00:00:00Z");
        fs::write(
            tmp.path().join("lab.waymark.json"),
            by_hand.to_json_bytes().unwrap(),
        )
        .unwrap();
        assert_eq!(s.sites().unwrap(), ["lab"]);
        assert_eq!(s.current("lab").unwrap().version, 0);
        assert_eq!(s.load("lab").unwrap(), by_hand);
        let newer = sample_bundle("2026-06-06T00:00:00Z");
        s.save("lab", &newer).unwrap();
        let v: Vec<(u64, String)> = s
            .versions("lab")
            .unwrap()
            .into_iter()
            .map(|v| (v.version, v.created_at))
            .collect();
        assert_eq!(
            v,
            [
                (1, "2025-05-05T00:00:00Z".to_string()),
                (2, "2026-06-06T00:00:00Z".to_string())
            ]
        );
        assert_eq!(s.load("lab").unwrap(), newer);
        // Rolling back to what was copied in.
        s.set_current("lab", 1, Some(2)).unwrap();
        assert_eq!(s.load("lab").unwrap(), by_hand);
        assert_eq!(
            MapBundle::from_json_bytes(&fs::read(s.path_of("lab").unwrap()).unwrap()).unwrap(),
            by_hand
        );
    }

    #[test]
    fn publishers_in_four_threads_each_get_a_version_and_one_pointer_move_wins() {
        let tmp = tempfile::tempdir().unwrap();
        let s = std::sync::Arc::new(DirStore::open(tmp.path()).unwrap());
        s.save("demo", &sample_bundle("2026-01-01T00:00:00Z"))
            .unwrap();
        let bytes = sample_bundle("2026-02-02T00:00:00Z")
            .to_json_bytes()
            .unwrap();
        let handles: Vec<_> = (0..4)
            .map(|_| {
                let s = std::sync::Arc::clone(&s);
                let bytes = bytes.clone();
                std::thread::Builder::new()
                    .spawn(move || {
                        let v = s.publish("demo", &bytes).unwrap();
                        (v.version, s.set_current("demo", v.version, Some(1)))
                    })
                    .unwrap()
            })
            .collect();
        let results: Vec<_> = handles.into_iter().map(|h| h.join().unwrap()).collect();
        let mut numbers: Vec<u64> = results.iter().map(|r| r.0).collect();
        numbers.sort_unstable();
        assert_eq!(numbers, [2, 3, 4, 5]);
        let won: Vec<u64> = results
            .iter()
            .filter(|r| r.1.is_ok())
            .map(|r| r.0)
            .collect();
        assert_eq!(won.len(), 1, "{results:?}");
        for r in results.iter().filter(|r| r.1.is_err()) {
            assert!(
                matches!(&r.1, Err(StoreError::Conflict { expected: Some(1), actual: Some(a), .. }) if *a == won[0]),
                "{r:?}"
            );
        }
        assert_eq!(s.current("demo").unwrap().version, won[0]);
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
        assert_eq!(files_in(tmp.path()), [".versions", "demo.waymark.json"]);
        assert_eq!(s.versions("demo").unwrap().len(), 1);
        // A failed first save leaves no bundle at all.
        let err = s.save("other", &old).unwrap_err();
        assert!(matches!(err, StoreError::Io { .. }));
        assert!(matches!(s.load("other"), Err(StoreError::NotFound { .. })));
        assert_eq!(files_in(tmp.path()), [".versions", "demo.waymark.json"]);
        assert_eq!(s.sites().unwrap(), ["demo"]);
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
        assert_eq!(files_in(tmp.path()), [".versions", "demo.waymark.json"]);
        assert!(err.to_string().ends_with("demo.waymark.json"), "{err}");
        // The version was kept; "current" did not move.
        assert_eq!(s.versions("demo").unwrap().len(), 1);
        assert!(matches!(s.load("demo"), Err(StoreError::NotFound { .. })));
    }

    #[test]
    fn truncated_or_corrupt_bundles_are_rejected_naming_the_file() {
        let tmp = tempfile::tempdir().unwrap();
        let s = DirStore::open(tmp.path()).unwrap();
        s.save("good", &sample_bundle("2026-01-01T00:00:00Z"))
            .unwrap();
        let path = s.version_path("good", 1).unwrap();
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
