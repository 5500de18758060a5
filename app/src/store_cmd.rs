//! `waymark publish`, `waymark sites` and `waymark rollback`: the versions of the maps in
//! a map store (`[map_store]` of the configuration, or `--store DIR`).
//!
//! - `waymark publish BUNDLE --site NAME [--make-current]` adds the bundle file as the
//!   site's next version (it must be a bundle this build reads, with destinations and a
//!   path graph on which every destination can be reached — else nothing is stored); with
//!   `--make-current` "current" then moves to it — only from where it was before the
//!   publish, so a publisher who raced another is told rather than overwriting it.
//! - `waymark sites` lists each site: its current version, when that was published, how
//!   many versions it has.
//! - `waymark rollback --site NAME --version N` moves "current" to version N (older or
//!   newer), from where it is now; the versions stay.
//!
//! The map server's routes and the S3 and HTTP stores of the map server issue are not
//! built yet: these commands work on the `dir` store.

use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use waymark_backends::store::{MapStore, StoreConfig, StoreError, VersionInfo};

use crate::config::Config;

/// Which store: `--store DIR`, else `[map_store]`.
#[derive(Args, Debug, Clone, Default)]
pub struct StoreArg {
    /// The map store's directory (default: `[map_store]` of the configuration).
    #[arg(long, value_name = "DIR")]
    pub store: Option<PathBuf>,
}

impl StoreArg {
    /// Opens the store.
    pub fn open(&self, cfg: &Config) -> anyhow::Result<Box<dyn MapStore>> {
        let config = match &self.store {
            Some(path) => StoreConfig::Dir { path: path.clone() },
            None => cfg.map_store.clone(),
        };
        config.open().context("cannot open the map store")
    }
}

/// Arguments of `waymark publish`.
#[derive(Args, Debug, Clone)]
pub struct PublishArgs {
    /// The bundle file (`NAME.waymark.json`, as `waymark plan` writes it).
    pub bundle: PathBuf,
    /// The site (building) to publish it as.
    #[arg(long)]
    pub site: String,
    /// Make the new version current (from the version that was current before).
    #[arg(long)]
    pub make_current: bool,
    #[command(flatten)]
    pub store: StoreArg,
}

/// Arguments of `waymark sites`.
#[derive(Args, Debug, Clone, Default)]
pub struct SitesArgs {
    #[command(flatten)]
    pub store: StoreArg,
}

/// Arguments of `waymark rollback`.
#[derive(Args, Debug, Clone)]
pub struct RollbackArgs {
    /// The site.
    #[arg(long)]
    pub site: String,
    /// The version to make current.
    #[arg(long)]
    pub version: u64,
    #[command(flatten)]
    pub store: StoreArg,
}

/// Where "current" of `site` is, or `None` for a site with none yet.
fn current_of(store: &dyn MapStore, site: &str) -> anyhow::Result<Option<VersionInfo>> {
    match store.current(site) {
        Ok(v) => Ok(Some(v)),
        Err(StoreError::NotFound { .. }) => Ok(None),
        Err(e) => Err(e).with_context(|| format!("cannot read the current version of {site:?}")),
    }
}

/// Runs `waymark publish`; returns the new version.
pub fn publish(cfg: &Config, args: &PublishArgs) -> anyhow::Result<VersionInfo> {
    let bytes = std::fs::read(&args.bundle)
        .with_context(|| format!("cannot read the bundle {}", args.bundle.display()))?;
    let bundle = waymark_maps::bundle::MapBundle::from_json_bytes(&bytes).with_context(|| {
        format!(
            "{} is not a valid map bundle: nothing was published",
            args.bundle.display()
        )
    })?;
    let problems = waymark_pipeline::site::publish_problems(&bundle);
    if !problems.is_empty() {
        anyhow::bail!(
            "{} cannot be published for wearables, nothing was published:\n  - {}",
            args.bundle.display(),
            problems.join("\n  - ")
        );
    }
    let store = args.store.open(cfg)?;
    let before = current_of(store.as_ref(), &args.site)?;
    let v = store.publish(&args.site, &bytes).with_context(|| {
        format!(
            "cannot publish {} as site {:?}",
            args.bundle.display(),
            args.site
        )
    })?;
    let mut out = format!(
        "published {} as {:?} version {} (sha256 {}, {} bytes)\n",
        args.bundle.display(),
        args.site,
        v.version,
        v.sha256,
        v.size_bytes
    );
    if args.make_current {
        let expected = before.as_ref().map(|b| b.version);
        store
            .set_current(&args.site, v.version, expected)
            .with_context(|| {
                format!(
                    "version {} is stored but not current; `waymark rollback --site {} \
                     --version {}` makes it current",
                    v.version, args.site, v.version
                )
            })?;
        let _ = writeln!(out, "{:?}: current is now version {}", args.site, v.version);
    } else {
        let _ = writeln!(
            out,
            "{:?}: current is still {} (`waymark rollback --site {} --version {}` makes the \
             new one current)",
            args.site,
            before.map_or("none".to_string(), |b| format!("version {}", b.version)),
            args.site,
            v.version
        );
    }
    crate::outln!("{}", out.trim_end())?;
    Ok(v)
}

/// The table of `waymark sites`.
pub fn sites_table(store: &dyn MapStore) -> anyhow::Result<String> {
    let mut out = String::from("site                  current  published             versions\n");
    for site in store.sites().context("cannot list the map store")? {
        let current = store
            .current(&site)
            .with_context(|| format!("cannot read site {site:?}"))?;
        let versions = store
            .versions(&site)
            .with_context(|| format!("cannot list the versions of {site:?}"))?;
        let _ = writeln!(
            out,
            "{site:<21} {:>8}  {:<20}  {:>8}",
            current.version,
            current.published_at,
            versions.len()
        );
    }
    Ok(out)
}

/// Runs `waymark sites`.
pub fn sites(cfg: &Config, args: &SitesArgs) -> anyhow::Result<()> {
    let store = args.store.open(cfg)?;
    let table = sites_table(store.as_ref())?;
    crate::outln!("{}", table.trim_end())?;
    Ok(())
}

/// Runs `waymark rollback`; returns the version now current.
pub fn rollback(cfg: &Config, args: &RollbackArgs) -> anyhow::Result<VersionInfo> {
    let store = args.store.open(cfg)?;
    let before = current_of(store.as_ref(), &args.site)?;
    let v = store
        .set_current(&args.site, args.version, before.as_ref().map(|b| b.version))
        .with_context(|| {
            format!(
                "cannot make version {} of {:?} current",
                args.version, args.site
            )
        })?;
    crate::outln!(
        "{:?}: current is now version {} (was {})",
        args.site,
        v.version,
        before.map_or("none".to_string(), |b| format!("version {}", b.version))
    )?;
    Ok(v)
}
