// libvosk.so's directory, for the build scripts of every package whose binaries may link
// Vosk (`voice/build.rs`, `app/build.rs`, `tests/build.rs` include this file).

/// libvosk.so's directory: `VOSK_LIB_DIR`, else the cache `scripts/test.sh` fills
/// (`~/.cache/waymark-vosk/0.3.45`) when it holds the library, so that a plain `cargo
/// build --features full` works after the README's test command has run.
fn vosk_lib_dir() -> Option<String> {
    println!("cargo:rerun-if-env-changed=VOSK_LIB_DIR");
    println!("cargo:rerun-if-env-changed=HOME");
    match std::env::var("VOSK_LIB_DIR") {
        Ok(dir) if !dir.is_empty() => Some(dir),
        _ => {
            let home = std::env::var("HOME").ok()?;
            let dir = format!("{home}/.cache/waymark-vosk/0.3.45");
            std::path::Path::new(&dir)
                .join("libvosk.so")
                .exists()
                .then_some(dir)
        }
    }
}
