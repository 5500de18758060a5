//! Which building `demo` and `guide` run on, and the simulated world made from it.
//!
//! `--bundle FILE` reads a bundle written by `waymark plan`; `--map NAME` loads one
//! through the configured map store (`[map_store]`); neither: the embedded demo
//! building. The simulated world — walls for the walker, cuboids for the sim localizer
//! and the rendered camera — is the bundle's own grid and markers, so any prepared
//! building can be walked in simulation. `--from` names where the wearer starts.

use std::path::PathBuf;

use anyhow::Context;
use clap::Args;
use waymark_backends::OpenContext;
use waymark_backends::localizer::{Blackout, Localizer, LocalizerConfig};
use waymark_backends::sim::walker::Walker;
use waymark_backends::sim::world::SimContext;
use waymark_backends::store::StoreError;
use waymark_maps::bundle::MapBundle;
use waymark_maps::pose::position;
use waymark_pipeline::drive::{self, Drive, DriveOptions, Ears, Entry, Journey, Mouth};
use waymark_pipeline::session::{NavigationSession, SessionConfig};
use waymark_pipeline::site::{self, StartAt};

use waymark_voice::prompt::Prompt;

use crate::config::Config;

/// The building and the start, shared by `waymark demo` and `waymark guide`.
#[derive(Args, Debug, Clone, Default)]
pub struct SiteArgs {
    /// A prepared bundle (`NAME.waymark.json`, as `waymark plan` writes it). Default: the
    /// embedded demo building.
    #[arg(long, value_name = "FILE", conflicts_with = "map")]
    pub bundle: Option<PathBuf>,
    /// A bundle by name from the configured map store (`[map_store]`; `waymark plan
    /// --store` puts one there).
    #[arg(long, value_name = "NAME")]
    pub map: Option<String>,
    /// Where the simulated wearer starts: a destination's name or id (standing at its
    /// approach point, facing out), or `X,Y[,HEADING]` in metres and degrees (0 = east,
    /// 90 = north; without a heading, along the nearest path). Default: the first
    /// destination; on the demo building the south end of the cross corridor, facing
    /// north.
    #[arg(
        long,
        alias = "start",
        value_name = "PLACE|X,Y[,HEADING]",
        allow_hyphen_values = true
    )]
    pub from: Option<String>,
}

/// A loaded building.
pub struct Site {
    /// The bundle.
    pub bundle: MapBundle,
    /// How messages name it (`the demo building`, a path, `willow from the map store`).
    pub label: String,
    /// True for the embedded demo building.
    pub demo: bool,
}

impl SiteArgs {
    /// Loads the bundle the arguments name.
    pub fn load(&self, cfg: &Config) -> anyhow::Result<Site> {
        if let Some(path) = &self.bundle {
            let bytes = std::fs::read(path)
                .with_context(|| format!("cannot read the map bundle {}", path.display()))?;
            let bundle = MapBundle::from_json_bytes(&bytes)
                .with_context(|| format!("cannot use the map bundle {}", path.display()))?;
            return Ok(Site {
                bundle,
                label: path.display().to_string(),
                demo: false,
            });
        }
        if let Some(name) = &self.map {
            let store = cfg
                .map_store
                .open()
                .context("cannot open the map store ([map_store] in the configuration)")?;
            let bundle = store
                .load(name)
                .with_context(|| format!("cannot load the map {name:?} from the map store"))?;
            return Ok(Site {
                bundle,
                label: format!("{name} (map store)"),
                demo: false,
            });
        }
        Ok(Site {
            bundle: site::demo_bundle(&cfg.skeleton),
            label: "the demo building".to_string(),
            demo: true,
        })
    }
}

/// How often a wearable asks the map store again while it cannot be reached.
pub const MAP_RETRY_EVERY: std::time::Duration = std::time::Duration::from_secs(5);

impl SiteArgs {
    /// Loads the bundle as the wearable does at start-up, telling the wearer through
    /// `say`. A map store that cannot be reached, or has no such map yet
    /// ([`StoreError::Io`], [`StoreError::NotFound`]: an unmounted share, a map the
    /// operator has not published) is said once ([`Prompt::MapWaiting`]) and asked
    /// again every `retry_every` until it answers or `stop` is set; a map that cannot be
    /// used (corrupt, a bad name, a store not in this build, an unreadable `--bundle`)
    /// is said ([`Prompt::MapUnusable`]) and is an error, as without a wearer.
    pub fn load_waiting(
        &self,
        cfg: &Config,
        say: &mut dyn FnMut(&Prompt),
        retry_every: std::time::Duration,
        stop: Option<&std::sync::atomic::AtomicBool>,
    ) -> anyhow::Result<Site> {
        let Some(name) = &self.map else {
            return self.load(cfg).inspect_err(|_| say(&Prompt::MapUnusable));
        };
        let mut waiting_since: Option<std::time::Instant> = None;
        loop {
            let loaded = cfg.map_store.open().and_then(|store| store.load(name));
            let e = match loaded {
                Ok(bundle) => {
                    if let Some(t) = waiting_since {
                        tracing::info!(
                            "the map {name:?} loaded after waiting {:.0} s",
                            t.elapsed().as_secs_f64()
                        );
                    }
                    return Ok(Site {
                        bundle,
                        label: format!("{name} (map store)"),
                        demo: false,
                    });
                }
                Err(e @ (StoreError::Io { .. } | StoreError::NotFound { .. })) => e,
                Err(e) => {
                    say(&Prompt::MapUnusable);
                    return Err(anyhow::Error::new(e)
                        .context(format!("cannot load the map {name:?} from the map store")));
                }
            };
            let why = format!("{:#}", anyhow::Error::new(e));
            if waiting_since.is_none() {
                tracing::warn!(
                    "cannot load the map {name:?} from the map store: {why}; asking again every {} s",
                    retry_every.as_secs()
                );
                say(&Prompt::MapWaiting);
                waiting_since = Some(std::time::Instant::now());
            }
            let until = std::time::Instant::now() + retry_every;
            while std::time::Instant::now() < until {
                if stop.is_some_and(|s| s.load(std::sync::atomic::Ordering::SeqCst)) {
                    anyhow::bail!("stopped while waiting for the map {name:?} ({why})");
                }
                std::thread::sleep(std::time::Duration::from_millis(50));
            }
        }
    }
}

/// Everything a simulated walk needs: the session, the world, the walker, the localizer.
pub struct SimWalk {
    /// The building.
    pub site: Site,
    /// The session over its bundle.
    pub session: NavigationSession,
    /// The walker, standing at the start; `None` on a real rig (a real camera sees a
    /// real person walk).
    pub walker: Option<Walker>,
    /// The localizer over the simulated world (or the rig's, from the configuration).
    pub localizer: Box<dyn Localizer>,
    /// The loop's settings.
    pub options: DriveOptions,
    /// The localizer's backends in words.
    pub localizer_label: String,
}

/// A finished walk: what happened, and on which building.
pub struct Walk {
    /// The run.
    pub journey: Journey,
    /// The building.
    pub bundle: MapBundle,
    /// How messages name the building.
    pub label: String,
    /// The distance from the wearer's true position to the last route's goal at the end.
    pub final_distance_m: Option<f64>,
    /// The localizer's backends in words (`aruco (camera sim 1920×1080, …)`).
    pub localizer: String,
}

impl Walk {
    /// The prompts said, in order.
    pub fn said(&self) -> Vec<&str> {
        self.journey.said()
    }
}

impl SimWalk {
    /// Runs the one loop with these ears and this mouth (paced to the wall clock when
    /// `realtime`; `on_entry` sees every transcript line as it happens).
    pub fn run<'a>(
        self,
        ears: &'a mut dyn Ears,
        mouth: &'a mut dyn Mouth,
        realtime: bool,
        on_entry: Option<&'a mut dyn FnMut(&Entry)>,
    ) -> anyhow::Result<Walk> {
        let mut options = self.options;
        options.realtime |= realtime;
        let journey = Drive {
            session: self.session,
            localizer: self.localizer,
            walker: self.walker,
            ears,
            mouth,
            options,
            on_entry,
        }
        .run()?;
        let final_distance_m = match (journey.destination_id.as_deref(), journey.track.last()) {
            (Some(id), Some(end)) => {
                drive::distance_to_goal(&self.site.bundle.destinations, id, position(end))
            }
            _ => None,
        };
        Ok(Walk {
            journey,
            bundle: self.site.bundle,
            label: self.site.label,
            final_distance_m,
            localizer: self.localizer_label,
        })
    }
}

/// The session settings of the configuration.
pub fn session_config(cfg: &Config) -> SessionConfig {
    SessionConfig {
        dialog: cfg.dialog.clone(),
        planner: cfg.planner,
        queue: cfg.voice.queue.clone(),
    }
}

/// Assembles a walk on the building `args` names. The localizer is `[localizer]`'s (sim
/// by default, with `blackout` added; the `aruco` localizer gets the bundle's marker
/// database). When it looks at a simulated world (the sim localizer, or a rendered
/// camera) the world is the bundle's grid and markers and a simulated walker obeys the
/// prompts; with a real camera there is no walker: the rig's wearer walks. A run with a
/// device on the wall clock (a serial turret or its emulator, a real camera) is paced to
/// real time.
pub fn sim_walk(
    cfg: &Config,
    args: &SiteArgs,
    seed: u64,
    blackout: Option<Blackout>,
    max_time_s: f64,
) -> anyhow::Result<SimWalk> {
    let site = args.load(cfg)?;
    let start: StartAt = args.from.as_deref().unwrap_or("").parse()?;
    let start = site::start_pose(&site.bundle, &start, site.demo)
        .with_context(|| format!("cannot start the walk on {}", site.label))?;
    let ctx: SimContext = site::sim_context(&site.bundle, start);
    let mut walker_cfg = cfg.walker.clone();
    walker_cfg.seed = walker_cfg.seed.wrapping_add(seed);
    let simulated = cfg.localizer.simulated_world();
    let walker = simulated.then(|| Walker::new(ctx.world.clone(), ctx.body.clone(), walker_cfg));
    let mut loc_cfg = cfg.localizer.clone();
    if let LocalizerConfig::Sim(c) = &mut loc_cfg {
        c.seed = c.seed.wrapping_add(seed);
        c.blackouts.extend(blackout);
    }
    let localizer = loc_cfg
        .open(&OpenContext {
            sim: simulated.then_some(&ctx),
            markers: Some(&site.bundle.markers),
            rig: waymark_maps::survey::RigGeometry::default(),
        })
        .with_context(|| format!("cannot start the localizer ({})", loc_cfg.describe()))?;
    let session = NavigationSession::new(&site.bundle, &session_config(cfg));
    let localizer_label = loc_cfg.describe();
    Ok(SimWalk {
        localizer_label,
        site,
        session,
        walker,
        localizer,
        options: DriveOptions {
            max_time_s,
            stale_after_s: cfg.dialog.stale_after_s,
            realtime: cfg.localizer.on_wall_clock(),
            ..DriveOptions::default()
        },
    })
}

/// Parses `--blackout START:END` (seconds) or `none`.
pub fn parse_blackout(s: &str) -> anyhow::Result<Option<Blackout>> {
    if s.eq_ignore_ascii_case("none") || s.is_empty() {
        return Ok(None);
    }
    let (a, b) = s
        .split_once(':')
        .with_context(|| format!("--blackout is START:END in seconds or `none`, got `{s}`"))?;
    let start_s: f64 = a
        .trim()
        .parse()
        .with_context(|| format!("--blackout start `{a}` is not a number"))?;
    let end_s: f64 = b
        .trim()
        .parse()
        .with_context(|| format!("--blackout end `{b}` is not a number"))?;
    if !(start_s.is_finite() && end_s.is_finite() && start_s < end_s) {
        anyhow::bail!("--blackout needs START < END, got `{s}`");
    }
    Ok(Some(Blackout { start_s, end_s }))
}

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use std::sync::atomic::AtomicBool;
    use std::time::{Duration, Instant};

    use waymark_backends::store::{DirStore, MapStore, StoreConfig};

    use super::*;

    fn store_at(path: &std::path::Path) -> (Config, SiteArgs) {
        let cfg = Config {
            map_store: StoreConfig::Dir {
                path: path.to_path_buf(),
            },
            ..Config::default()
        };
        let args = SiteArgs {
            map: Some("demo".into()),
            ..SiteArgs::default()
        };
        (cfg, args)
    }

    #[test]
    fn an_unreachable_map_store_is_said_once_and_asked_again_until_it_answers() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("maps");
        // A file where the store's directory should be: it cannot be opened.
        std::fs::write(&path, b"not a directory").unwrap();
        let (cfg, args) = store_at(&path);
        let fixer = {
            let path = path.clone();
            let bundle = site::demo_bundle(&cfg.skeleton);
            std::thread::Builder::new()
                .name("store-fixer".into())
                .spawn(move || {
                    std::thread::sleep(Duration::from_millis(450));
                    std::fs::remove_file(&path).unwrap();
                    DirStore::open(&path)
                        .unwrap()
                        .save("demo", &bundle)
                        .unwrap();
                })
                .unwrap()
        };
        let mut said = Vec::new();
        let t0 = Instant::now();
        let site = args
            .load_waiting(
                &cfg,
                &mut |p| said.push(p.clone()),
                Duration::from_millis(100),
                None,
            )
            .unwrap();
        fixer.join().unwrap();
        assert_eq!(said, vec![Prompt::MapWaiting]);
        assert!(t0.elapsed() >= Duration::from_millis(450));
        assert!(!site.demo);
        assert!(!site.bundle.destinations.is_empty());
    }

    #[test]
    fn a_broken_map_is_said_and_is_an_error_and_a_stop_ends_the_wait() {
        let dir = tempfile::tempdir().unwrap();
        let (cfg, args) = store_at(dir.path());
        std::fs::write(dir.path().join("demo.waymark.json"), b"{ truncated").unwrap();
        let mut said = Vec::new();
        let e = args
            .load_waiting(
                &cfg,
                &mut |p| said.push(p.clone()),
                Duration::from_millis(100),
                None,
            )
            .err()
            .unwrap();
        assert_eq!(said, vec![Prompt::MapUnusable]);
        assert!(format!("{e:#}").contains("corrupt"), "{e:#}");

        // No such map yet: waiting, until the program is told to stop.
        std::fs::remove_file(dir.path().join("demo.waymark.json")).unwrap();
        let stop = AtomicBool::new(false);
        let mut said = Vec::new();
        let t0 = Instant::now();
        let e = std::thread::scope(|s| {
            s.spawn(|| {
                std::thread::sleep(Duration::from_millis(300));
                stop.store(true, std::sync::atomic::Ordering::SeqCst);
            });
            args.load_waiting(
                &cfg,
                &mut |p| said.push(p.clone()),
                Duration::from_secs(60),
                Some(&stop),
            )
            .err()
            .unwrap()
        });
        assert_eq!(said, vec![Prompt::MapWaiting]);
        assert!(t0.elapsed() < Duration::from_secs(2));
        assert!(format!("{e:#}").contains("stopped while waiting"), "{e:#}");
    }
}
