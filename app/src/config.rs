//! The one configuration file: typed TOML with defaults for every field.
//!
//! Found at `--config PATH` or `$WAYMARK_CONFIG`; without one, every default applies
//! (the simulated building, metres, novice verbosity). Degrees appear only here and in
//! prompts; they are converted to radians once, when the file is read.
//!
//! ```toml
//! [dialog]
//! units = "metres"          # "metres", "feet" or "steps"
//! step_length_m = 0.7       # for units = "steps"
//! verbosity = "novice"      # or "expert"
//!
//! [guidance]
//! heading_tolerance_deg = 25
//! turn_done_deg = 10
//! arrival_radius_m = 0.6
//! off_route_m = 1.0
//! lookahead_m = 1.5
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
//! ```

use std::path::Path;

use anyhow::Context;
use serde::Deserialize;
use waymark_backends::localizer::LocalizerConfig;
use waymark_backends::sim::walker::WalkerConfig;
use waymark_maps::guidance::GuidanceConfig;
use waymark_maps::placement::PlacementConfig;
use waymark_maps::planner::PlannerConfig;
use waymark_maps::skeleton::SkeletonConfig;
use waymark_voice::dialog::DialogConfig;

/// Guidance tolerances as a person writes them (degrees).
#[derive(Clone, Debug, Deserialize)]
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
        }
    }
}

/// Speech in and out (`waymark guide`).
#[derive(Clone, Debug, Default, Deserialize)]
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
#[derive(Clone, Debug, Default, Deserialize)]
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
#[derive(Clone, Debug, Default, Deserialize)]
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

    /// Parses TOML text.
    pub fn parse(text: &str) -> anyhow::Result<Config> {
        let cfg: Config = toml::from_str(text)?;
        Ok(cfg.finish())
    }

    /// Applies the sections that feed into others (guidance into the dialog).
    fn finish(mut self) -> Self {
        self.dialog.guidance = self.guidance.to_config();
        self
    }
}

/// The current time as RFC 3339 UTC (`2026-12-12T09:43:00Z`), without a date crate.
pub fn now_rfc3339() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    // Civil date from days since 1970-01-01 (Howard Hinnant's algorithm).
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

#[cfg(test)]
mod tests {
    use super::*;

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
                "[walker]\nturn_rate_deg_s = 45\n",
                "turn_rate_deg_s",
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
    fn rfc3339_shape() {
        let s = now_rfc3339();
        assert_eq!(s.len(), 20);
        assert!(s.starts_with("20") && s.ends_with('Z'));
    }
}
