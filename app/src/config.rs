//! The one configuration file: typed TOML with defaults for every field.
//!
//! Found at `--config PATH` or `$WAYMARK_CONFIG`; without one, every default applies
//! (the simulated building, metres, novice verbosity). Degrees appear only here and in
//! prompts; they are converted to radians once, when the file is read.
//!
//! A short example (every key of every section, with its default and meaning, is in
//! `waymark config --print-default`, which is `default-config.toml` beside this file):
//!
//! ```toml
//! [dialog]
//! units = "metres"          # "metres", "feet", or { steps = { step_length_m = 0.7 } }
//! verbosity = "novice"      # or "expert"
//! stale_after_s = 0.5       # never more than 1 s: guidance on an older pose is refused
//! turns = "degrees"         # corner turns: "Turn left, about 90 degrees."; or "clock"
//!
//! [guidance]
//! heading_tolerance_deg = 25
//! turn_done_deg = 10
//! arrival_radius_m = 0.6
//! off_route_m = 1.0
//! lookahead_m = 1.5
//! bear_cross_track_m = 0.75 # calm guidance: bear only when the drift would leave the corridor
//!
//! [walker]                  # the simulated wearer of `waymark demo`
//! walk_speed_m_s = 1.0
//! turn_rate_deg_s = 45
//!
//! [voice.recognizer]        # `waymark guide`
//! backend = "auto"          # best built in: vosk (with a model), else pocketsphinx
//!
//! [voice.speaker]
//! backend = "auto"          # espeak (scripted and cpal), else tts, else text
//! voice = "en-us"
//! rate_wpm = 160
//!
//! [voice.vad]
//! hangover_s = 0.25         # the quiet that ends an utterance
//!
//! [voice.audio]             # --voice mic
//! input = "default"
//! output = "default"
//!
//! [placement]               # `waymark plan` and `waymark sweep`
//! range_m = 4.25            # tracking range (a 20 cm marker); --range overrides
//! candidate_clearance_m = 0.3
//! target_clearance_m = 0.25
//! ilp_time_limit_s = 10
//!
//! [map_store]               # `--map NAME`, `plan --store`
//! backend = "dir"
//! path = "/var/lib/waymark/maps"
//! ```

use std::io::Write as _;
use std::path::Path;

use anyhow::Context;
use serde::{Deserialize, Serialize};
use waymark_backends::localizer::LocalizerConfig;
use waymark_backends::sim::walker::WalkerConfig;
use waymark_backends::store::StoreConfig;
use waymark_maps::guidance::GuidanceConfig;
use waymark_maps::placement::PlacementConfig;
use waymark_maps::planner::PlannerConfig;
use waymark_maps::skeleton::SkeletonConfig;
use waymark_voice::dialog::DialogConfig;

/// Guidance tolerances as a person writes them (degrees).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GuidanceSection {
    /// While walking, a heading error above this asks for a new turn.
    pub heading_tolerance_deg: f64,
    /// While turning, the turn is done below this error.
    pub turn_done_deg: f64,
    /// A waypoint counts as reached within this distance.
    pub waypoint_radius_m: f64,
    /// The goal counts as reached within this distance.
    pub arrival_radius_m: f64,
    /// Farther than this from the route counts as off route.
    pub off_route_m: f64,
    /// While walking, aim at the route this far ahead (pure pursuit).
    pub lookahead_m: f64,
    /// Say "Stop." this long early, times the measured turning rate.
    pub stop_anticipation_s: f64,
    /// A change of direction above this is a real turn (announced, said at the corner).
    pub real_turn_deg: f64,
    /// While walking, the cross-track error is predicted this far ahead.
    pub bear_horizon_m: f64,
    /// A predicted cross-track error above this asks for a bear.
    pub bear_cross_track_m: f64,
    /// Bears come at most once per this many seconds.
    pub bear_min_interval_s: f64,
    /// A bear brings the wearer back onto the route over about this distance.
    pub bear_return_m: f64,
    /// Calm guidance while walking: bears, corner turns taken walking, turns announced.
    pub calm: bool,
}

impl Default for GuidanceSection {
    fn default() -> Self {
        let g = GuidanceConfig::default();
        Self {
            heading_tolerance_deg: g.heading_tolerance_rad.to_degrees(),
            turn_done_deg: g.turn_done_rad.to_degrees(),
            waypoint_radius_m: g.waypoint_radius_m,
            arrival_radius_m: g.arrival_radius_m,
            off_route_m: g.off_route_m,
            lookahead_m: g.lookahead_m,
            stop_anticipation_s: g.stop_anticipation_s,
            real_turn_deg: g.real_turn_rad.to_degrees(),
            bear_horizon_m: g.bear_horizon_m,
            bear_cross_track_m: g.bear_cross_track_m,
            bear_min_interval_s: g.bear_min_interval_s,
            bear_return_m: g.bear_return_m,
            calm: g.calm,
        }
    }
}

impl GuidanceSection {
    /// Converted to the internal units, once.
    pub fn to_config(&self) -> GuidanceConfig {
        GuidanceConfig {
            heading_tolerance_rad: self.heading_tolerance_deg.to_radians(),
            turn_done_rad: self.turn_done_deg.to_radians(),
            waypoint_radius_m: self.waypoint_radius_m,
            arrival_radius_m: self.arrival_radius_m,
            off_route_m: self.off_route_m,
            lookahead_m: self.lookahead_m,
            stop_anticipation_s: self.stop_anticipation_s,
            real_turn_rad: self.real_turn_deg.to_radians(),
            bear_horizon_m: self.bear_horizon_m,
            bear_cross_track_m: self.bear_cross_track_m,
            bear_min_interval_s: self.bear_min_interval_s,
            bear_return_m: self.bear_return_m,
            calm: self.calm,
        }
    }
}

/// Speech in and out (`waymark guide`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct VoiceSection {
    /// The recognizer: `backend = "auto" | "pocketsphinx" | "vosk" | "text"`, models.
    pub recognizer: waymark_voice::asr::RecognizerConfig,
    /// Speech output: `backend = "auto" | "espeak" | "tts" | "text"`, voice, rate.
    pub speaker: waymark_voice::speech::SpeakerConfig,
    /// Endpointing of the live stream.
    pub vad: waymark_voice::vad::VadConfig,
    /// The prompt queue: waits and rate limits.
    pub queue: waymark_voice::speech::queue::QueueConfig,
    /// Audio devices of `--voice mic`.
    pub audio: AudioSection,
}

/// Audio devices (`--voice mic`, feature `cpal`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AudioSection {
    /// The microphone: a cpal device id or name (`alsa:default`, `voicetest`); none = the
    /// system default.
    pub input: Option<String>,
    /// The loudspeaker or headphones; none = the system default.
    pub output: Option<String>,
    /// Pace capture and playback by the wall clock: only for devices without a clock of
    /// their own (the ALSA `null` and `file` devices of the tests, `packaging/alsa/`).
    pub paced: bool,
}

/// The whole configuration.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    /// The dialog: units, verbosity, time limits.
    pub dialog: DialogConfig,
    /// Guidance tolerances.
    pub guidance: GuidanceSection,
    /// Skeleton and path graph.
    pub skeleton: SkeletonConfig,
    /// The planner.
    pub planner: PlannerConfig,
    /// The simulated walker of the demo.
    pub walker: WalkerConfig,
    /// The localizer (`backend = "sim"` in the demo).
    pub localizer: LocalizerConfig,
    /// Marker placement (`waymark plan`, `waymark sweep`); `--range` / `--marker-size`
    /// override `range_m`.
    pub placement: PlacementConfig,
    /// Speech in and out.
    pub voice: VoiceSection,
    /// Where bundles are found by name (`--map NAME`) and saved (`plan --store`).
    #[serde(default = "default_map_store")]
    pub map_store: StoreConfig,
    /// The mapping robot's drive base (`waymark follow`; `backend = "sim"` by default).
    pub base: waymark_backends::base::BaseConfig,
    /// The path follower of `waymark follow` (pure pursuit).
    pub follow: waymark_maps::pursuit::PursuitConfig,
}

/// The default map store: the `dir` store in `$XDG_DATA_HOME/waymark/maps` (else
/// `~/.local/share/waymark/maps`, else `./waymark-maps`).
pub fn default_map_store() -> StoreConfig {
    let base = std::env::var_os("XDG_DATA_HOME")
        .filter(|v| !v.is_empty())
        .map(std::path::PathBuf::from)
        .or_else(|| {
            std::env::var_os("HOME")
                .filter(|v| !v.is_empty())
                .map(|h| std::path::PathBuf::from(h).join(".local/share"))
        });
    StoreConfig::Dir {
        path: match base {
            Some(b) => b.join("waymark/maps"),
            None => std::path::PathBuf::from("waymark-maps"),
        },
    }
}

impl Default for Config {
    fn default() -> Self {
        Self {
            dialog: DialogConfig::default(),
            guidance: GuidanceSection::default(),
            skeleton: SkeletonConfig::default(),
            planner: PlannerConfig::default(),
            walker: WalkerConfig::default(),
            localizer: LocalizerConfig::default(),
            placement: PlacementConfig::default(),
            voice: VoiceSection::default(),
            map_store: default_map_store(),
            base: waymark_backends::base::BaseConfig::default(),
            follow: waymark_maps::pursuit::PursuitConfig::default(),
        }
    }
}

impl Config {
    /// Reads the file, or the defaults when there is none.
    pub fn load(path: Option<&Path>) -> anyhow::Result<Config> {
        let Some(path) = path else {
            return Ok(Config::default().finish());
        };
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read the configuration {}", path.display()))?;
        Self::parse(&text).with_context(|| format!("invalid configuration {}", path.display()))
    }

    /// Parses TOML text, and refuses settings that would endanger the wearer
    /// ([`DialogConfig::check_safety`]).
    pub fn parse(text: &str) -> anyhow::Result<Config> {
        let cfg: Config = toml::from_str(text)?;
        let cfg = cfg.finish();
        cfg.dialog.check_safety()?;
        cfg.check_localizer_safety()?;
        Ok(cfg)
    }

    /// The marker tracker's limits that protect the wearer: a pose is never published
    /// from a detection older than `max_age_s`, and the tracker searches once it has had
    /// none for `lost_after_s` (plus, after a hand-over, `slew_budget_s` for the turret to
    /// get there); none may exceed 1 s.
    fn check_localizer_safety(&self) -> Result<(), waymark_voice::dialog::UnsafeSetting> {
        let LocalizerConfig::Aruco(a) = &self.localizer else {
            return Ok(());
        };
        let checks = [
            (
                "[localizer.tracker] max_age_s",
                a.tracker.max_age_s,
                "a pose older than 1 s is not where a walking person is",
            ),
            (
                "[localizer.tracker] lost_after_s",
                a.tracker.lost_after_s,
                "a tracker that goes on coasting for more than 1 s without a marker guides on guesses",
            ),
            (
                "[localizer.tracker] slew_budget_s",
                a.tracker.slew_budget_s,
                "a wearer told to stop waits this long for the turret before the search begins",
            ),
        ];
        for (key, value, why) in checks {
            if !(value > 0.0 && value <= 1.0) {
                return Err(waymark_voice::dialog::UnsafeSetting {
                    key,
                    value,
                    allowed: "above 0 and at most 1 s",
                    why,
                });
            }
        }
        Ok(())
    }

    /// Applies the sections that feed into others (guidance into the dialog).
    fn finish(mut self) -> Self {
        self.dialog.guidance = self.guidance.to_config();
        self
    }
}

/// The annotated default configuration: every section and key, its default and its
/// meaning. `{map_store_path}` stands for the default map store's directory.
const DEFAULT_TEMPLATE: &str = include_str!("default-config.toml");

/// The complete default configuration file, annotated (`DEFAULT_TEMPLATE` with this
/// machine's default map store directory).
pub fn default_file() -> String {
    let path = match default_map_store() {
        StoreConfig::Dir { path } => path.display().to_string(),
        StoreConfig::Http { url } => url,
    };
    DEFAULT_TEMPLATE.replace("{map_store_path}", &toml_string_body(&path))
}

/// `s` escaped for the inside of a TOML basic string.
fn toml_string_body(s: &str) -> String {
    s.replace('\\', "\\\\").replace('"', "\\\"")
}

/// Arguments of `waymark config`.
#[derive(clap::Args, Debug, Clone, Default)]
pub struct ConfigArgs {
    /// Print a complete configuration file with every key, its default and its meaning.
    #[arg(long)]
    pub print_default: bool,
}

/// Runs `waymark config`: prints the annotated defaults, or the settings in effect (the
/// file, when one was given, has been read and checked by then).
pub fn run(cfg: &Config, args: &ConfigArgs) -> anyhow::Result<()> {
    if args.print_default {
        write!(std::io::stdout().lock(), "{}", default_file())?;
        return Ok(());
    }
    let text = toml::to_string(cfg).context("cannot print the configuration")?;
    crate::outln!("# the settings in effect (the file is valid)\n{text}")?;
    Ok(())
}

/// The current time as RFC 3339 UTC (`2026-12-12T09:43:00Z`), without a date crate.
pub fn now_rfc3339() -> String {
    waymark_backends::store::rfc3339(std::time::SystemTime::now())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The rig's configuration (installed as /etc/waymark/waymark.toml) and the
    /// hardware-in-the-loop simulation's parse, pick the rig's backends, and the rig-sim
    /// is paced to real time on a simulated world.
    #[test]
    fn the_packaged_configurations_parse_and_pick_the_rigs_backends() {
        let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
        let read = |path: &str| {
            let text = std::fs::read_to_string(root.join(path)).unwrap();
            Config::parse(&text).unwrap_or_else(|e| panic!("{path}: {e:#}"))
        };
        let rig = read("packaging/etc/waymark.toml");
        assert_eq!(rig.localizer.backend(), "aruco");
        assert!(!rig.localizer.simulated_world());
        assert!(rig.localizer.on_wall_clock());
        assert_eq!(rig.voice.audio.input.as_deref(), Some("waymark_mic"));
        let sim = read("packaging/rig-sim.toml");
        assert!(sim.localizer.simulated_world());
        assert!(sim.localizer.on_wall_clock());
        assert_eq!(
            sim.localizer.describe(),
            "aruco (camera sim 1920×1080, turret serial, emulated firmware on a \
             pseudo-terminal, 15 Hz)"
        );
    }

    #[test]
    fn empty_file_gives_defaults_and_degrees_convert() {
        let cfg = Config::parse("").unwrap();
        assert!((cfg.dialog.guidance.heading_tolerance_rad - 25f64.to_radians()).abs() < 1e-12);
        let cfg = Config::parse("[guidance]\nheading_tolerance_deg = 30\n").unwrap();
        assert!((cfg.dialog.guidance.heading_tolerance_rad - 30f64.to_radians()).abs() < 1e-12);
    }

    #[test]
    fn unknown_keys_are_errors_a_person_can_act_on() {
        let err = Config::parse("[guidance]\nheading_tolerence_deg = 30\n").unwrap_err();
        assert!(
            format!("{err:#}").contains("heading_tolerence_deg"),
            "{err:#}"
        );
    }

    /// Every section the TOML reaches refuses a key it does not know, naming the key and
    /// the valid ones — at the top, in nested sections and inside every backend variant
    /// (internally tagged enums). Each row fails without `deny_unknown_fields` on the
    /// struct it names.
    #[test]
    fn every_section_refuses_unknown_keys_by_name() {
        let rows: &[(&str, &str, &str)] = &[
            ("top level", "[dialgo]\nunits = \"feet\"\n", "dialgo"),
            (
                "DialogConfig",
                "[dialog]\nstale_after = 0.2\n",
                "stale_after",
            ),
            (
                "DialogConfig.guidance (radians)",
                "[dialog.guidance]\nlookahead_m = 2\n",
                "guidance",
            ),
            (
                "GuidanceSection",
                "[guidance]\nlookahead = 2\n",
                "lookahead",
            ),
            ("SkeletonConfig", "[skeleton]\nmin_spur = 1\n", "min_spur"),
            (
                "PlannerConfig",
                "[planner]\nsnap_radius = 3\n",
                "snap_radius",
            ),
            (
                "WalkerConfig",
                "[walker]\nturn_rate_rad_s = 0.8\n",
                "turn_rate_rad_s",
            ),
            ("PlacementConfig", "[placement]\nrange = 4\n", "range"),
            (
                "SimLocalizerConfig",
                "[localizer]\nbackend = \"sim\"\nlatency = 0.1\n",
                "latency",
            ),
            (
                "Blackout",
                "[localizer]\nbackend = \"sim\"\nblackouts = [{ start_s = 1, end_s = 2, why = \"x\" }]\n",
                "why",
            ),
            (
                "ArucoConfig",
                "[localizer]\nbackend = \"aruco\"\nintrinsics = \"c.yml\"\n",
                "intrinsics",
            ),
            (
                "OpenCvCameraConfig",
                "[localizer]\nbackend = \"aruco\"\n[localizer.camera]\nbackend = \"opencv\"\ndevice = 0\n",
                "device",
            ),
            (
                "SimCameraConfig",
                "[localizer]\nbackend = \"aruco\"\n[localizer.camera]\nbackend = \"sim\"\nfocal = 900\n",
                "focal",
            ),
            (
                "SerialTurretConfig",
                "[localizer]\nbackend = \"aruco\"\n[localizer.turret]\nbackend = \"serial\"\nbaudrate = 9600\n",
                "baudrate",
            ),
            (
                "SimTurretConfig",
                "[localizer]\nbackend = \"aruco\"\n[localizer.turret]\nbackend = \"sim\"\nkp = 0.5\n",
                "kp",
            ),
            (
                "Dynamics",
                "[localizer]\nbackend = \"aruco\"\n[localizer.turret]\nbackend = \"sim\"\n[localizer.turret.dynamics]\ngain = 0.5\n",
                "gain",
            ),
            (
                "TrackerConfig",
                "[localizer]\nbackend = \"aruco\"\n[localizer.tracker]\nhandover_m = 0.3\n",
                "handover_m",
            ),
            (
                "FilterConfig",
                "[localizer]\nbackend = \"aruco\"\n[localizer.tracker.filter]\ngate = 9\n",
                "gate",
            ),
            (
                "NoiseModel",
                "[localizer]\nbackend = \"aruco\"\n[localizer.tracker.filter.noise]\nsigma = 1\n",
                "sigma",
            ),
            (
                "SweepConfig",
                "[localizer]\nbackend = \"aruco\"\n[localizer.tracker.sweep]\nfov_deg = 60\n",
                "fov_deg",
            ),
            (
                "HealthConfig",
                "[localizer]\nbackend = \"aruco\"\n[localizer.tracker.health]\nresidual = 0.3\n",
                "residual",
            ),
            ("VoiceSection", "[voice]\nvolume = 3\n", "volume"),
            (
                "PocketSphinxConfig",
                "[voice.recognizer]\nbackend = \"pocketsphinx\"\nvosk_model_dir = \"/m\"\n",
                "vosk_model_dir",
            ),
            (
                "VoskConfig",
                "[voice.recognizer]\nbackend = \"vosk\"\nmodel_dir = \"/m\"\nmodel = \"/m\"\n",
                "model",
            ),
            (
                "TextRecognizerConfig",
                "[voice.recognizer]\nbackend = \"text\"\nmin_confidence = 0.5\n",
                "min_confidence",
            ),
            (
                "AutoRecognizerConfig",
                "[voice.recognizer]\nbackend = \"auto\"\nhmm_dir = \"/h\"\n",
                "hmm_dir",
            ),
            (
                "VoiceSettings",
                "[voice.speaker]\nbackend = \"espeak\"\nrate = 200\n",
                "rate",
            ),
            (
                "TextSpeakerConfig",
                "[voice.speaker]\nbackend = \"text\"\nvoice = \"en-us\"\n",
                "voice",
            ),
            ("VadConfig", "[voice.vad]\nhangover = 0.3\n", "hangover"),
            ("QueueConfig", "[voice.queue]\nmin_gap = 0.3\n", "min_gap"),
            (
                "AudioSection",
                "[voice.audio]\nmicrophone = \"x\"\n",
                "microphone",
            ),
        ];
        let mut accepted = Vec::new();
        for (section, text, key) in rows {
            let err = match Config::parse(text) {
                Ok(_) => {
                    accepted.push(format!("{section}: `{key}` was accepted"));
                    continue;
                }
                Err(e) => format!("{e:#}"),
            };
            assert!(
                err.contains(&format!("unknown field `{key}`, expected"))
                    || err.contains(&format!("unknown field `{key}`, there are no fields")),
                "{section}: the key or the valid ones are not named: {err}"
            );
        }
        assert!(accepted.is_empty(), "{accepted:#?}");
    }

    #[test]
    fn safety_limits_are_refused_with_the_reason() {
        let err = Config::parse("[dialog]\nstale_after_s = 2.0\n").unwrap_err();
        let msg = format!("{err:#}");
        assert!(
            msg.contains("stale_after_s = 2 is refused") && msg.contains("at most 1 s"),
            "{msg}"
        );
        // Degrees in the file, checked in degrees.
        let err = Config::parse("[guidance]\nheading_tolerance_deg = 60\n").unwrap_err();
        assert!(
            format!("{err:#}").contains("heading_tolerance_deg = 60"),
            "{err:#}"
        );
        Config::parse("[dialog]\nstale_after_s = 1.0\n").unwrap();
        let err =
            Config::parse("[localizer]\nbackend = \"aruco\"\n[localizer.tracker]\nmax_age_s = 3\n")
                .unwrap_err();
        assert!(
            format!("{err:#}").contains("max_age_s = 3 is refused"),
            "{err:#}"
        );
        let err = Config::parse(
            "[localizer]\nbackend = \"aruco\"\n[localizer.tracker]\nslew_budget_s = 5\n",
        )
        .unwrap_err();
        assert!(
            format!("{err:#}").contains("slew_budget_s = 5 is refused"),
            "{err:#}"
        );
    }

    use std::collections::{BTreeMap, BTreeSet};

    /// The keys directly in each table (values that are not tables), by table path.
    fn table_keys(v: &toml::Value) -> BTreeMap<String, BTreeSet<String>> {
        fn walk(t: &toml::Table, path: &str, out: &mut BTreeMap<String, BTreeSet<String>>) {
            let keys = out.entry(path.to_owned()).or_default();
            let mut subs = Vec::new();
            for (k, v) in t {
                match v {
                    toml::Value::Table(sub) => subs.push((k.clone(), sub)),
                    _ => {
                        keys.insert(k.clone());
                    }
                }
            }
            for (k, sub) in subs {
                let p = if path.is_empty() {
                    k
                } else {
                    format!("{path}.{k}")
                };
                walk(sub, &p, out);
            }
        }
        let mut out = BTreeMap::new();
        if let toml::Value::Table(t) = v {
            walk(t, "", &mut out);
        }
        out.retain(|_, k| !k.is_empty());
        out
    }

    /// `text` with its commented-out optional keys (`# key = value`) uncommented.
    fn with_optional_keys(text: &str) -> String {
        text.lines()
            .map(|l| match l.strip_prefix("# ") {
                Some(rest)
                    if rest.split_once(" = ").is_some_and(|(k, _)| {
                        !k.is_empty() && k.chars().all(|c| c.is_ascii_lowercase() || c == '_')
                    }) =>
                {
                    rest.to_owned()
                }
                _ => l.to_owned(),
            })
            .collect::<Vec<_>>()
            .join("\n")
    }

    /// The alternative backends shown as `#| ` lines: each run of them a configuration
    /// of its own.
    fn snippets(text: &str) -> Vec<String> {
        let mut out = Vec::new();
        let mut current: Vec<&str> = Vec::new();
        for l in text.lines() {
            match l.strip_prefix("#|") {
                Some(rest) => current.push(rest.strip_prefix(' ').unwrap_or(rest)),
                None if !current.is_empty() => {
                    out.push(current.join("\n"));
                    current.clear();
                }
                None => {}
            }
        }
        if !current.is_empty() {
            out.push(current.join("\n"));
        }
        out
    }

    /// Every key line of `text` follows a comment that says what it means.
    fn every_key_is_explained(text: &str) {
        let lines: Vec<&str> = text.lines().collect();
        for (i, l) in lines.iter().enumerate() {
            let key_line = !l.starts_with('#') && !l.starts_with('[') && l.contains(" = ");
            // A backend named right under its header is explained where it is shown whole.
            let selector = l.starts_with("backend = ") && i > 0 && lines[i - 1].starts_with('[');
            if key_line && !selector {
                assert!(
                    i > 0 && lines[i - 1].starts_with('#'),
                    "`{l}` has no comment above it"
                );
            }
        }
    }

    #[test]
    fn the_printed_default_parses_back_to_the_defaults() {
        let text = default_file();
        let parsed = Config::parse(&text).unwrap_or_else(|e| panic!("{e:#}"));
        assert_eq!(
            toml::to_string(&parsed).unwrap(),
            toml::to_string(&Config::default()).unwrap()
        );
    }

    #[test]
    fn the_printed_default_has_every_key_each_with_its_meaning() {
        let text = default_file();
        let printed = table_keys(&toml::from_str(&text).unwrap());
        let defaults = table_keys(&toml::Value::try_from(Config::default()).unwrap());
        assert_eq!(printed, defaults, "keys printed vs keys the defaults have");
        // The optional keys shown commented out are real keys (unknown ones are errors).
        let all = with_optional_keys(&text);
        assert_ne!(all, text, "no optional keys found");
        Config::parse(&all).unwrap_or_else(|e| panic!("{e:#}"));
        every_key_is_explained(&text);
        // Each alternative backend shown is a valid configuration, and every table it
        // writes has all of that backend's keys (a table naming only the backend, whose
        // keys are shown in another alternative, is a selector).
        let alternatives = snippets(&text);
        assert!(alternatives.len() >= 6, "{}", alternatives.len());
        for snippet in &alternatives {
            every_key_is_explained(snippet);
            let parsed = Config::parse(&with_optional_keys(snippet))
                .unwrap_or_else(|e| panic!("{e:#}\n{snippet}"));
            let _ = parsed;
            let cfg = Config::parse(snippet).unwrap_or_else(|e| panic!("{e:#}\n{snippet}"));
            let written = table_keys(&toml::from_str(snippet).unwrap());
            let full = table_keys(&toml::Value::try_from(cfg).unwrap());
            for (table, keys) in &written {
                let selector = keys.len() == 1 && keys.contains("backend");
                if !selector {
                    assert_eq!(
                        Some(keys),
                        full.get(table),
                        "[{table}] of the alternative:\n{snippet}"
                    );
                }
            }
        }
    }

    /// The ```toml blocks of a document.
    fn toml_blocks(doc: &str, line_prefix: &str) -> Vec<String> {
        let mut blocks = Vec::new();
        let mut current: Option<Vec<String>> = None;
        for l in doc.lines() {
            let l = l.strip_prefix(line_prefix).unwrap_or(l);
            let l = l.strip_prefix(' ').unwrap_or(l);
            match (&mut current, l.trim()) {
                (None, "```toml") => current = Some(Vec::new()),
                (Some(_), "```") => blocks.extend(current.take().map(|b| b.join("\n"))),
                (Some(b), _) => b.push(l.to_owned()),
                _ => {}
            }
        }
        blocks
    }

    #[test]
    fn the_documented_examples_parse() {
        let module = toml_blocks(include_str!("config.rs"), "//!");
        assert_eq!(module.len(), 1, "the module docs have one example");
        let readme = toml_blocks(include_str!("../../README.md"), "");
        assert!(!readme.is_empty(), "the README has a configuration example");
        for (i, b) in module.iter().chain(&readme).enumerate() {
            Config::parse(b).unwrap_or_else(|e| panic!("example {i} does not parse: {e:#}\n{b}"));
        }
    }

    #[test]
    fn rfc3339_shape() {
        let s = now_rfc3339();
        assert_eq!(s.len(), 20);
        assert!(s.starts_with("20") && s.ends_with('Z'));
    }
}
