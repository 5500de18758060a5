//! The speech-dispatcher speaker (feature `tts`) against a private headless daemon.
//!
//! Each test starts its own `speech-dispatcher` from `packaging/speech-dispatcher/` in a
//! temporary directory (HOME and XDG_RUNTIME_DIR there, the socket there, audio captured
//! raw by ALSA's `file` plugin) and runs the speaker in a **child process**, this test
//! binary re-invoked with `WAYMARK_TTS_CHILD` set (the [`child`] test), because
//! `SPEECHD_ADDRESS` must be in the speaker's environment and a threaded test cannot set
//! variables in its own. The daemon's process group is sent SIGTERM, then SIGKILL, when the
//! test ends, whether it passed or not.
#![cfg(feature = "tts")]

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use waymark_voice::audio::wav;
use waymark_voice::speech::tts::TtsSpeaker;
use waymark_voice::speech::{
    AudioOutput, SpeakError, Speaker, SpeakerConfig, VoiceAdjust, VoiceSettings,
};

const CHILD_ENV: &str = "WAYMARK_TTS_CHILD";
const PROMPTS: [&str; 3] = [
    "Stop.",
    "Turn slowly left.",
    "Room 104. Shall I take you there? Say yes or no.",
];

fn packaging() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../packaging/speech-dispatcher")
}

#[allow(clippy::unwrap_used)] // a test helper
fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let dest = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &dest);
        } else {
            std::fs::copy(e.path(), dest).unwrap();
        }
    }
}

/// A private speech-dispatcher; killed (group SIGTERM, then SIGKILL) when dropped.
struct Daemon {
    child: Child,
    dir: tempfile::TempDir,
}

#[allow(clippy::unwrap_used, clippy::expect_used)] // test helpers
impl Daemon {
    fn start() -> Daemon {
        Self::start_with(|conf| conf)
    }

    /// Starts a daemon whose `speechd.conf` is `edit`ed first.
    fn start_with(edit: impl FnOnce(String) -> String) -> Daemon {
        let dir = tempfile::tempdir().unwrap();
        let root = dir.path();
        let conf = root.join("conf");
        copy_dir(&packaging(), &conf);
        let speechd = conf.join("speechd.conf");
        std::fs::write(&speechd, edit(std::fs::read_to_string(&speechd).unwrap())).unwrap();
        let asoundrc = std::fs::read_to_string(packaging().join("asoundrc")).unwrap();
        let capture = root.join("capture.raw");
        std::fs::write(
            root.join(".asoundrc"),
            asoundrc.replace("@CAPTURE@", capture.to_str().unwrap()),
        )
        .unwrap();
        std::fs::create_dir_all(root.join("log")).unwrap();
        let log = std::fs::File::create(root.join("log/stdout.log")).unwrap();
        use std::os::unix::process::CommandExt;
        let child = Command::new("speech-dispatcher")
            .args(["-s", "-t", "0", "-c", "unix_socket"])
            .arg("-C")
            .arg(&conf)
            .arg("-L")
            .arg(root.join("log"))
            .arg("-S")
            .arg(root.join("speechd.sock"))
            .env("HOME", root)
            .env("XDG_RUNTIME_DIR", root)
            .env_remove("SPEECHD_ADDRESS")
            .stdin(Stdio::null())
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            .process_group(0)
            .spawn()
            .expect("speech-dispatcher (Debian package speech-dispatcher) must be installed");
        let daemon = Daemon { child, dir };
        let start = Instant::now();
        while !daemon.socket().exists() {
            assert!(
                start.elapsed() < Duration::from_secs(20),
                "no socket from speech-dispatcher; log: {}",
                daemon.log()
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        daemon
    }

    fn socket(&self) -> PathBuf {
        self.dir.path().join("speechd.sock")
    }

    fn address(&self) -> String {
        format!("unix_socket:{}", self.socket().display())
    }

    fn capture(&self) -> PathBuf {
        self.dir.path().join("capture.raw")
    }

    fn log(&self) -> String {
        let mut all = String::new();
        for e in std::fs::read_dir(self.dir.path().join("log"))
            .into_iter()
            .flatten()
            .flatten()
        {
            all += &format!("--- {}\n", e.path().display());
            all += &std::fs::read_to_string(e.path()).unwrap_or_default();
        }
        all
    }
}

fn kill_group(pid: u32, signal: &str) {
    let _ = Command::new("kill")
        .args([signal, "--", &format!("-{pid}")])
        .stderr(Stdio::null())
        .status();
}

impl Drop for Daemon {
    fn drop(&mut self) {
        let pid = self.child.id();
        kill_group(pid, "-TERM");
        let start = Instant::now();
        while start.elapsed() < Duration::from_secs(3) {
            if let Ok(Some(_)) = self.child.try_wait() {
                break;
            }
            std::thread::sleep(Duration::from_millis(20));
        }
        // The group may still hold the module even when the daemon has gone.
        kill_group(pid, "-KILL");
        let _ = self.child.wait();
    }
}

/// Runs the [`child`] test in a new process with `mode` and `address`; returns its stdout.
/// Killed after 60 s, so a hanging speaker fails the test instead of blocking it.
#[allow(clippy::unwrap_used)] // a test helper
fn run_child(mode: &str, address: Option<&str>) -> String {
    run_child_with(mode, address, None)
}

/// [`run_child`] on a daemon, with one more environment variable for the child.
fn run_child_env(mode: &str, address: &str, env: Option<(&str, &str)>) -> String {
    run_child_with(mode, Some(address), env)
}

#[allow(clippy::unwrap_used)] // a test helper
fn run_child_with(mode: &str, address: Option<&str>, env: Option<(&str, &str)>) -> String {
    let mut cmd = Command::new(std::env::current_exe().unwrap());
    cmd.args(["--exact", "child", "--nocapture", "--test-threads=1"])
        .env(CHILD_ENV, mode)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    match address {
        Some(a) => cmd.env("SPEECHD_ADDRESS", a),
        None => cmd.env_remove("SPEECHD_ADDRESS"),
    };
    if let Some((key, value)) = env {
        cmd.env(key, value);
    }
    let mut child = cmd.spawn().unwrap();
    let start = Instant::now();
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        if start.elapsed() > Duration::from_secs(60) {
            let _ = child.kill();
            let _ = child.wait();
            panic!("the speaker child ({mode}) hung for 60 s");
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut out = String::new();
    let mut err = String::new();
    child
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut out)
        .unwrap();
    child
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut err)
        .unwrap();
    assert!(
        status.success(),
        "child {mode} failed: {status}\n{out}\n{err}"
    );
    out
}

/// The lines `KEY value` the child printed for `key`.
fn results<'a>(out: &'a str, key: &str) -> Vec<&'a str> {
    out.lines()
        // The first result shares its line with the harness's "test child ... ".
        .filter_map(|l| l.split_once("RESULT ").map(|(_, r)| r))
        .filter_map(|l| l.strip_prefix(key))
        .map(str::trim)
        .collect()
}

fn wait_silent(s: &mut dyn Speaker) -> bool {
    let start = Instant::now();
    while s.is_speaking() {
        if start.elapsed() > Duration::from_secs(30) {
            return false;
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    true
}

/// Not a test on its own: the body of the child process that the other tests start.
#[test]
fn child() {
    let Ok(mode) = std::env::var(CHILD_ENV) else {
        return;
    };
    let tts = SpeakerConfig::Tts(VoiceSettings::default());
    let out = AudioOutput::default();
    match mode.as_str() {
        "init" => {
            let start = Instant::now();
            match tts.open(&out) {
                Err(e @ SpeakError::Init { .. }) => println!("RESULT INIT_ERR {e}"),
                Err(e) => println!("RESULT OTHER_ERR {e}"),
                Ok(_) => println!("RESULT OPENED"),
            }
            println!("RESULT ELAPSED_MS {}", start.elapsed().as_millis());
        }
        "speak" => {
            let start = Instant::now();
            if let Err(e) = TtsSpeaker::new(&VoiceSettings::default()) {
                println!("RESULT DEFAULT_ERR {e}");
            }
            println!("RESULT FIRST_CONNECT_MS {}", start.elapsed().as_millis());
            // With espeak and cpal built, `auto` plays espeak-ng on the audio output
            // instead; the daemon is what is tested here.
            if !cfg!(all(feature = "espeak", feature = "cpal")) {
                let auto = SpeakerConfig::default().open(&out).unwrap();
                println!("RESULT AUTO {}", auto.name());
            }
            let bad = VoiceSettings {
                voice: "xx-nonexistent".to_owned(),
                ..VoiceSettings::default()
            };
            if let Err(e) = TtsSpeaker::new(&bad) {
                println!("RESULT VOICE_ERR {e}");
            }
            let mut s = TtsSpeaker::new(&VoiceSettings::default()).unwrap();
            for p in PROMPTS {
                s.speak(p).unwrap();
                let done = wait_silent(&mut s);
                println!("RESULT SAID {done} {p}");
            }
            println!("RESULT FINISHED {}", s.utterances_finished());
            // Cut a long prompt off at once, then speak again.
            s.speak(&PROMPTS[2].repeat(6)).unwrap();
            s.stop().unwrap();
            println!("RESULT SPEAKING_AFTER_STOP {}", s.is_speaking());
            s.speak("Stop.").unwrap();
            let done = wait_silent(&mut s);
            println!("RESULT AFTER_STOP_SAID {done}");
            println!("RESULT FINISHED_ALL {}", s.utterances_finished());
        }
        "mute" => {
            let mut s = TtsSpeaker::new(&VoiceSettings::default()).unwrap();
            s.speak("Stop.").unwrap();
            let start = Instant::now();
            let silent = wait_silent(&mut s);
            println!(
                "RESULT GAVE_UP {silent} after {} ms",
                start.elapsed().as_millis()
            );
            match s.speak("Turn slowly left.") {
                Err(e @ SpeakError::Init { .. }) => println!("RESULT THEN_INIT_ERR {e}"),
                other => println!("RESULT THEN {other:?}"),
            }
        }
        "voice" => {
            // The same prompt at the configured voice, or as "quieter, slower" asks.
            let mut s = TtsSpeaker::new(&VoiceSettings::default()).unwrap();
            if std::env::var("WAYMARK_TTS_QUIET").is_ok() {
                s.adjust(VoiceAdjust {
                    rate: 0.6,
                    volume: 0.5,
                });
            }
            s.speak(PROMPTS[2]).unwrap();
            println!("RESULT SAID {}", wait_silent(&mut s));
        }
        "conformance" => {
            let mut s = tts.open(&out).unwrap();
            waymark_voice::speech::conformance::speaker_conformance(
                s.as_mut(),
                &mut |d| std::thread::sleep(d),
                Duration::from_millis(50),
                Duration::from_secs(30),
            );
            println!("RESULT CONFORMANT {}", s.name());
        }
        other => panic!("unknown child mode {other}"),
    }
}

#[test]
fn speaks_through_a_private_headless_daemon() {
    let daemon = Daemon::start();
    let out = run_child("speak", Some(&daemon.address()));
    println!("{out}");
    assert!(results(&out, "DEFAULT_ERR").is_empty(), "{out}");
    if !cfg!(all(feature = "espeak", feature = "cpal")) {
        assert_eq!(results(&out, "AUTO"), ["tts"], "{out}");
    }
    let voice_err = results(&out, "VOICE_ERR");
    assert!(
        voice_err.len() == 1 && voice_err[0].contains("xx-nonexistent"),
        "{out}"
    );
    let said = results(&out, "SAID");
    assert_eq!(said.len(), 3, "{out}");
    assert!(
        said.iter().all(|l| l.starts_with("true")),
        "{out}\n{}",
        daemon.log()
    );
    // One utterance-end callback per prompt.
    let finished: u64 = results(&out, "FINISHED")[0].parse().unwrap();
    assert!(finished >= 3, "{out}");
    assert_eq!(results(&out, "SPEAKING_AFTER_STOP"), ["false"], "{out}");
    assert_eq!(results(&out, "AFTER_STOP_SAID"), ["true"], "{out}");
    let all: u64 = results(&out, "FINISHED_ALL")[0].parse().unwrap();
    assert!(all > finished, "{out}");

    // The speaker suite on the same daemon (one daemon at a time: two starting at once
    // on a loaded machine can miss the first connection's deadline).
    let conformance = run_child("conformance", Some(&daemon.address()));
    assert_eq!(
        results(&conformance, "CONFORMANT"),
        ["tts"],
        "{conformance}\n{}",
        daemon.log()
    );

    let audio = wav::read_raw_s16le(&daemon.capture(), 22_050).unwrap();
    println!(
        "captured {:.2} s of audio, rms {:.3}",
        audio.duration_s(),
        audio.rms()
    );
    assert!(
        audio.duration_s() > 1.0,
        "captured only {} s; log:\n{}",
        audio.duration_s(),
        daemon.log()
    );
    assert!(
        audio.rms() > 0.01,
        "captured audio is silent: rms {}",
        audio.rms()
    );
}

/// "Quieter" and "slower" reach speech-dispatcher: the same prompt, captured from two
/// private daemons, is quieter and longer after `adjust`.
#[test]
fn quieter_and_slower_reach_the_daemon() {
    let mut measured = Vec::new();
    for quiet in [false, true] {
        let daemon = Daemon::start();
        let out = run_child_env(
            "voice",
            &daemon.address(),
            quiet.then_some(("WAYMARK_TTS_QUIET", "1")),
        );
        assert_eq!(results(&out, "SAID"), ["true"], "{out}\n{}", daemon.log());
        let audio = wav::read_raw_s16le(&daemon.capture(), 22_050).unwrap();
        measured.push((audio.duration_s(), audio.rms()));
    }
    let ((normal_s, normal_rms), (quiet_s, quiet_rms)) = (measured[0], measured[1]);
    println!("normal {normal_s:.2} s rms {normal_rms:.4}; quiet {quiet_s:.2} s rms {quiet_rms:.4}");
    assert!(normal_rms > 0.01, "silent: {normal_rms}");
    assert!(quiet_rms < 0.8 * normal_rms, "{quiet_rms} vs {normal_rms}");
    assert!(quiet_s > 1.2 * normal_s, "{quiet_s} s vs {normal_s} s");
}

/// The daemon that libspeechd autospawns on a headless machine: audio through a sound
/// server that is not there. It takes prompts and never finishes them.
#[test]
fn a_daemon_without_audio_is_detected_on_the_first_prompt() {
    let daemon = Daemon::start_with(|conf| {
        conf.replace("AudioOutputMethod \"alsa\"", "AudioOutputMethod \"pulse\"")
    });
    let out = run_child("mute", Some(&daemon.address()));
    println!("{out}");
    let gave_up = results(&out, "GAVE_UP");
    assert!(
        gave_up.len() == 1 && gave_up[0].starts_with("true"),
        "{out}"
    );
    let err = results(&out, "THEN_INIT_ERR");
    assert!(
        err.len() == 1 && err[0].contains("never finished"),
        "{out}\n{}",
        daemon.log()
    );
}

#[test]
fn missing_socket_is_an_init_error() {
    let dir = tempfile::tempdir().unwrap();
    let address = format!("unix_socket:{}", dir.path().join("none.sock").display());
    let out = run_child("init", Some(&address));
    println!("{out}");
    let err = results(&out, "INIT_ERR");
    assert!(err.len() == 1 && err[0].contains("no socket"), "{out}");
}

#[test]
fn unset_address_refuses_to_autospawn() {
    let out = run_child("init", None);
    println!("{out}");
    let err = results(&out, "INIT_ERR");
    assert!(
        err.len() == 1 && err[0].contains("SPEECHD_ADDRESS"),
        "{out}"
    );
}

#[test]
fn a_daemon_that_never_answers_is_an_init_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("silent.sock");
    // Connections queue in the backlog and are never answered.
    let _listener = std::os::unix::net::UnixListener::bind(&path).unwrap();
    let out = run_child("init", Some(&format!("unix_socket:{}", path.display())));
    println!("{out}");
    let err = results(&out, "INIT_ERR");
    assert!(err.len() == 1 && err[0].contains("did not answer"), "{out}");
}
