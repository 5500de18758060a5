//! The conformance suite every [`MapStore`] backend must pass, and sample bundles for it
//! (public with the `testing` feature, so that a store in another crate — the HTTP
//! client of the map server — runs the same checks).

#![cfg(any(test, feature = "testing"))]

use super::{MAX_NAME_LEN, MapStore, StoreError, sha256_hex};
use waymark_maps::bundle::{MapBundle, Provenance};
use waymark_maps::graph::PathGraph;

/// A small valid bundle: the demo building without a path graph, stamped `created_at`.
pub fn sample_bundle(created_at: &str) -> MapBundle {
    let b = crate::sim::demo_building();
    MapBundle::new(
        Provenance {
            created_at: created_at.to_owned(),
            tool_version: "waymark-backends tests".to_owned(),
            source: "demo building".to_owned(),
            notes: Vec::new(),
        },
        b.grid,
        PathGraph::default(),
        b.destinations,
        b.markers,
    )
}

/// Checks the contract of [`MapStore`] on a store that starts empty: listing sorted by
/// name with the bundle's version, date and size; loading what was saved; saving again
/// replaces; `NotFound` for an absent name; every invalid name refused on save and load.
///
/// Panics (it is a test) with a message naming what broke the contract.
pub fn store_conformance(s: &dyn MapStore) {
    assert_eq!(ok(s.list(), "list"), Vec::new(), "the store is not empty");
    assert!(matches!(
        s.load("demo"),
        Err(StoreError::NotFound { name, .. }) if name == "demo"
    ));
    let a = sample_bundle("2026-01-01T00:00:00Z");
    let b = sample_bundle("2026-02-02T00:00:00Z");
    ok(s.save("zeta-floor_2", &a), "save");
    ok(s.save("demo", &a), "save");
    ok(s.save("Alpha.v1", &a), "save");
    assert_eq!(ok(s.load("demo"), "load"), a);
    // Saving again replaces.
    ok(s.save("demo", &b), "save");
    assert_eq!(
        ok(s.load("demo"), "load"),
        b,
        "saving again did not replace"
    );
    let list = ok(s.list(), "list");
    let names: Vec<&str> = list.iter().map(|i| i.name.as_str()).collect();
    assert_eq!(names, ["Alpha.v1", "demo", "zeta-floor_2"]);
    let demo = &list[1];
    assert_eq!(demo.format_version, waymark_maps::bundle::FORMAT_VERSION);
    assert_eq!(demo.created_at, "2026-02-02T00:00:00Z");
    let encoded = b
        .to_json_bytes()
        .unwrap_or_else(|e| panic!("the sample bundle does not encode: {e}"));
    assert_eq!(demo.size_bytes, encoded.len() as u64);
    for bad in [
        "",
        "../demo",
        "a/b",
        "a\\b",
        "..",
        ".hidden",
        "x..y",
        "caf\u{e9}",
        "a b",
    ] {
        assert!(
            matches!(s.save(bad, &a), Err(StoreError::InvalidName { .. })),
            "saved {bad:?}"
        );
        assert!(matches!(s.load(bad), Err(StoreError::InvalidName { .. })));
    }
    assert!(matches!(
        s.save(&"n".repeat(MAX_NAME_LEN + 1), &a),
        Err(StoreError::InvalidName { .. })
    ));
    ok(
        s.save(&"n".repeat(MAX_NAME_LEN), &a),
        "save a name of the longest length",
    );
    assert_eq!(ok(s.list(), "list").len(), 4);
    versions_conformance(s);
}

/// The versioned half of the contract: publishing adds numbered, immutable versions
/// without moving "current"; "current" moves only from where the caller saw it; a
/// rollback is a move to an older version; what is fetched hashes to what is listed.
pub fn versions_conformance(s: &dyn MapStore) {
    let site = "versioned";
    assert!(matches!(s.current(site), Err(StoreError::NotFound { .. })));
    let a = ok(
        sample_bundle("2026-03-01T00:00:00Z")
            .to_json_bytes()
            .map_err(|source| StoreError::Encode {
                name: site.into(),
                source,
            }),
        "encode",
    );
    let b = ok(
        sample_bundle("2026-03-02T00:00:00Z")
            .to_json_bytes()
            .map_err(|source| StoreError::Encode {
                name: site.into(),
                source,
            }),
        "encode",
    );
    let v1 = ok(s.publish(site, &a), "publish");
    assert_eq!(v1.version, 1);
    assert_eq!(v1.sha256, sha256_hex(&a));
    assert_eq!(v1.size_bytes, a.len() as u64);
    assert_eq!(v1.created_at, "2026-03-01T00:00:00Z");
    // Published, not yet current: not a site to load.
    assert!(matches!(s.current(site), Err(StoreError::NotFound { .. })));
    assert!(!ok(s.sites(), "sites").iter().any(|n| n == site));
    // Only from "no current yet".
    assert!(matches!(
        s.set_current(site, 1, Some(7)),
        Err(StoreError::Conflict {
            expected: Some(7),
            actual: None,
            ..
        })
    ));
    assert_eq!(ok(s.set_current(site, 1, None), "set current").version, 1);
    let v2 = ok(s.publish(site, &b), "publish");
    assert_eq!(v2.version, 2);
    assert_eq!(
        ok(s.current(site), "current").version,
        1,
        "publish moved current"
    );
    // A stale expectation changes nothing.
    assert!(matches!(
        s.set_current(site, 2, None),
        Err(StoreError::Conflict {
            expected: None,
            actual: Some(1),
            ..
        })
    ));
    assert_eq!(ok(s.current(site), "current").version, 1);
    ok(s.set_current(site, 2, Some(1)), "set current");
    assert_eq!(
        ok(s.load(site), "load").provenance.created_at,
        "2026-03-02T00:00:00Z"
    );
    // Rollback, and the versions stay, unchanged.
    ok(s.set_current(site, 1, Some(2)), "roll back");
    assert_eq!(
        ok(s.load(site), "load").provenance.created_at,
        "2026-03-01T00:00:00Z"
    );
    let versions = ok(s.versions(site), "versions");
    let numbers: Vec<u64> = versions.iter().map(|v| v.version).collect();
    assert_eq!(numbers, [1, 2]);
    for v in &versions {
        let bytes = ok(s.fetch(site, v.version), "fetch");
        assert_eq!(
            sha256_hex(&bytes),
            v.sha256,
            "version {} changed",
            v.version
        );
    }
    assert_eq!(ok(s.fetch(site, 2), "fetch"), b);
    // No such version; not a bundle; bad names.
    assert!(matches!(
        s.set_current(site, 9, Some(1)),
        Err(StoreError::NotFound { .. })
    ));
    assert!(matches!(s.fetch(site, 9), Err(StoreError::NotFound { .. })));
    assert!(matches!(
        s.publish(site, b"{ not a bundle"),
        Err(StoreError::InvalidBundle { .. })
    ));
    assert_eq!(ok(s.versions(site), "versions").len(), 2);
    for bad in ["../versioned", "a/b", ""] {
        assert!(matches!(
            s.publish(bad, &a),
            Err(StoreError::InvalidName { .. })
        ));
        assert!(matches!(
            s.versions(bad),
            Err(StoreError::InvalidName { .. })
        ));
        assert!(matches!(
            s.fetch(bad, 1),
            Err(StoreError::InvalidName { .. })
        ));
        assert!(matches!(
            s.set_current(bad, 1, None),
            Err(StoreError::InvalidName { .. })
        ));
    }
}

/// The value of a call the suite needs to succeed, or a panic naming the call.
fn ok<T>(r: Result<T, StoreError>, what: &str) -> T {
    r.unwrap_or_else(|e| panic!("{what} failed: {e}"))
}
