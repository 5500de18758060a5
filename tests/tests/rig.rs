//! The rig's hardware-in-the-loop simulation (`packaging/rig-sim.toml`): the helmet's
//! own code path — rendered camera frames through the `Camera` trait, the real OpenCV
//! detector and marker tracker, the real serial turret driver talking to the firmware
//! emulator over a pseudo-terminal, PocketSphinx on a WAV, espeak-ng into WAV files —
//! with only the world simulated, paced to real time. A spoken conversation to arrival,
//! and the device faults: the camera stalls mid-walk, the turret's port vanishes and
//! comes back.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use waymark::config::Config;
use waymark::guide::{self, GuideArgs, GuideRun};
use waymark_backends::turret::firmware::Emulator;
use waymark_pipeline::drive::{Entry, Journey};
use waymark_voice::audio;
use waymark_voice::prompt::Prompt;

type R<T = ()> = Result<T, Box<dyn std::error::Error>>;

fn repo(path: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..").join(path)
}

/// The rig-sim configuration, with each `(line, replacement)` of `edits` applied to its
/// text (each line must be there).
fn rig_sim(edits: &[(&str, &str)]) -> R<Config> {
    let mut text = std::fs::read_to_string(repo("packaging/rig-sim.toml"))?;
    for (line, by) in edits {
        if !text.contains(line) {
            return Err(format!("packaging/rig-sim.toml has no line {line:?}").into());
        }
        text = text.replace(line, by);
    }
    Ok(Config::parse(&text)?)
}

/// `waymark guide --config rig-sim --voice wav --input conversation-104.wav` on the demo
/// building, from its default start or `--from`.
fn run(cfg: &Config, dir: &Path, from: Option<&str>) -> R<GuideRun> {
    let mut args = GuideArgs {
        out: dir.to_path_buf(),
        max_time_s: 150.0,
        ..GuideArgs::default()
    };
    args.site.from = from.map(str::to_owned);
    let pcm = audio::wav::read_16k(&repo("tests/fixtures/wav/conversation-104.wav"))?;
    let synth = cfg.voice.speaker.synthesizer()?.open()?;
    Ok(guide::run_wav(cfg, &args, pcm, None, synth)?)
}

fn print(run: &GuideRun) {
    println!("localizer: {}", run.walk.localizer);
    for e in &run.walk.journey.entries {
        println!("{e}");
    }
    println!("{:?}", run.walk.journey.localizer);
}

/// Safety, from the loop's own freshness record: no movement prompt from a stale pose.
fn no_movement_on_a_stale_pose(j: &Journey) {
    for (t, p, fresh) in &j.prompts {
        assert!(
            !p.is_movement() || *fresh,
            "movement prompt at {t:.1} s from a stale pose: {p:?}"
        );
    }
}

/// When `text` was first said (seconds on the run's clock).
fn said_at(j: &Journey, text: &str) -> Option<f64> {
    j.entries.iter().find_map(|e| match e {
        Entry::Said { t_s, text: t, .. } if t.contains(text) => Some(*t_s),
        _ => None,
    })
}

#[test]
fn the_rig_sim_guides_a_spoken_conversation_to_arrival_on_the_rigs_own_code_path() -> R {
    let dir = tempfile::tempdir()?;
    let cfg = rig_sim(&[])?;
    let started = Instant::now();
    let run = run(&cfg, dir.path(), None)?;
    print(&run);
    let j = &run.walk.journey;
    let wall_s = started.elapsed().as_secs_f64();
    println!(
        "{:.1} s on the run's clock in {wall_s:.1} s of wall time",
        j.duration_s
    );
    assert!(j.arrived, "no arrival");
    assert_eq!(j.destination_id.as_deref(), Some("room-104"));
    no_movement_on_a_stale_pose(j);
    // Which backends ran, in the transcript.
    let transcript = std::fs::read_to_string(dir.path().join("transcript.txt"))?;
    assert!(
        transcript.starts_with(
            "localizer: aruco (camera sim 1920×1080, turret serial, emulated firmware on a \
             pseudo-terminal, 15 Hz)"
        ),
        "{transcript}"
    );
    assert!(
        transcript.contains("poses from the detector"),
        "{transcript}"
    );
    // Every pose came from the detector on a rendered frame; the tracker handed over
    // between cuboids along the corridor and re-acquired after the turn.
    let c = j.localizer;
    assert!(c.frames > 100, "{c:?}");
    assert!(
        c.poses * 2 > c.frames,
        "fewer poses than half the frames: {c:?}"
    );
    assert!(c.handovers >= 2, "{c:?}");
    assert_eq!((c.faults, c.stalls), (0, 0), "{c:?}");
    // Paced to the wall clock: the firmware emulator runs in real time.
    assert!(
        wall_s >= 0.9 * j.duration_s,
        "{wall_s:.1} s wall for {:.1} s",
        j.duration_s
    );
    Ok(())
}

#[test]
fn the_camera_stalling_for_3_s_mid_walk_stops_the_wearer_within_1_s_and_guidance_resumes() -> R {
    let dir = tempfile::tempdir()?;
    // From room 101 the walk to room 104 is one straight stretch of the corridor (no
    // corner to lose the marker at): "Go straight, about 5 metres." at about 12 s, arrival
    // at about 17 s without the stall.
    let (from_s, to_s) = (12.5, 15.5);
    let stalls = format!("stalls = [[{from_s}, {to_s}]]");
    let cfg = rig_sim(&[("stalls = []", &stalls)])?;
    let run = run(&cfg, dir.path(), Some("Room 101"))?;
    print(&run);
    let j = &run.walk.journey;
    let stopped = said_at(j, "The camera has stopped. Please stand still.")
        .ok_or("the fault was not said")?;
    assert!(
        (from_s..from_s + 1.0).contains(&stopped),
        "the fault was said at {stopped:.2} s for a stall from {from_s} s"
    );
    let said = run.walk.said();
    assert_eq!(
        said.iter()
            .filter(|s| s.contains("camera has stopped"))
            .count(),
        1,
        "said more than once: {said:?}"
    );
    let back = said_at(j, "Camera working again.").ok_or("the recovery was not said")?;
    assert!(
        back >= to_s,
        "back at {back:.2} s before the stall ended at {to_s} s"
    );
    // Nothing moved the wearer while the camera was away.
    for (t, p, _) in &j.prompts {
        assert!(
            !(p.is_movement() && (stopped..back).contains(t)),
            "movement prompt at {t:.1} s during the camera fault: {p:?}"
        );
    }
    // The fault's words stop the wearer (the walker obeys them as a halt).
    assert!(
        j.prompts.iter().any(|(t, p, _)| *t == stopped
            && matches!(p, Prompt::DeviceStopped { .. })
            && p.motion() == Some(waymark_voice::prompt::Motion::Halt)),
        "the fault prompt is not a stop"
    );
    no_movement_on_a_stale_pose(j);
    assert!(j.arrived, "no arrival after the camera came back");
    assert_eq!((j.localizer.faults, j.localizer.recoveries), (1, 1));
    Ok(())
}

#[test]
fn the_turrets_port_vanishing_and_coming_back_is_said_and_guidance_resumes() -> R {
    let dir = tempfile::tempdir()?;
    // The firmware emulator is the test's; the driver opens it through a link, as it
    // would open a udev name (/dev/waymark-turret) that follows the device.
    let link = dir.path().join("turret");
    let first = Emulator::start()?;
    std::os::unix::fs::symlink(&first.path, &link)?;
    let port = format!("port = \"{}\"", link.display());
    let cfg = rig_sim(&[("emulator = true", &port)])?;
    // From room 101 (one straight stretch, as for the camera): the wearer sets off at about
    // 12 s on the run's clock, which starts about a second after this test's clock.
    let (vanish_s, back_s) = (13.0, 16.0);
    let swapper = {
        let link = link.clone();
        std::thread::Builder::new()
            .name("emulator-swapper".into())
            .spawn(move || -> Result<Emulator, String> {
                let t0 = Instant::now();
                std::thread::sleep(Duration::from_secs_f64(vanish_s));
                first
                    .faults
                    .vanish
                    .store(true, std::sync::atomic::Ordering::SeqCst);
                let trace = first.finish();
                std::thread::sleep(Duration::from_secs_f64(back_s - t0.elapsed().as_secs_f64()));
                let second = Emulator::start().map_err(|e| e.to_string())?;
                std::fs::remove_file(&link).map_err(|e| e.to_string())?;
                std::os::unix::fs::symlink(&second.path, &link).map_err(|e| e.to_string())?;
                println!("emulator swapped after {} messages", trace.messages.len());
                Ok(second)
            })?
    };
    let run = run(&cfg, dir.path(), Some("Room 101"))?;
    print(&run);
    let second = swapper.join().map_err(|_| "the swapper panicked")??;
    let j = &run.walk.journey;
    let stopped = said_at(j, "The camera turret has stopped.").ok_or("the fault was not said")?;
    let back = said_at(j, "Camera turret working again.").ok_or("the recovery was not said")?;
    assert!(stopped < back, "{stopped} {back}");
    for (t, p, _) in &j.prompts {
        assert!(
            !(p.is_movement() && (stopped..back).contains(t)),
            "movement prompt at {t:.1} s during the turret fault: {p:?}"
        );
    }
    no_movement_on_a_stale_pose(j);
    assert!(j.arrived, "no arrival after the turret came back");
    // The second emulator was driven: the tracker's commands reached it.
    let trace = second.finish();
    assert!(
        trace.messages.iter().any(|m| m.contains(',')),
        "{:?}",
        trace.messages
    );
    assert!(
        j.prompts
            .iter()
            .any(|(_, p, _)| matches!(p, Prompt::DeviceStopped { .. })),
        "no fault prompt"
    );
    Ok(())
}

/// `waymark rig check` on the rig-sim: the emulated turret sweeps and reports, the
/// rendered camera sees markers from the demo's start, the speaker says its prompt; a
/// missing turret port fails with what to check, and the other steps still run.
#[test]
fn rig_check_sweeps_the_turret_finds_markers_and_says_what_to_check_when_a_device_is_missing() -> R
{
    use waymark::rig_check::{CheckArgs, Outcome, check};
    use waymark::site::SiteArgs;
    let args = CheckArgs {
        site: SiteArgs::default(),
        record_s: 0.5,
    };
    let text_speaker = ("backend = \"espeak\"", "backend = \"text\"");
    let steps = check(&rig_sim(&[text_speaker])?, &args)?;
    for s in &steps {
        println!("{:?} {}: {:#?}", s.outcome, s.name, s.lines);
    }
    let step = |name: &str| steps.iter().find(|s| s.name == name).ok_or("no step");
    let turret = step("turret")?;
    assert_eq!(turret.outcome, Outcome::Passed);
    assert_eq!(
        turret
            .lines
            .iter()
            .filter(|l| l.contains("reached"))
            .count(),
        4,
        "{:?}",
        turret.lines
    );
    let markers = step("markers")?;
    assert_eq!(markers.outcome, Outcome::Passed, "{:?}", markers.lines);
    assert!(
        markers.lines[0].starts_with("in view: marker "),
        "{:?}",
        markers.lines
    );
    assert_eq!(step("speaker")?.outcome, Outcome::Passed);
    assert_eq!(step("devices")?.outcome, Outcome::Passed);
    // The microphone: this machine may have none; then the step says what to check.
    let mic = step("microphone")?;
    if mic.outcome == Outcome::Failed {
        assert!(
            mic.lines
                .iter()
                .any(|l| l.contains("check [voice.audio] input")),
            "{:?}",
            mic.lines
        );
    }
    // A turret port that is not there.
    let cfg = rig_sim(&[
        text_speaker,
        ("emulator = true", "port = \"/dev/waymark-nonexistent\""),
    ])?;
    let steps = check(&cfg, &args)?;
    let step = |name: &str| steps.iter().find(|s| s.name == name).ok_or("no step");
    let turret = step("turret")?;
    assert_eq!(turret.outcome, Outcome::Failed);
    assert!(
        turret
            .lines
            .iter()
            .any(|l| l.contains("/dev/waymark-nonexistent")
                && l.contains("check [localizer.turret]")),
        "{:?}",
        turret.lines
    );
    let devices = step("devices")?;
    assert_eq!(devices.outcome, Outcome::Failed);
    assert!(
        devices
            .lines
            .iter()
            .any(|l| l.contains("the turret's port /dev/waymark-nonexistent is not there")),
        "{:?}",
        devices.lines
    );
    // The other steps still ran.
    assert_eq!(step("markers")?.outcome, Outcome::Passed);
    Ok(())
}
