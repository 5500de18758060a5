//! Bringing up a rig's sound: lists the audio devices, records from one, plays to one.
//!
//! ```sh
//! cargo run -p waymark-voice --features cpal --example audio_devices              # list
//! cargo run -p waymark-voice --features cpal --example audio_devices -- record 5 heard.wav [DEVICE]
//! cargo run -p waymark-voice --features cpal --example audio_devices -- play prompt.wav [DEVICE]
//! ```
//!
//! `DEVICE` is what the configuration's `[audio] input` / `output` would say (`default`,
//! an id from the list such as `alsa:plughw:CARD=Device,DEV=0`, or a description).
//! Recording writes 16 kHz mono, as the recognizers get it, and prints the level.

use std::path::Path;
use std::time::{Duration, Instant};

use waymark_voice::audio::cpal::{Microphone, Playback, device_list};
use waymark_voice::audio::{Pcm, RATE_HZ, wav};

type Result<T> = std::result::Result<T, Box<dyn std::error::Error>>;

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    match args
        .iter()
        .map(String::as_str)
        .collect::<Vec<_>>()
        .as_slice()
    {
        [] => {
            for line in device_list() {
                println!("{line}");
            }
            Ok(())
        }
        ["record", secs, out, rest @ ..] => {
            record(secs.parse()?, Path::new(out), rest.first().copied())
        }
        ["play", file, rest @ ..] => play(Path::new(file), rest.first().copied()),
        _ => Err(
            "usage: audio_devices [record SECS OUT.wav [DEVICE] | play FILE.wav [DEVICE]]".into(),
        ),
    }
}

fn record(secs: f64, out: &Path, device: Option<&str>) -> Result<()> {
    let mic = Microphone::open(device)?;
    println!(
        "recording {secs} s from {} ({} Hz, {} channels)",
        mic.device_name(),
        mic.device_rate_hz(),
        mic.device_channels()
    );
    let want = (secs * f64::from(RATE_HZ)) as usize;
    let mut pcm = Pcm::new(Vec::with_capacity(want), RATE_HZ);
    while pcm.samples.len() < want {
        if let Some(chunk) = mic.recv_timeout(Duration::from_secs(2))? {
            pcm.samples.extend(chunk);
        } else {
            return Err("no audio for 2 s: is the device running?".into());
        }
    }
    pcm.samples.truncate(want);
    wav::write(out, &pcm)?;
    println!(
        "{}: rms {:.3} of full scale, {} samples dropped",
        out.display(),
        pcm.rms(),
        mic.dropped_samples()
    );
    Ok(())
}

fn play(file: &Path, device: Option<&str>) -> Result<()> {
    let pcm = wav::read(file)?;
    let mut out = Playback::open(device)?;
    println!(
        "playing {} ({:.1} s) on {} ({} Hz, {} channels)",
        file.display(),
        pcm.duration_s(),
        out.device_name(),
        out.device_rate_hz(),
        out.device_channels()
    );
    let asked = Instant::now();
    out.play(&pcm)?;
    while out.is_playing() {
        std::thread::sleep(Duration::from_millis(10));
    }
    if let Some(started) = out.started_at() {
        let heard = out.sounds_at().unwrap_or(started);
        println!(
            "first frame to the device after {:.1} ms, heard after about {:.1} ms",
            started.duration_since(asked).as_secs_f64() * 1e3,
            heard.duration_since(asked).as_secs_f64() * 1e3
        );
    }
    // Let the device's own buffer drain before closing it.
    std::thread::sleep(Duration::from_millis(300));
    Ok(())
}
