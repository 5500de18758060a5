//! Live audio through cpal on a machine without a sound card (feature `cpal`).
//!
//! ALSA reads `~/.asoundrc` once, when the library starts, and a threaded test harness
//! cannot safely change `HOME`. So every device test runs twice: the test (the parent)
//! makes a temporary home with an `.asoundrc` from `packaging/alsa/asoundrc.file` and its
//! fixtures, then runs this same test binary again (`std::env::current_exe()` with the
//! test's own name, `--exact`) with `HOME` and `WAYMARK_AUDIO_TEST_DIR` pointing there;
//! the child sees the variable and does the device work. A child that hangs is killed after
//! a generous guard; nothing here asserts on time.
//!
//! The devices (`alsa:null` and the file plugin) are unclocked, so the tests count
//! samples, never sleep to let audio pass. Where a test must hold the device back (the
//! speaker's stop), the WAV file is a FIFO that the test reads at its own pace.
//!
//! | test | proves |
//! |---|---|
//! | `capture_from_the_file_device_is_sample_exact` | 16 kHz capture returns the fixture bit for bit |
//! | `capture_at_44k_is_resampled_to_16k` | a 44.1 kHz device gives the same signal at 16 kHz |
//! | `playback_to_the_file_device_writes_what_was_played` | the WAV holds the played buffer (16 and 48 kHz) |
//! | `null_device_opens_both_ways_without_configuration` | `alsa:null` works with no `.asoundrc` |
//! | `an_unknown_device_is_named_with_the_devices_there_are` | the error names the device and lists others |
//! | `paced_file_devices_behave_like_a_sound_card` | paced: real-time pace, nothing dropped |
//! | `speaker_stop_cuts_playback` | `PlaybackSpeaker::stop` ends the prompt early |
//! | `playback_speaker_conformance` | the speaker suite on `alsa:null` (and espeak-ng through the config, when built) |
#![cfg(feature = "cpal")]

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use waymark_voice::audio::cpal::{
    Microphone, MicrophoneOptions, Playback, PlaybackOptions, PlaybackSpeaker,
};
use waymark_voice::audio::{AudioError, Pcm, RATE_HZ, resample, wav};
use waymark_voice::speech::{SpeakError, Speaker, Synthesizer};

const CHILD_ENV: &str = "WAYMARK_AUDIO_TEST_DIR";

/// Guard against a hung child or device; never an assertion on speed.
const GUARD: Duration = Duration::from_secs(120);

/// In the child: the temporary home the parent made.
fn child_dir() -> Option<PathBuf> {
    std::env::var_os(CHILD_ENV).map(PathBuf::from)
}

/// A temporary home holding an `.asoundrc` made from the packaged template.
#[allow(clippy::expect_used)] // a test helper
fn home_with_asoundrc(out_wav: &str) -> tempfile::TempDir {
    let home = tempfile::tempdir().expect("tempdir");
    let template = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../packaging/alsa/asoundrc.file"
    ))
    .expect("template");
    let dir = home.path().display().to_string();
    let rc = template
        .replace("@IN_RAW@", &format!("{dir}/in.raw"))
        .replace("@OUT_WAV@", &format!("{dir}/{out_wav}"));
    std::fs::write(home.path().join(".asoundrc"), rc).expect("asoundrc");
    home
}

/// Runs the test `name` of this binary in a child process with `HOME` = `home`; returns
/// its output, panicking with it if the child failed.
#[allow(clippy::expect_used)] // a test helper
fn run_child(name: &str, home: &Path) -> String {
    let out_path = home.join("child.out");
    let out = std::fs::File::create(&out_path).expect("child output");
    let err = out.try_clone().expect("child output");
    let mut child = Command::new(std::env::current_exe().expect("test binary"))
        .args([name, "--exact", "--nocapture", "--test-threads=1"])
        .env("HOME", home)
        .env(CHILD_ENV, home)
        .env_remove("ALSA_CONFIG_PATH")
        .stdin(Stdio::null())
        .stdout(out)
        .stderr(err)
        .spawn()
        .expect("spawn the test binary");
    let deadline = Instant::now() + GUARD;
    let status = loop {
        if let Some(status) = child.try_wait().expect("wait") {
            break status;
        }
        if Instant::now() > deadline {
            child.kill().ok();
            child.wait().ok();
            panic!(
                "child {name} hung: {}",
                std::fs::read_to_string(&out_path).unwrap_or_default()
            );
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    let output = std::fs::read_to_string(&out_path).unwrap_or_default();
    assert!(status.success(), "child {name} failed:\n{output}");
    assert!(
        output.contains("1 passed"),
        "child {name} ran no test:\n{output}"
    );
    // The harness prints `test name ... ` before the test's own lines.
    for line in output.lines() {
        if let Some(at) = line.find("RESULT").or_else(|| line.find("MESSAGE")) {
            println!("{name}: {}", &line[at..]);
        }
    }
    output
}

/// Waits (briefly yielding) until `done`, within the guard.
fn wait_until(what: &str, mut done: impl FnMut() -> bool) {
    let deadline = Instant::now() + GUARD;
    while !done() {
        assert!(Instant::now() < deadline, "gave up waiting: {what}");
        std::thread::sleep(Duration::from_micros(200));
    }
}

/// A speech-band test signal in [-0.8, 0.8]: two tones and a 200 Hz → 3.5 kHz chirp,
/// faded in over 20 ms.
fn signal(t: f64) -> f64 {
    use std::f64::consts::PI;
    let fade = (t / 0.02).min(1.0);
    let chirp = (2.0 * PI * (200.0 * t + 0.5 * 3300.0 * t * t)).sin();
    fade * (0.3 * (2.0 * PI * 440.0 * t).sin() + 0.2 * (2.0 * PI * 2500.0 * t).sin() + 0.3 * chirp)
}

fn sampled(rate: u32, seconds: f64) -> Vec<i16> {
    let n = (seconds * f64::from(rate)) as usize;
    (0..n)
        .map(|i| (signal(i as f64 / f64::from(rate)) * 32768.0).round() as i16)
        .collect()
}

/// Error of `got` against `want`, in dB relative to `want`.
fn error_db(got: &[i16], want: &[i16]) -> f64 {
    assert_eq!(got.len(), want.len());
    let (mut err, mut sig) = (0.0, 0.0);
    for (&g, &w) in got.iter().zip(want) {
        err += (f64::from(g) - f64::from(w)).powi(2);
        sig += f64::from(w).powi(2);
    }
    10.0 * (err / sig).log10()
}

#[allow(clippy::expect_used)] // a test helper
fn write_raw(path: &Path, samples: &[i16]) {
    let bytes: Vec<u8> = samples.iter().flat_map(|s| s.to_le_bytes()).collect();
    std::fs::write(path, bytes).expect("raw fixture");
}

/// `n` samples of 16 kHz audio from `mic`.
#[allow(clippy::expect_used)] // a test helper
fn capture(mic: &Microphone, n: usize) -> Vec<i16> {
    let mut got = Vec::new();
    let deadline = Instant::now() + GUARD;
    while got.len() < n {
        assert!(
            Instant::now() < deadline,
            "capture stalled at {}",
            got.len()
        );
        if let Some(chunk) = mic.recv_timeout(Duration::from_secs(1)).expect("capture") {
            got.extend(chunk);
        }
    }
    got.truncate(n);
    got
}

/// For unclocked devices: wait for the consumer, never drop.
fn no_drop() -> MicrophoneOptions {
    MicrophoneOptions {
        wait_when_full: true,
        ..MicrophoneOptions::default()
    }
}

#[test]
fn capture_from_the_file_device_is_sample_exact() {
    let fixture = sampled(RATE_HZ, 1.5);
    if let Some(dir) = child_dir() {
        let mic = Microphone::open_with(Some("voicetest"), &no_drop()).expect("open");
        assert_eq!((mic.device_rate_hz(), mic.device_channels()), (RATE_HZ, 1));
        let got = capture(&mic, fixture.len());
        let first_diff = got.iter().zip(&fixture).position(|(a, b)| a != b);
        assert_eq!(first_diff, None, "capture differs from {}", dir.display());
        println!("RESULT {} samples identical", got.len());
        return;
    }
    let home = home_with_asoundrc("out.wav");
    let mut raw = fixture.clone();
    raw.extend(vec![0; RATE_HZ as usize]); // ALSA repeats the last period after the end
    write_raw(&home.path().join("in.raw"), &raw);
    let out = run_child("capture_from_the_file_device_is_sample_exact", home.path());
    assert!(out.contains("RESULT 24000 samples identical"), "{out}");
}

#[test]
fn capture_at_44k_is_resampled_to_16k() {
    if child_dir().is_some() {
        // The default device, which the template points at `voicetest`.
        let options = MicrophoneOptions {
            device_rate_hz: Some(44_100),
            ..no_drop()
        };
        let mic = Microphone::open_with(None, &options).expect("open");
        assert_eq!(mic.device_rate_hz(), 44_100);
        let want = sampled(RATE_HZ, 1.5);
        let got = capture(&mic, want.len());
        let db = error_db(&got, &want);
        println!("RESULT 44.1 kHz capture vs the signal at 16 kHz: {db:.1} dB");
        assert!(db < -80.0, "{db:.1} dB");
        return;
    }
    let home = home_with_asoundrc("out.wav");
    // Longer than what is compared: the filter rings where the signal stops.
    let mut raw = sampled(44_100, 2.0);
    raw.extend(vec![0; 44_100]);
    write_raw(&home.path().join("in.raw"), &raw);
    let out = run_child("capture_at_44k_is_resampled_to_16k", home.path());
    assert!(out.contains("RESULT"), "{out}");
}

/// The played part of a device recording: from the first to the last non-zero sample.
fn played_part(recorded: &[i16]) -> &[i16] {
    let first = recorded.iter().position(|&s| s != 0).unwrap_or(0);
    let last = recorded.iter().rposition(|&s| s != 0).map_or(0, |i| i + 1);
    &recorded[first..last.max(first)]
}

#[test]
fn playback_to_the_file_device_writes_what_was_played() {
    let pcm = Pcm::new(sampled(RATE_HZ, 1.0), RATE_HZ);
    if let Some(dir) = child_dir() {
        // At the buffer's own rate, and at the default (48 kHz, resampled).
        for (rate, file) in [(Some(RATE_HZ), "out16.wav"), (None, "out48.wav")] {
            let mut out = match rate {
                Some(rate) => Playback::open_with(
                    Some("voicetest"),
                    &PlaybackOptions {
                        device_rate_hz: Some(rate),
                        paced: false,
                    },
                ),
                None => Playback::open(Some("alsa:voicetest")),
            }
            .expect("open");
            out.play(&pcm).expect("play");
            wait_until("playback to end", || !out.is_playing());
            assert!(out.started_at().is_some());
            assert_eq!(out.device_channels(), 1);
            println!("RATE {file} {}", out.device_rate_hz());
            drop(out); // completes the WAV
            std::fs::rename(dir.join("out.wav"), dir.join(file)).expect("wav written");
        }
        return;
    }
    let home = home_with_asoundrc("out.wav");
    let out = run_child(
        "playback_to_the_file_device_writes_what_was_played",
        home.path(),
    );
    assert!(out.contains("RATE out16.wav 16000"), "{out}");
    assert!(out.contains("RATE out48.wav 48000"), "{out}");

    let rec16 = wav::read(&home.path().join("out16.wav")).expect("16 kHz wav");
    assert_eq!(rec16.sample_rate, RATE_HZ);
    let played = played_part(&rec16.samples);
    let fixture = played_part(&pcm.samples);
    assert_eq!(played, fixture, "16 kHz playback is not the buffer");

    let rec48 = wav::read(&home.path().join("out48.wav")).expect("48 kHz wav");
    assert_eq!(rec48.sample_rate, 48_000);
    let want = resample::to_rate(&pcm, 48_000).expect("resample");
    let played = played_part(&rec48.samples);
    let want = played_part(&want.samples);
    assert_eq!(played, want, "48 kHz playback is not the resampled buffer");
    // And that is the signal itself at 48 kHz (away from the abrupt end).
    let n = 40_000;
    let first = rec48.samples.iter().position(|&s| s != 0).expect("sound");
    let lead = sampled(48_000, 1.0)
        .iter()
        .position(|&s| s != 0)
        .expect("sound");
    let db = error_db(
        &rec48.samples[first - lead..first - lead + n],
        &sampled(48_000, 1.0)[..n],
    );
    println!("48 kHz playback vs the signal: {db:.1} dB");
    assert!(db < -50.0, "{db:.1} dB");
}

#[test]
fn null_device_opens_both_ways_without_configuration() {
    if child_dir().is_some() {
        let mic = Microphone::open(Some("alsa:null")).expect("null capture");
        let chunk = loop {
            if let Some(c) = mic.recv_timeout(Duration::from_secs(5)).expect("capture") {
                break c;
            }
        };
        assert!(!chunk.is_empty() && chunk.iter().all(|&s| s == 0));
        drop(mic);
        let mut out = Playback::open(Some("alsa:null")).expect("null playback");
        out.play(&Pcm::new(sampled(RATE_HZ, 0.5), RATE_HZ))
            .expect("play");
        wait_until("null playback to end", || !out.is_playing());
        assert!(out.started_at().is_some());
        drop(out);
        // Without configuration ALSA's `default` has no card behind it on a headless
        // machine: the error says so and lists what there is (a machine with a sound card
        // opens it).
        if let Err(e) = Microphone::open(None) {
            let msg = e.to_string();
            println!("MESSAGE {msg}");
            assert!(
                msg.contains("\"default\"") && msg.contains("alsa:null"),
                "{msg}"
            );
        }
        println!("RESULT null ok");
        return;
    }
    let home = tempfile::tempdir().expect("tempdir"); // no .asoundrc at all
    let out = run_child(
        "null_device_opens_both_ways_without_configuration",
        home.path(),
    );
    assert!(out.contains("RESULT null ok"), "{out}");
}

#[test]
fn an_unknown_device_is_named_with_the_devices_there_are() {
    if child_dir().is_some() {
        let errors = [
            Microphone::open(Some("no-such-mic")).map(|_| ()),
            Playback::open(Some("alsa:no-such-speaker")).map(|_| ()),
        ];
        for (err, name) in errors
            .into_iter()
            .zip(["no-such-mic", "alsa:no-such-speaker"])
        {
            let Err(AudioError::Device(msg)) = err else {
                panic!("{name}: not a device error: {err:?}");
            };
            println!("MESSAGE {msg}");
            assert!(msg.contains(&format!("\"{name}\"")), "{msg}");
            assert!(msg.contains("alsa:voicetest"), "{msg}");
            assert!(msg.contains("alsa:null"), "{msg}");
        }
        return;
    }
    let home = home_with_asoundrc("out.wav");
    run_child(
        "an_unknown_device_is_named_with_the_devices_there_are",
        home.path(),
    );
}

#[test]
fn paced_file_devices_behave_like_a_sound_card() {
    let fixture = sampled(RATE_HZ, 0.5);
    if let Some(dir) = child_dir() {
        // Default options but paced: no waiting on the consumer, and nothing dropped.
        let options = MicrophoneOptions {
            paced: true,
            ..MicrophoneOptions::default()
        };
        let mic = Microphone::open_with(Some("voicetest"), &options).expect("open");
        let got = capture(&mic, fixture.len());
        assert_eq!(got, fixture, "paced capture differs");
        assert_eq!(mic.dropped_samples(), 0);
        drop(mic);
        let options = PlaybackOptions {
            device_rate_hz: Some(RATE_HZ),
            paced: true,
        };
        let mut out = Playback::open_with(Some("voicetest"), &options).expect("open");
        out.play(&Pcm::new(fixture.clone(), RATE_HZ)).expect("play");
        wait_until("paced playback to end", || !out.is_playing());
        drop(out);
        let rec = wav::read(&dir.join("out.wav")).expect("wav");
        assert_eq!(played_part(&rec.samples), played_part(&fixture));
        println!(
            "RESULT paced: 0.5 s captured exactly, 0 dropped; the WAV holds {:.2} s for 0.5 s played",
            rec.duration_s()
        );
        return;
    }
    let home = home_with_asoundrc("out.wav");
    let mut raw = fixture.clone();
    raw.extend(vec![0; RATE_HZ as usize]);
    write_raw(&home.path().join("in.raw"), &raw);
    let out = run_child("paced_file_devices_behave_like_a_sound_card", home.path());
    assert!(out.contains("RESULT paced"), "{out}");
}

/// A synthesizer that says everything as a long tone (no espeak needed).
struct Tone {
    seconds: f64,
}

impl Synthesizer for Tone {
    fn name(&self) -> &str {
        "tone"
    }

    fn synthesize(&mut self, _text: &str) -> Result<Pcm, SpeakError> {
        Ok(Pcm::new(sampled(RATE_HZ, self.seconds), RATE_HZ))
    }
}

#[test]
fn speaker_stop_cuts_playback() {
    const SECONDS: f64 = 30.0;
    const HEARD: usize = 8_000;
    let Some(dir) = child_dir() else {
        let home = home_with_asoundrc("out.fifo");
        let status = Command::new("mkfifo")
            .arg(home.path().join("out.fifo"))
            .status()
            .expect("mkfifo");
        assert!(status.success());
        let out = run_child("speaker_stop_cuts_playback", home.path());
        assert!(out.contains("RESULT"), "{out}");
        return;
    };
    // The reader holds the device back: it stops reading once the prompt has been heard
    // for half a second, until the test has said stop.
    let recorded = Arc::new(Mutex::new(Vec::<i16>::new()));
    let stopped = Arc::new(AtomicBool::new(false));
    let reader = {
        let (recorded, stopped) = (Arc::clone(&recorded), Arc::clone(&stopped));
        let fifo = dir.join("out.fifo");
        std::thread::Builder::new()
            .name("fifo-reader".into())
            .spawn(move || {
                let mut f = std::fs::File::open(fifo).expect("fifo");
                let mut header = [0u8; 44];
                f.read_exact(&mut header).expect("wav header");
                assert_eq!(&header[..4], b"RIFF");
                let mut buf = [0u8; 4096];
                loop {
                    let heard = recorded
                        .lock()
                        .expect("lock")
                        .iter()
                        .filter(|&&s| s != 0)
                        .count();
                    if heard >= HEARD && !stopped.load(Ordering::Acquire) {
                        std::thread::sleep(Duration::from_micros(200));
                        continue;
                    }
                    let n = f.read(&mut buf).expect("read fifo");
                    if n == 0 {
                        return;
                    }
                    let mut rec = recorded.lock().expect("lock");
                    rec.extend(
                        buf[..n]
                            .chunks_exact(2)
                            .map(|b| i16::from_le_bytes([b[0], b[1]])),
                    );
                }
            })
            .expect("reader thread")
    };
    let options = PlaybackOptions {
        device_rate_hz: Some(RATE_HZ),
        paced: false,
    };
    let out = Playback::open_with(Some("voicetest"), &options).expect("open");
    let mut speaker = PlaybackSpeaker::new(Box::new(Tone { seconds: SECONDS }), out);
    speaker.speak("a long prompt").expect("speak");
    wait_until("the prompt to be heard", || {
        recorded
            .lock()
            .expect("lock")
            .iter()
            .filter(|&&s| s != 0)
            .count()
            >= HEARD
    });
    assert!(speaker.is_speaking());
    speaker.stop().expect("stop");
    assert!(!speaker.is_speaking());
    stopped.store(true, Ordering::Release);
    drop(speaker); // closes the FIFO: the reader sees its end
    reader.join().expect("reader");

    let recorded = recorded.lock().expect("lock");
    let played = played_part(&recorded);
    let full = sampled(RATE_HZ, SECONDS);
    let fixture = played_part(&full);
    println!(
        "RESULT {} of {} samples played before stop",
        played.len(),
        fixture.len()
    );
    assert!(played.len() >= HEARD && played.len() < fixture.len() / 2);
    assert_eq!(
        played,
        &fixture[..played.len()],
        "what was played is the prompt's start"
    );
}

/// A synthesizer that says each word as 0.15 s of tone (no espeak needed).
struct WordTone;

impl Synthesizer for WordTone {
    fn name(&self) -> &str {
        "word tone"
    }

    fn synthesize(&mut self, text: &str) -> Result<Pcm, SpeakError> {
        let words = text.split_whitespace().count();
        Ok(Pcm::new(sampled(RATE_HZ, 0.15 * words as f64), RATE_HZ))
    }
}

/// The speaker suite on a synthesizer played through cpal (`PlaybackSpeaker`) on the
/// paced `alsa:null` device; with espeak-ng built, also through `[voice.speaker]
/// backend = "espeak"`.
#[test]
fn playback_speaker_conformance() {
    use waymark_voice::speech::conformance::speaker_conformance;
    if child_dir().is_some() {
        let options = PlaybackOptions {
            device_rate_hz: None,
            paced: true,
        };
        let out = Playback::open_with(Some("alsa:null"), &options).expect("open");
        let mut speaker = PlaybackSpeaker::new(Box::new(WordTone), out);
        speaker_conformance(
            &mut speaker,
            &mut |d| std::thread::sleep(d),
            Duration::from_millis(100),
            Duration::from_secs(30),
        );
        #[cfg(feature = "espeak")]
        {
            use waymark_voice::speech::{AudioOutput, SpeakerConfig, VoiceSettings};
            let cfg = SpeakerConfig::Espeak(VoiceSettings::default());
            let mut s = cfg
                .open(&AudioOutput {
                    device: Some("alsa:null".to_owned()),
                    paced: true,
                })
                .expect("espeak on alsa:null");
            speaker_conformance(
                s.as_mut(),
                &mut |d| std::thread::sleep(d),
                Duration::from_millis(100),
                Duration::from_secs(30),
            );
        }
        println!("RESULT conformant");
        return;
    }
    let home = tempfile::tempdir().expect("tempdir");
    let out = run_child("playback_speaker_conformance", home.path());
    assert!(out.contains("RESULT conformant"), "{out}");
}
