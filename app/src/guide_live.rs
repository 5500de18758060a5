//! `waymark guide --voice mic`: the microphone and the loudspeaker, live (feature `cpal`).
//!
//! The same loop as the scripted mode ([`crate::guide::walk_with_audio`]); only the
//! source (a cpal capture stream resampled to 16 kHz mono) and the output (a live
//! [`Speaker`](waymark_voice::speech::Speaker)) differ. The loop's clock is the audio
//! stream's, which a real microphone delivers in real time.
//!
//! Speech output: `[voice.speaker]` (`SpeakerConfig::open`): `espeak` (and `auto` in a
//! build with espeak-ng) plays espeak-ng's samples on `[voice.audio] output`; `tts`
//! speaks through speech-dispatcher; `text` prints.
//! The microphone hears the loudspeaker too: on the helmet, prompts go to bone-conduction
//! headphones, which keeps that echo low; an open loudspeaker would need echo
//! cancellation, which waymark does not do (the recognizer's grammar and rejection make
//! a prompt heard back harmless in most cases, but not all: "Stop." would cancel).

use crate::config::Config;
use crate::guide::GuideArgs;

#[cfg(feature = "cpal")]
mod live {
    use std::io::Write as _;
    use std::time::{Duration, Instant};

    use anyhow::Context;
    use waymark_voice::audio::cpal::{Microphone, MicrophoneOptions};
    use waymark_voice::phrasing::Phraser;
    use waymark_voice::prompt::Prompt;
    use waymark_voice::speech::{AudioOutput, Speaker};

    use waymark_pipeline::drive::{AudioSource, SpeakerMouth};

    use crate::config::Config;
    use crate::guide::{self, GuideArgs};

    /// A cpal microphone as an [`AudioSource`]: blocks until `n` samples have arrived.
    /// A lost device (unplugged, its stream failed, or silent for `silent_limit`) is
    /// opened again by name when the loop asks ([`AudioSource::reopen`]).
    struct MicSource {
        mic: Option<Microphone>,
        device: Option<String>,
        options: MicrophoneOptions,
        buffer: Vec<i16>,
        /// With no audio for this long the device is taken for gone.
        silent_limit: Duration,
    }

    impl AudioSource for MicSource {
        fn read(
            &mut self,
            n: usize,
        ) -> Result<Option<Vec<i16>>, Box<dyn std::error::Error + Send + Sync>> {
            let Some(mic) = self.mic.as_ref() else {
                return Err("the microphone is not open".into());
            };
            let mut waited = Instant::now();
            while self.buffer.len() < n {
                match mic
                    .recv_timeout(Duration::from_millis(200))
                    .inspect_err(|_| {
                        self.buffer.clear();
                    })? {
                    Some(chunk) => {
                        self.buffer.extend_from_slice(&chunk);
                        waited = Instant::now();
                    }
                    None if waited.elapsed() > self.silent_limit => {
                        return Err(format!(
                            "the microphone {} delivered no audio for {:.0} s; is it unplugged \
                             or used by another program?",
                            mic.device_name(),
                            self.silent_limit.as_secs_f64()
                        )
                        .into());
                    }
                    None => {}
                }
            }
            Ok(Some(self.buffer.drain(..n).collect()))
        }

        fn reopen(&mut self) -> Option<Result<(), Box<dyn std::error::Error + Send + Sync>>> {
            // Close the failed stream before opening the device again.
            self.mic = None;
            self.buffer.clear();
            Some(
                Microphone::open_with(self.device.as_deref(), &self.options)
                    .map(|m| self.mic = Some(m))
                    .map_err(Into::into),
            )
        }

        fn idle(&mut self, n: usize) {
            // The microphone is the loop's clock: without it, keep its pace.
            std::thread::sleep(Duration::from_secs_f64(
                n as f64 / f64::from(waymark_voice::audio::RATE_HZ),
            ));
        }
    }

    pub(super) fn run(cfg: &Config, args: &GuideArgs) -> anyhow::Result<()> {
        let paced = cfg.voice.audio.paced;
        let mic_options = MicrophoneOptions {
            paced,
            ..MicrophoneOptions::default()
        };
        let mic = Microphone::open_with(cfg.voice.audio.input.as_deref(), &mic_options)
            .context("cannot open the microphone")?;
        let output = AudioOutput {
            device: cfg.voice.audio.output.clone(),
            paced,
        };
        let mut speaker: Box<dyn Speaker> = cfg
            .voice
            .speaker
            .open(&output)
            .context("cannot start speech output")?;
        // The map first: an unreachable store is said once and asked again, so that a
        // helmet switched on in a basement waits for its map instead of failing.
        let phraser = Phraser::new(cfg.dialog.units, cfg.dialog.verbosity);
        let mut say = |p: &Prompt| {
            let words = waymark_voice::numbers::speakable(&phraser.say(p));
            if let Err(e) = speaker.speak(&words) {
                tracing::warn!("cannot say {words:?}: {e}");
            }
        };
        let loaded = args.site.load_waiting(
            cfg,
            &mut say,
            crate::site::MAP_RETRY_EVERY,
            args.stop.as_deref(),
        );
        if loaded.is_err() {
            // Let the words be heard before the program ends.
            let until = Instant::now() + Duration::from_secs(6);
            while speaker.is_speaking() && Instant::now() < until {
                std::thread::sleep(Duration::from_millis(50));
            }
        }
        let site = loaded?;
        let recognizer = guide::open_recognizer(cfg, &site.bundle.destinations)?;
        let example = site
            .bundle
            .destinations
            .first()
            .map_or("room one oh four".to_string(), |d| {
                waymark_voice::numbers::speakable(&d.name).to_lowercase()
            });
        crate::outln!(
            "Listening on {} — say \"take me to {example}\" (Ctrl-C to stop).",
            mic.device_name()
        )?;
        let source = MicSource {
            mic: Some(mic),
            device: cfg.voice.audio.input.clone(),
            options: mic_options,
            buffer: Vec::new(),
            silent_limit: Duration::from_secs(5),
        };
        // A lost headset is opened again as it was configured; meanwhile the wearer is
        // told nothing (nothing can be heard) and guidance holds.
        let speaker_config = cfg.voice.speaker.clone();
        let mut mouth =
            SpeakerMouth::reopening(speaker, Box::new(move || speaker_config.open(&output)));
        std::fs::create_dir_all(&args.out)
            .with_context(|| format!("cannot create output folder {}", args.out.display()))?;
        let walk =
            guide::walk_with_audio(cfg, args, Box::new(source), Some(recognizer), &mut mouth)?;
        crate::demo::write_walk(&args.out, "guide.png", &walk)?;
        let mut stdout = std::io::stdout().lock();
        for e in &walk.journey.entries {
            writeln!(stdout, "{e}")?;
        }
        writeln!(
            stdout,
            "{} after {:.1} s; transcript in {}",
            if walk.journey.arrived {
                "arrived"
            } else {
                "ended"
            },
            walk.journey.duration_s,
            args.out.join("transcript.txt").display()
        )?;
        Ok(())
    }
}

/// Runs `waymark guide --voice mic`.
pub fn run(cfg: &Config, args: &GuideArgs) -> anyhow::Result<()> {
    #[cfg(feature = "cpal")]
    {
        live::run(cfg, args)
    }
    #[cfg(not(feature = "cpal"))]
    {
        let _ = (cfg, args);
        anyhow::bail!(
            "--voice mic needs live audio, which is not in this build; rebuild with \
             `--features cpal` (Requires: libasound2-dev), or use --voice wav --input IN.wav"
        )
    }
}
