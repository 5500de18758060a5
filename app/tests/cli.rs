//! The `waymark` binary as a person runs it: output into a pipe that closes early, and a
//! configuration file with a mistake.

use std::io::Read as _;
use std::process::{Command, Stdio};

type R = Result<(), Box<dyn std::error::Error>>;

/// `waymark … | head -1`: the reader goes away after one line; waymark ends quietly
/// with success instead of panicking about a broken pipe.
#[test]
fn output_into_a_pipe_that_closes_early_is_not_a_panic() -> R {
    for args in [&["config", "--print-default"][..], &["demo", "--out"][..]] {
        let dir = tempfile::tempdir()?;
        let mut cmd = Command::new(env!("CARGO_BIN_EXE_waymark"));
        cmd.args(args);
        if args[0] == "demo" {
            cmd.arg(dir.path());
        }
        let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn()?;
        let mut out = child.stdout.take().ok_or("no stdout")?;
        let mut first = [0u8; 16];
        out.read_exact(&mut first)?;
        drop(out); // the reader is gone
        let mut err = String::new();
        child
            .stderr
            .take()
            .ok_or("no stderr")?
            .read_to_string(&mut err)?;
        let status = child.wait()?;
        assert!(!err.contains("panicked"), "{args:?}: {err}");
        assert!(status.success(), "{args:?}: {status} {err}");
    }
    Ok(())
}

/// A misspelt key in the configuration names the key and the valid ones, and nothing runs.
#[test]
fn a_misspelt_configuration_key_is_named_with_the_valid_ones() -> R {
    let dir = tempfile::tempdir()?;
    let cfg = dir.path().join("waymark.toml");
    std::fs::write(&cfg, "[dialog]\nstale_after = 0.2\n")?;
    let out = Command::new(env!("CARGO_BIN_EXE_waymark"))
        .arg("--config")
        .arg(&cfg)
        .args(["demo", "--out"])
        .arg(dir.path().join("out"))
        .output()?;
    assert!(!out.status.success());
    let err = String::from_utf8(out.stderr)?;
    assert!(
        err.contains("unknown field `stale_after`, expected one of `stale_after_s`"),
        "{err}"
    );
    assert!(err.contains("waymark.toml"), "{err}");
    assert!(!dir.path().join("out").exists());
    Ok(())
}
