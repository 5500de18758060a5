//! `waymark guide --voice wav`: spoken conversations to arrival, closed loop.
//!
//! The wearer's side is audio (the committed fixture `conversation-104.wav`, or
//! sentences synthesised here by espeak-ng); the recognizer is PocketSphinx with the
//! dialog's grammar; every prompt is synthesised to a WAV and recognised back with a
//! grammar of the prompts' own sentences.

use std::path::{Path, PathBuf};

use waymark::config::Config;
use waymark::guide::{self, GuideArgs};
use waymark_backends::sim::building::demo_building;
use waymark_maps::pose::position;
use waymark_pipeline::drive::Entry;
use waymark_voice::asr::grammar::Grammar;
use waymark_voice::asr::{Recognizer, RecognizerConfig};
use waymark_voice::audio::{self, Pcm, RATE_HZ};
use waymark_voice::prompt::Prompt;
use waymark_voice::speech::{Synthesizer, SynthesizerConfig, VoiceSettings};

type R<T = ()> = Result<T, Box<dyn std::error::Error>>;

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures/wav")
        .join(name)
}

fn recognizer() -> R<Box<dyn Recognizer>> {
    let grammar = Grammar::for_dialog(&demo_building().destinations);
    Ok(RecognizerConfig::default().open(&grammar)?)
}

fn synthesizer() -> R<Box<dyn Synthesizer>> {
    Ok(SynthesizerConfig::default().open()?)
}

/// The wearer's voice: sentences (or pauses, as `"@SECONDS"`) synthesised by espeak-ng
/// at 16 kHz, in the voice of `conversation-104.wav` (en-us, 160 words per minute).
fn wearer(parts: &[&str]) -> R<Pcm> {
    let mut synth = SynthesizerConfig::Espeak(VoiceSettings {
        voice: "en-us".to_string(),
        rate_wpm: 160,
        ..VoiceSettings::default()
    })
    .open()?;
    let mut pcm = Pcm::silence(0.5, RATE_HZ);
    for p in parts {
        if let Some(s) = p.strip_prefix('@') {
            pcm.append(&Pcm::silence(s.parse()?, RATE_HZ))?;
        } else {
            pcm.append(&synth.synthesize(p)?.to_16k()?)?;
        }
    }
    Ok(pcm)
}

fn run(input: Pcm, dir: &Path) -> R<guide::GuideRun> {
    let cfg = Config::default();
    let args = GuideArgs {
        out: dir.to_path_buf(),
        ..GuideArgs::default()
    };
    Ok(guide::run_wav(
        &cfg,
        &args,
        input,
        Some(recognizer()?),
        synthesizer()?,
    )?)
}

fn heard(run: &guide::GuideRun) -> Vec<(String, bool)> {
    run.walk
        .journey
        .entries
        .iter()
        .filter_map(|e| match e {
            Entry::Heard { said, .. } => Some((said.heard.text.clone(), said.heard.rejected())),
            _ => None,
        })
        .collect()
}

fn said(run: &guide::GuideRun) -> Vec<String> {
    run.walk.said().iter().map(|s| s.to_string()).collect()
}

fn print(run: &guide::GuideRun) {
    for e in &run.walk.journey.entries {
        println!("{e}");
    }
}

fn words(s: &str) -> String {
    s.to_lowercase()
        .chars()
        .map(|c| {
            if c.is_alphanumeric() || c == '\'' {
                c
            } else {
                ' '
            }
        })
        .collect::<String>()
        .split_whitespace()
        .collect::<Vec<_>>()
        .join(" ")
}

#[test]
fn a_spoken_conversation_ends_in_arrival_and_every_prompt_is_recognised_back() -> R {
    let dir = tempfile::tempdir()?;
    let input = audio::wav::read_16k(&fixture("conversation-104.wav"))?;
    let run = run(input, dir.path())?;
    print(&run);
    let j = &run.walk.journey;
    assert!(j.arrived, "no arrival");
    assert_eq!(j.destination_id.as_deref(), Some("room-104"));
    let h = heard(&run);
    assert!(
        h.iter()
            .any(|(t, r)| !r && t == "take me to room one oh four"),
        "{h:?}"
    );
    assert!(h.iter().any(|(t, r)| !r && t == "yes"), "{h:?}");
    // Safety: no movement prompt was given from a stale pose.
    for (t, p, fresh) in &j.prompts {
        assert!(
            !p.is_movement() || *fresh,
            "movement prompt at {t:.1} s from a stale pose: {p:?}"
        );
    }
    // The transcript and every prompt file are on disk.
    let transcript = std::fs::read_to_string(dir.path().join("transcript.txt"))?;
    assert!(transcript.contains("You have arrived"), "{transcript}");
    assert!(dir.path().join("guide.png").exists());

    // Closed loop: recognise each prompt WAV with a grammar of all the prompts said.
    let mut sentences: Vec<String> = run.prompt_files.iter().map(|(_, s)| words(s)).collect();
    sentences.sort();
    sentences.dedup();
    let grammar = Grammar::for_sentences(&sentences);
    let mut rec = RecognizerConfig::default().open(&grammar)?;
    let mut wrong = Vec::new();
    for (path, spoken) in &run.prompt_files {
        let pcm = audio::wav::read_16k(path)?;
        let back = rec.recognize(&pcm.samples)?;
        if words(&back.text) != words(spoken) {
            wrong.push(format!(
                "{}: said {spoken:?}, heard {:?}",
                path.display(),
                back.text
            ));
        }
    }
    println!(
        "{} prompt files, {} recognised back exactly",
        run.prompt_files.len(),
        run.prompt_files.len() - wrong.len()
    );
    // PocketSphinx, not the prompts, is the weak link here: with both "two" and "ten
    // metres" among the sentences it sometimes hears one for the other. Nine in ten
    // exactly is the bar; every miss is printed.
    println!("{wrong:#?}");
    assert!(
        wrong.len() * 10 <= run.prompt_files.len(),
        "{} of {} prompts not recognised back: {wrong:#?}",
        wrong.len(),
        run.prompt_files.len()
    );
    for l in &j.latencies {
        println!(
            "reply latency {:.0} ms (endpoint {:.0} + compute {:.1})",
            l.total_ms(),
            l.endpoint_ms,
            l.compute_ms
        );
    }
    assert!(!j.latencies.is_empty());
    Ok(())
}

#[test]
fn speech_outside_the_grammar_is_rejected_and_answered_calmly() -> R {
    let dir = tempfile::tempdir()?;
    let input = wearer(&[
        "call my daughter",
        "@2.5",
        "take me to room one oh four",
        "@3.5",
        "yes",
        "@2",
    ])?;
    let run = run(input, dir.path())?;
    print(&run);
    let h = heard(&run);
    assert!(h.first().is_some_and(|(_, rejected)| *rejected), "{h:?}");
    let s = said(&run);
    assert!(s.iter().any(|t| t.contains("didn't catch that")), "{s:?}");
    // After the rejection the conversation goes on: every later utterance is heard and
    // answered, and a refusal is never said twice in a row (misses escalate to an offer
    // of what to say, then to help). Not asserted: arriving, or which later utterance is
    // accepted. What PocketSphinx makes of the synthesized "take me to room one oh four"
    // varies with where the endpointer cuts it ("no", "where is water", nothing, in runs
    // on 2026-12-21), so arrival tests the recogniser's luck, not the rejection; the
    // conversation tests above check arrival.
    assert!(h.len() >= 3, "{h:?}");
    // (An understood utterance between two misses starts the count again.)
    assert!(
        !s.windows(2)
            .any(|w| w[0] == w[1] && w[0].contains("catch that")),
        "the same refusal twice in a row: {s:?}"
    );
    Ok(())
}

/// Pieces of the committed fixtures: `(file, from_s, to_s)`, or a pause.
enum Piece {
    Cut(&'static str, f64, f64),
    Pause(f64),
}

fn from_fixtures(pieces: &[Piece]) -> R<Pcm> {
    let mut pcm = Pcm::silence(0.3, RATE_HZ);
    for p in pieces {
        match p {
            Piece::Cut(name, from, to) => {
                let f = audio::wav::read_16k(&fixture(name))?;
                let a = ((from * f64::from(RATE_HZ)) as usize).min(f.samples.len());
                let b = ((to * f64::from(RATE_HZ)) as usize).min(f.samples.len());
                pcm.append(&Pcm::new(f.samples[a..b].to_vec(), RATE_HZ))?;
            }
            Piece::Pause(s) => pcm.append(&Pcm::silence(*s, RATE_HZ))?,
        }
    }
    Ok(pcm)
}

/// Barge-in and cancel, each checked so that the test fails without the behaviour: the
/// question that "yes" is said over is the one cut, while "yes" is being spoken; and
/// "cancel" — said well before the walk could arrive, with time enough left to arrive —
/// is answered "Guidance cancelled.", after which the wearer is never told to move and
/// stands still, never arriving. (The review found the earlier version passing without
/// cancel: its time limit ended the walk first, and its text check matched "…or
/// cancel." in another prompt.)
#[test]
fn yes_said_over_the_question_cuts_it_off_and_cancel_ends_guidance() -> R {
    let dir = tempfile::tempdir()?;
    // "take me to room one oh four", then "yes" 0.9 s into the question (which lasts
    // about 3 s), then "cancel" while walking. The pieces are cut from the fixtures.
    let input = from_fixtures(&[
        Piece::Cut("conversation-104.wav", 0.0, 2.1),
        Piece::Pause(0.9),
        Piece::Cut("conversation-104.wav", 5.4, 6.6),
        Piece::Pause(6.0),
        Piece::Cut("en-us-190-cancel-pink.wav", 0.0, 10.0),
        Piece::Pause(3.0),
    ])?;
    let cfg = Config::default();
    // Without "cancel" this walk arrives after about 46 s; leave far more.
    let args = GuideArgs {
        out: dir.path().to_path_buf(),
        max_time_s: 120.0,
        ..GuideArgs::default()
    };
    // The default recognizer: "cancel" has a threshold of its own (on the average over
    // the utterance), which this "cancel" in pink noise passes; "yes" is on the
    // worst-word rule, and this "yes" passes it.
    let run = guide::run_wav(&cfg, &args, input, None, synthesizer()?)?;
    print(&run);
    let j = &run.walk.journey;
    // Barge-in: the confirmation question is cut while "yes" is being said.
    let yes = j
        .entries
        .iter()
        .find_map(|e| match e {
            Entry::Heard { t_s, said } if said.heard.text == "yes" => Some((*t_s, said.speech_s)),
            _ => None,
        })
        .ok_or("\"yes\" not heard")?;
    let (yes_start, yes_end) = yes.1.ok_or("no speech times")?;
    let cut = j
        .entries
        .iter()
        .find_map(|e| match e {
            Entry::Cut { t_s, text, .. } => Some((*t_s, text.clone())),
            _ => None,
        })
        .ok_or("no barge-in")?;
    assert!(
        cut.1.contains("Shall I take you there"),
        "the cut prompt was {:?}",
        cut.1
    );
    assert!(
        cut.0 >= yes_start && cut.0 <= yes.0 + 0.05 && cut.0 >= yes_end - 1.0,
        "cut at {:.2} s, yes spoken {yes_start:.2}–{yes_end:.2} s, decided {:.2} s",
        cut.0,
        yes.0
    );
    // Cancel: heard, answered, and nothing but standing still afterwards.
    let cancel_s = j
        .entries
        .iter()
        .find_map(|e| match e {
            Entry::Heard { t_s, said } if said.heard.text == "cancel" => Some(*t_s),
            _ => None,
        })
        .ok_or("\"cancel\" not heard")?;
    let answered = j
        .prompts
        .iter()
        .find(|(t, p, _)| *t >= cancel_s && *p == Prompt::Cancelled)
        .ok_or("\"Guidance cancelled.\" was never said after \"cancel\"")?;
    assert!(
        answered.0 - cancel_s < 1.5,
        "answered {:.2} s late",
        answered.0 - cancel_s
    );
    let moved_after: Vec<_> = j
        .prompts
        .iter()
        .filter(|(t, p, _)| *t > cancel_s && p.is_movement())
        .collect();
    assert!(
        moved_after.is_empty(),
        "told to move after cancel: {moved_after:?}"
    );
    assert!(!j.arrived, "arrived although cancelled");
    // The walker stood still from shortly after the answer to the end (the run goes on
    // to its time limit: nothing else was said).
    assert!(
        j.duration_s > answered.0 + 10.0,
        "the run ended right after cancel"
    );
    let at = |t: f64| {
        let i = ((t / j.duration_s) * (j.track.len() - 1) as f64).round() as usize;
        position(&j.track[i.min(j.track.len() - 1)])
    };
    let d = (at(j.duration_s) - at(answered.0 + 1.0)).norm();
    assert!(d < 0.05, "walked {d:.2} m after cancel");
    Ok(())
}

/// A building that is not the demo, end to end: the Willow Garage office prepared from
/// its ROS map and destinations file, then a spoken conversation ("take me to the
/// kitchen" … "yes") guides the simulated wearer there. The recognizer's grammar is the
/// bundle's (the demo's has no kitchen), opened as `waymark guide` opens it.
#[test]
fn a_spoken_conversation_guides_through_a_real_building_to_a_named_place() -> R {
    let Some(bundle) = crate::sites::willow_bundle() else {
        return Ok(());
    };
    let dir = tempfile::tempdir()?;
    let cfg = Config::default();
    let mut args = GuideArgs {
        out: dir.path().to_path_buf(),
        ..GuideArgs::default()
    };
    args.site.bundle = Some(bundle.to_path_buf());
    args.site.from = Some("Reception".into());
    let input = audio::wav::read_16k(&fixture("conversation-willow-kitchen.wav"))?;
    let run = guide::run_wav(&cfg, &args, input, None, synthesizer()?)?;
    print(&run);
    let h = heard(&run);
    assert!(
        h.iter().any(|(t, r)| !r && t == "take me to the kitchen"),
        "{h:?}"
    );
    let j = &run.walk.journey;
    assert!(j.arrived, "no arrival");
    assert_eq!(j.destination_id.as_deref(), Some("kitchen"));
    let s = said(&run);
    assert!(
        s.last()
            .is_some_and(|t| t.starts_with("You have arrived at the kitchen")),
        "{s:?}"
    );
    for (t, p, fresh) in &j.prompts {
        assert!(
            !p.is_movement() || *fresh,
            "{p:?} at {t:.1} s on a stale pose"
        );
    }
    Ok(())
}

#[test]
fn a_file_that_is_not_a_wav_is_a_clear_error_and_writes_nothing() -> R {
    let dir = tempfile::tempdir()?;
    let junk = dir.path().join("junk.wav");
    std::fs::write(&junk, b"RIFF....not really")?;
    let out = dir.path().join("out");
    let args = GuideArgs {
        input: Some(junk.clone()),
        out: out.clone(),
        ..GuideArgs::default()
    };
    let err = guide::run(&Config::default(), &args)
        .err()
        .ok_or("junk accepted")?;
    let msg = format!("{err:#}");
    assert!(msg.contains("junk.wav"), "{msg}");
    assert!(!out.exists(), "output written for a bad input");
    Ok(())
}

/// The WAV as a microphone that is lost from `lost.0` to `lost.1` seconds of its own
/// clock (reads fail, reopening fails until the end of the window; the wearer's words
/// meanwhile are gone, as they would be).
struct FlakyMic {
    pcm: Pcm,
    cursor: usize,
    lost: (f64, f64),
    reopens: std::rc::Rc<std::cell::Cell<u32>>,
}

impl FlakyMic {
    fn t_s(&self) -> f64 {
        self.cursor as f64 / f64::from(RATE_HZ)
    }
}

impl waymark_pipeline::drive::AudioSource for FlakyMic {
    fn read(
        &mut self,
        n: usize,
    ) -> Result<Option<Vec<i16>>, Box<dyn std::error::Error + Send + Sync>> {
        if (self.lost.0..self.lost.1).contains(&self.t_s()) {
            return Err("the microphone was unplugged".into());
        }
        let s = &self.pcm.samples;
        let mut c = s[self.cursor.min(s.len())..(self.cursor + n).min(s.len())].to_vec();
        c.resize(n, 0);
        self.cursor += n;
        Ok(Some(c))
    }

    fn reopen(&mut self) -> Option<Result<(), Box<dyn std::error::Error + Send + Sync>>> {
        self.reopens.set(self.reopens.get() + 1);
        Some(if self.t_s() < self.lost.1 {
            Err("no such device".into())
        } else {
            Ok(())
        })
    }

    fn idle(&mut self, n: usize) {
        self.cursor += n;
    }
}

/// The prompt WAVs, on a loudspeaker that is lost from `lost.0` to `lost.1` seconds.
struct FlakySpeaker {
    inner: guide::FileMouth,
    lost: (f64, f64),
}

impl waymark_pipeline::drive::Mouth for FlakySpeaker {
    fn start(
        &mut self,
        now_s: f64,
        u: &waymark_pipeline::session::Utterance,
    ) -> Result<waymark_pipeline::drive::Started, waymark_pipeline::drive::DriveError> {
        if self.lost(now_s) {
            return Err(waymark_pipeline::drive::DriveError::MouthLost(
                "unplugged".into(),
            ));
        }
        self.inner.start(now_s, u)
    }

    fn stop(&mut self, now_s: f64) -> Result<(), waymark_pipeline::drive::DriveError> {
        self.inner.stop(now_s)
    }

    fn speaking(&mut self, now_s: f64) -> bool {
        !self.lost(now_s) && self.inner.speaking(now_s)
    }

    fn lost(&mut self, now_s: f64) -> bool {
        (self.lost.0..self.lost.1).contains(&now_s)
    }
}

/// Prompts said (not dropped) between `a` and `b` seconds.
fn said_between(j: &waymark_pipeline::drive::Journey, a: f64, b: f64) -> Vec<&Prompt> {
    j.prompts
        .iter()
        .filter(|(t, _, _)| (a..b).contains(t))
        .map(|(_, p, _)| p)
        .collect()
}

#[test]
fn a_lost_microphone_or_loudspeaker_holds_guidance_and_it_resumes_when_back() -> R {
    use waymark_voice::prompt::Device;
    let pcm = audio::wav::read_16k(&fixture("conversation-104.wav"))?;
    let dir = tempfile::tempdir()?;
    let cfg = Config::default();
    let args = GuideArgs {
        out: dir.path().to_path_buf(),
        ..GuideArgs::default()
    };
    let (mic_lost, speaker_lost) = ((14.0, 17.0), (24.0, 27.0));
    let reopens = std::rc::Rc::new(std::cell::Cell::new(0));
    let source = FlakyMic {
        pcm,
        cursor: 0,
        lost: mic_lost,
        reopens: reopens.clone(),
    };
    let mut mouth = FlakySpeaker {
        inner: guide::FileMouth::new(synthesizer()?, dir.path().to_path_buf()),
        lost: speaker_lost,
    };
    let walk = guide::walk_with_audio(
        &cfg,
        &args,
        Box::new(source),
        Some(recognizer()?),
        &mut mouth,
    )?;
    let j = &walk.journey;
    for e in &j.entries {
        println!("{e}");
    }
    // Guidance was under way when each device went.
    let moving_before = |t: f64| {
        j.prompts
            .iter()
            .any(|(at, p, _)| *at < t && matches!(p, Prompt::GoStraight { .. }))
    };
    assert!(moving_before(mic_lost.0), "not guiding when the mic went");
    // The microphone: said once, at once; nothing about moving until it is back (its
    // reopening is tried every second, not every step).
    let stopped = |d: Device| {
        j.prompts
            .iter()
            .filter(|(_, p, _)| *p == Prompt::DeviceStopped { device: d })
            .map(|(t, _, _)| *t)
            .collect::<Vec<_>>()
    };
    let mic = stopped(Device::Microphone);
    assert_eq!(mic.len(), 1, "{mic:?}");
    assert!(mic[0] - mic_lost.0 < 0.1, "said at {}", mic[0]);
    let back = j
        .prompts
        .iter()
        .find(|(_, p, _)| {
            *p == Prompt::DeviceWorking {
                device: Device::Microphone,
            }
        })
        .map(|(t, _, _)| *t)
        .ok_or("never said the microphone works again")?;
    assert!(
        (mic_lost.1..mic_lost.1 + 1.1).contains(&back),
        "back at {back}"
    );
    let during: Vec<_> = said_between(j, mic[0] + 0.01, back)
        .into_iter()
        .filter(|p| {
            p.motion()
                .is_some_and(|m| m != waymark_voice::prompt::Motion::Halt)
        })
        .collect();
    assert!(during.is_empty(), "movement while deaf: {during:?}");
    assert!(
        (3..=6).contains(&reopens.get()),
        "{} reopen attempts",
        reopens.get()
    );
    // The loudspeaker: nothing is said while it is gone (its own "stopped" prompt is
    // dropped, unheard); "Sound working again." is the first thing heard after.
    assert!(stopped(Device::Speaker).is_empty());
    assert!(j.entries.iter().any(|e| matches!(e,
        Entry::Dropped { t_s, reason, .. } if *reason == "the loudspeaker is lost"
            && (speaker_lost.0..speaker_lost.1).contains(t_s))));
    assert!(said_between(j, speaker_lost.0, speaker_lost.1).is_empty());
    let after = said_between(j, speaker_lost.1, f64::INFINITY);
    assert_eq!(
        after.first(),
        Some(&&Prompt::DeviceWorking {
            device: Device::Speaker
        }),
        "{after:?}"
    );
    assert!(j.arrived, "no arrival");
    // No movement prompt on a stale pose, faults or not.
    assert!(j.prompts.iter().all(|(_, p, fresh)| p.motion().is_none()
        || p.motion() == Some(waymark_voice::prompt::Motion::Halt)
        || *fresh));
    Ok(())
}
