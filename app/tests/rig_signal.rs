//! SIGTERM to the rig mid-walk: the prompt playing is cut, the turret is parked (the
//! firmware emulator, which the test owns, sees the driver's `R;`), and the process
//! exits 0 within 2 s. The rig is the hardware-in-the-loop simulation of
//! `packaging/rig-sim.toml` with its turret on the test's emulator.
#![cfg(all(feature = "opencv", feature = "pocketsphinx", feature = "espeak"))]

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use waymark_backends::turret::firmware::Emulator;

type R = Result<(), Box<dyn std::error::Error>>;

#[test]
fn sigterm_mid_walk_parks_the_turret_and_exits_0_within_2_s() -> R {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile::tempdir()?;
    let emulator = Emulator::start()?;
    let rig_sim = std::fs::read_to_string(root.join("packaging/rig-sim.toml"))?;
    assert!(rig_sim.contains("emulator = true"));
    let config = dir.path().join("rig.toml");
    std::fs::write(
        &config,
        rig_sim.replace("emulator = true", &format!("port = \"{}\"", emulator.path)),
    )?;
    let out = dir.path().join("guide-out");
    let mut child = Command::new(env!("CARGO_BIN_EXE_waymark"))
        .arg("--config")
        .arg(&config)
        .args(["guide", "--voice", "wav", "--input"])
        .arg(root.join("tests/fixtures/wav/conversation-104.wav"))
        .arg("--out")
        .arg(&out)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()?;
    // The conversation is over by about 12 s; at 20 s the wearer is walking.
    std::thread::sleep(Duration::from_secs(20));
    assert!(child.try_wait()?.is_none(), "the rig ended by itself");
    let sent = Instant::now();
    let kill = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()?;
    assert!(kill.success());
    let status = loop {
        if let Some(status) = child.try_wait()? {
            break status;
        }
        assert!(
            sent.elapsed() < Duration::from_secs(5),
            "still running 5 s after SIGTERM"
        );
        std::thread::sleep(Duration::from_millis(10));
    };
    let took = sent.elapsed();
    let output = child.wait_with_output()?;
    let stdout = String::from_utf8_lossy(&output.stdout);
    println!("{stdout}\n{}", String::from_utf8_lossy(&output.stderr));
    println!("exited {took:?} after SIGTERM");
    assert!(status.success(), "exit {status:?}");
    assert!(took < Duration::from_secs(2), "{took:?}");
    assert!(stdout.contains("interrupted after"), "{stdout}");
    let transcript = std::fs::read_to_string(out.join("transcript.txt"))?;
    assert!(
        transcript.contains("interrupted: speech cut, turret parked"),
        "{transcript}"
    );
    // The driver's park command reached the firmware, after the tracking commands.
    let trace = emulator.finish();
    let last_target = trace.messages.iter().rposition(|m| m.contains(','));
    let park = trace.messages.iter().rposition(|m| m == "R");
    assert!(
        matches!((last_target, park), (Some(t), Some(p)) if p > t),
        "no park after the last target: {:?}",
        &trace.messages[trace.messages.len().saturating_sub(5)..]
    );
    Ok(())
}
