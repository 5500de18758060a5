//! What every backend kind shares: the context an opener gets ([`OpenContext`]) and the
//! error for a backend this build does not contain ([`NotInBuild`]).
//!
//! Every kind has a tagged config (`backend = "…"`, one variant per backend, whose fields
//! are that backend's settings) with an `open` that returns the backend boxed behind its
//! trait:
//!
//! | kind | config | `open` takes |
//! |---|---|---|
//! | [`Localizer`](crate::localizer::Localizer) | [`LocalizerConfig`](crate::localizer::LocalizerConfig) | `&OpenContext` |
//! | [`Turret`](crate::turret::Turret) | [`TurretConfig`](crate::turret::TurretConfig) | `&OpenContext` |
//! | [`Laser`](crate::laser::Laser) | [`LaserConfig`](crate::laser::LaserConfig) | `&OpenContext` |
//! | [`Camera`](crate::camera::Camera) | [`CameraConfig`](crate::camera::CameraConfig) | `&OpenContext` |
//! | [`MapStore`](crate::store::MapStore) | [`StoreConfig`](crate::store::StoreConfig) | nothing (a store needs no world, markers or rig) |
//!
//! The devices take one [`OpenContext`]: what a backend may need beyond its own settings,
//! each part optional, each backend taking only what it needs and saying clearly when a
//! part it needs is missing. A front-end builds it once — the navigation session from the
//! map bundle (its markers, the simulated world built from its grid and markers) and the
//! rig — and opens every device with it.

use waymark_maps::markers::MarkerDb;
use waymark_maps::survey::RigGeometry;

use crate::sim::SimContext;

/// What a backend may need to open, beyond its own config.
///
/// | field | who needs it |
/// |---|---|
/// | `sim` | every `sim` backend (localizer, turret, laser, rendered camera): they read the simulated world and body; real backends ignore it |
/// | `markers` | the `aruco` localizer: the marker database of the map bundle (not the simulated world's, which a real building does not have) |
/// | `rig` | the `aruco` localizer and the rendered camera: where the turret and the camera sit on the wearer |
#[derive(Clone, Copy, Debug, Default)]
pub struct OpenContext<'a> {
    /// The simulated world and body, when the run is simulated.
    pub sim: Option<&'a SimContext>,
    /// The marker database of the map bundle.
    pub markers: Option<&'a MarkerDb>,
    /// The turret and camera geometry (default: [`RigGeometry::default`]).
    pub rig: RigGeometry,
}

impl<'a> OpenContext<'a> {
    /// A context of the simulated world alone (the default rig, the world's markers
    /// as the marker database).
    pub fn sim(sim: &'a SimContext) -> Self {
        Self {
            sim: Some(sim),
            markers: Some(&sim.world.markers),
            rig: RigGeometry::default(),
        }
    }

    /// The simulated world, or why `backend` of `kind` cannot open without it.
    pub fn require_sim(&self, kind: &str, backend: &str) -> Result<&'a SimContext, String> {
        self.sim.ok_or_else(|| {
            format!(
                "the {backend} {kind} needs the simulated world, and this run has none \
                 (choose a real backend, or run in the simulation)"
            )
        })
    }

    /// The marker database, or why `backend` of `kind` cannot open without it.
    pub fn require_markers(&self, kind: &str, backend: &str) -> Result<&'a MarkerDb, String> {
        self.markers.ok_or_else(|| {
            format!(
                "the {backend} {kind} needs the marker database of the map bundle, and none \
                 was given"
            )
        })
    }
}

/// A backend that this build does not contain: chosen in the config, but its cargo
/// feature was off when waymark was built. Retrying does not help: rebuild with the
/// feature (or `full`), or choose another backend.
///
/// One shape for every kind (`waymark-voice` has the same struct for recognizers,
/// synthesizers and speakers, with the same message).
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("the {backend} {kind} is not in this build; {}", remedy(*.feature))]
pub struct NotInBuild {
    /// The kind: `"localizer"`, `"camera"`, `"map store"` …
    pub kind: &'static str,
    /// The backend's name in the config: `"aruco"`, `"opencv"`, `"http"` …
    pub backend: &'static str,
    /// The cargo feature of the `waymark` app that builds it; `None` when no feature of
    /// this version does (the backend is named but not written yet).
    pub feature: Option<&'static str>,
}

fn remedy(feature: Option<&'static str>) -> String {
    match feature {
        Some(f) => format!("rebuild waymark with `--features {f}`"),
        None => "no feature of this version provides it; choose another backend".to_owned(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn not_in_build_names_the_feature_to_rebuild_with() {
        let e = NotInBuild {
            kind: "localizer",
            backend: "aruco",
            feature: Some("opencv"),
        };
        assert_eq!(
            e.to_string(),
            "the aruco localizer is not in this build; rebuild waymark with `--features opencv`"
        );
        let e = NotInBuild {
            kind: "map store",
            backend: "http",
            feature: None,
        };
        assert_eq!(
            e.to_string(),
            "the http map store is not in this build; no feature of this version provides \
             it; choose another backend"
        );
    }

    #[test]
    fn missing_parts_are_named() {
        let ctx = OpenContext::default();
        let e = ctx.require_sim("turret", "sim").unwrap_err();
        assert!(
            e.starts_with("the sim turret needs the simulated world"),
            "{e}"
        );
        let e = ctx.require_markers("localizer", "aruco").unwrap_err();
        assert!(e.contains("marker database of the map bundle"), "{e}");
        let sim = SimContext::demo();
        let ctx = OpenContext::sim(&sim);
        assert!(ctx.require_sim("turret", "sim").is_ok());
        assert_eq!(
            ctx.require_markers("localizer", "aruco").unwrap(),
            &sim.world.markers
        );
    }
}
