//! `waymark guide --voice mic` end to end on a file-backed ALSA device.
//!
//! The microphone and the loudspeaker are the ALSA `file` device of
//! `packaging/alsa/asoundrc.file`: the microphone reads `conversation-104.wav`'s samples
//! (raw, padded with silence), the loudspeaker writes a WAV. ALSA reads `~/.asoundrc`, so
//! the binary runs as a child with `HOME` set to a folder holding the filled-in file.
//! The devices have no clock; `[voice.audio] paced = true` makes cpal pace them by the
//! wall clock, so this test takes about as long as `--max-time-s`.
#![cfg(all(feature = "cpal", feature = "pocketsphinx", feature = "espeak"))]

use std::path::Path;
use std::process::Command;

type R = Result<(), Box<dyn std::error::Error>>;

#[test]
fn a_conversation_through_the_microphone_is_heard_and_answered_on_the_loudspeaker() -> R {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile::tempdir()?;
    let fixture =
        waymark_voice::audio::wav::read_16k(&root.join("tests/fixtures/wav/conversation-104.wav"))?;
    let mut raw: Vec<u8> = fixture
        .samples
        .iter()
        .flat_map(|s| s.to_le_bytes())
        .collect();
    raw.extend(std::iter::repeat_n(0u8, 2 * 16_000 * 30)); // 30 s of silence after
    let in_raw = dir.path().join("in.raw");
    std::fs::write(&in_raw, &raw)?;
    let out_wav = dir.path().join("out.wav");
    let template = std::fs::read_to_string(root.join("packaging/alsa/asoundrc.file"))?;
    let asoundrc = template
        .replace("@IN_RAW@", &in_raw.to_string_lossy())
        .replace("@OUT_WAV@", &out_wav.to_string_lossy());
    std::fs::write(dir.path().join(".asoundrc"), asoundrc)?;
    let config = dir.path().join("waymark.toml");
    std::fs::write(
        &config,
        "[voice.audio]\npaced = true\n\n[voice.speaker]\nbackend = \"espeak\"\n",
    )?;
    let out = dir.path().join("guide-out");
    let result = Command::new(env!("CARGO_BIN_EXE_waymark"))
        .args(["--config"])
        .arg(&config)
        .args(["guide", "--voice", "mic", "--max-time-s", "12", "--out"])
        .arg(&out)
        .env("HOME", dir.path())
        .output()?;
    let stdout = String::from_utf8_lossy(&result.stdout);
    let stderr = String::from_utf8_lossy(&result.stderr);
    println!("{stdout}\n{stderr}");
    assert!(result.status.success(), "exit {:?}", result.status);
    let transcript = std::fs::read_to_string(out.join("transcript.txt"))?;
    assert!(
        transcript.contains("heard   : \"take me to room one oh four\""),
        "{transcript}"
    );
    assert!(transcript.contains("heard   : \"yes\""), "{transcript}");
    assert!(
        transcript.contains("said    : Go straight"),
        "guidance did not start: {transcript}"
    );
    // The loudspeaker played the prompts: the WAV it wrote is not silent.
    let played = waymark_voice::audio::wav::read(&out_wav)?;
    println!(
        "loudspeaker: {:.1} s at {} Hz, rms {:.3}",
        played.duration_s(),
        played.sample_rate,
        played.rms()
    );
    assert!(played.duration_s() > 5.0);
    assert!(played.rms() > 0.01, "the loudspeaker wrote silence");
    Ok(())
}
