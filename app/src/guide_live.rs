//! `waymark guide --voice mic`: the microphone and the loudspeaker, live (feature `cpal`).
//!
//! The same loop as the scripted mode ([`crate::guide::run_loop`]); only the source (a
//! cpal capture stream resampled to 16 kHz mono) and the output (a live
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

    use anyhow::{Context, bail};
    use waymark_voice::audio::cpal::{Microphone, MicrophoneOptions};
    use waymark_voice::speech::{AudioOutput, Speaker};

    use crate::config::Config;
    use crate::guide::{self, GuideArgs, Output, Source};

    /// A cpal microphone as a [`Source`]: blocks until `n` samples have arrived.
    struct MicSource {
        mic: Microphone,
        buffer: Vec<i16>,
        /// With no audio for this long the device is taken for gone.
        silent_limit: Duration,
    }

    impl Source for MicSource {
        fn read(&mut self, n: usize) -> anyhow::Result<Option<Vec<i16>>> {
            let mut waited = Instant::now();
            while self.buffer.len() < n {
                match self.mic.recv_timeout(Duration::from_millis(200))? {
                    Some(chunk) => {
                        self.buffer.extend_from_slice(&chunk);
                        waited = Instant::now();
                    }
                    None if waited.elapsed() > self.silent_limit => bail!(
                        "the microphone {} delivered no audio for {:.0} s; is it unplugged \
                         or used by another program?",
                        self.mic.device_name(),
                        self.silent_limit.as_secs_f64()
                    ),
                    None => {}
                }
            }
            Ok(Some(self.buffer.drain(..n).collect()))
        }
    }

    pub(super) fn run(cfg: &Config, args: &GuideArgs) -> anyhow::Result<()> {
        let paced = cfg.voice.audio.paced;
        let mic = Microphone::open_with(
            cfg.voice.audio.input.as_deref(),
            &MicrophoneOptions {
                paced,
                ..MicrophoneOptions::default()
            },
        )
        .context("cannot open the microphone")?;
        let speaker: Box<dyn Speaker> = cfg
            .voice
            .speaker
            .open(&AudioOutput {
                device: cfg.voice.audio.output.clone(),
                paced,
            })
            .context("cannot start speech output")?;
        let recognizer = guide::open_recognizer(cfg)?;
        println!(
            "Listening on {} — say \"take me to room one oh four\" (Ctrl-C to stop).",
            mic.device_name()
        );
        let mut source = MicSource {
            mic,
            buffer: Vec::new(),
            silent_limit: Duration::from_secs(5),
        };
        let r = guide::run_loop(cfg, args, &mut source, recognizer, Output::Live(speaker))?;
        let mut stdout = std::io::stdout().lock();
        for e in &r.entries {
            writeln!(stdout, "{e}")?;
        }
        writeln!(
            stdout,
            "{} after {:.1} s; transcript in {}",
            if r.outcome.arrived {
                "arrived"
            } else {
                "ended"
            },
            r.outcome.duration_s,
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
