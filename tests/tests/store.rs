//! The versions of a site in the `dir` map store, through the commands an operator runs:
//! `waymark publish`, `waymark sites`, `waymark rollback`, and what a wearable's
//! `--map SITE` then loads.

use waymark::config::Config;
use waymark::site::SiteArgs;
use waymark::store_cmd::{PublishArgs, RollbackArgs, StoreArg, publish, rollback, sites_table};
use waymark_backends::store::StoreError;
use waymark_maps::bundle::MapBundle;

type R<T = ()> = Result<T, Box<dyn std::error::Error>>;

/// The demo building's bundle, with `created_at` as its mark.
fn bundle_file(dir: &std::path::Path, created_at: &str) -> R<std::path::PathBuf> {
    let mut b = waymark_pipeline::site::demo_bundle(&Config::default().skeleton);
    b.provenance.created_at = created_at.to_owned();
    let path = dir.join(format!("{created_at}.waymark.json"));
    std::fs::write(&path, b.to_json_bytes()?)?;
    Ok(path)
}

/// What `--map demo` loads from the store in `store`: its `created_at`.
fn loaded(store: &std::path::Path) -> R<String> {
    let cfg = Config {
        map_store: waymark_backends::store::StoreConfig::Dir {
            path: store.to_path_buf(),
        },
        ..Config::default()
    };
    let args = SiteArgs {
        map: Some("demo".into()),
        ..SiteArgs::default()
    };
    Ok(args.load(&cfg)?.bundle.provenance.created_at)
}

#[test]
fn publish_sites_and_rollback_version_a_site_and_the_wearable_loads_current() -> R {
    let tmp = tempfile::tempdir()?;
    let store = tmp.path().join("maps");
    let cfg = Config::default();
    let at = StoreArg {
        store: Some(store.clone()),
    };
    let first = bundle_file(tmp.path(), "2026-01-01T00:00:00Z")?;
    let second = bundle_file(tmp.path(), "2026-02-01T00:00:00Z")?;
    let publish_args = |bundle: &std::path::Path, make_current| PublishArgs {
        bundle: bundle.to_path_buf(),
        site: "demo".into(),
        make_current,
        store: at.clone(),
    };
    assert_eq!(publish(&cfg, &publish_args(&first, true))?.version, 1);
    assert_eq!(loaded(&store)?, "2026-01-01T00:00:00Z");
    // Published without --make-current: stored, not loaded.
    assert_eq!(publish(&cfg, &publish_args(&second, false))?.version, 2);
    assert_eq!(loaded(&store)?, "2026-01-01T00:00:00Z");
    let roll = |version| RollbackArgs {
        site: "demo".into(),
        version,
        store: at.clone(),
    };
    assert_eq!(rollback(&cfg, &roll(2))?.version, 2);
    assert_eq!(loaded(&store)?, "2026-02-01T00:00:00Z");
    // Rolling back to version 1; both versions stay.
    rollback(&cfg, &roll(1))?;
    assert_eq!(loaded(&store)?, "2026-01-01T00:00:00Z");
    let s = at.open(&cfg)?;
    let table = sites_table(s.as_ref())?;
    let row = table.lines().nth(1).ok_or("no row")?;
    let cols: Vec<&str> = row.split_whitespace().collect();
    assert_eq!((cols[0], cols[1], cols[3]), ("demo", "1", "2"), "{table}");
    // The file a rig's map folder holds is the current version's bytes.
    let copy = MapBundle::from_json_bytes(&std::fs::read(store.join("demo.waymark.json"))?)?;
    assert_eq!(copy.provenance.created_at, "2026-01-01T00:00:00Z");

    // Bad input: no such version, no such file, not a bundle — each said, nothing changed.
    let e = rollback(&cfg, &roll(9))
        .err()
        .ok_or("rolled back to version 9")?;
    assert!(format!("{e:#}").contains("version 9"), "{e:#}");
    let mut missing = publish_args(&tmp.path().join("nope.waymark.json"), true);
    let e = publish(&cfg, &missing)
        .err()
        .ok_or("published a missing file")?;
    assert!(format!("{e:#}").contains("nope.waymark.json"), "{e:#}");
    let junk = tmp.path().join("junk.waymark.json");
    std::fs::write(&junk, b"{ not a bundle")?;
    missing.bundle = junk;
    let e = publish(&cfg, &missing).err().ok_or("published junk")?;
    assert!(format!("{e:#}").contains("not a valid map bundle"), "{e:#}");
    // A bundle a wearable could not be guided on: no path graph; or a destination that
    // cannot be reached.
    let mut b = waymark_pipeline::site::demo_bundle(&Config::default().skeleton);
    b.graph.edges.clear();
    let cut = tmp.path().join("cut.waymark.json");
    std::fs::write(&cut, b.to_json_bytes()?)?;
    missing.bundle = cut.clone();
    let e = publish(&cfg, &missing)
        .err()
        .ok_or("published a cut graph")?;
    assert!(format!("{e:#}").contains("cannot be reached from"), "{e:#}");
    b.graph = Default::default();
    std::fs::write(&cut, b.to_json_bytes()?)?;
    let e = publish(&cfg, &missing)
        .err()
        .ok_or("published without a graph")?;
    assert!(format!("{e:#}").contains("no path graph"), "{e:#}");
    let bad_site = PublishArgs {
        site: "../etc".into(),
        ..publish_args(&first, true)
    };
    let e = publish(&cfg, &bad_site)
        .err()
        .ok_or("published as ../etc")?;
    assert!(format!("{e:#}").contains("invalid map name"), "{e:#}");
    assert_eq!(s.versions("demo")?.len(), 2);
    assert_eq!(loaded(&store)?, "2026-01-01T00:00:00Z");
    Ok(())
}

#[test]
fn a_publisher_who_raced_another_is_told_and_overwrites_nothing() -> R {
    let tmp = tempfile::tempdir()?;
    let cfg = Config::default();
    let at = StoreArg {
        store: Some(tmp.path().join("maps")),
    };
    let s = at.open(&cfg)?;
    let first = bundle_file(tmp.path(), "2026-01-01T00:00:00Z")?;
    let bytes = std::fs::read(&first)?;
    // Both saw version 1 current; both publish; the second move is refused.
    s.save("demo", &MapBundle::from_json_bytes(&bytes)?)?;
    let a = s.publish("demo", &bytes)?;
    let b = s.publish("demo", &bytes)?;
    assert_ne!(a.version, b.version);
    s.set_current("demo", a.version, Some(1))?;
    let e = s
        .set_current("demo", b.version, Some(1))
        .err()
        .ok_or("moved twice")?;
    assert!(matches!(e, StoreError::Conflict { .. }), "{e:?}");
    assert!(e.to_string().contains("someone else published"), "{e}");
    assert_eq!(s.current("demo")?.version, a.version);
    Ok(())
}
