//! Puts libvosk.so's directory into this package's binaries (its test binaries too) as an rpath.
//!
//! `waymark-voice/build.rs` links libvosk.so from `VOSK_LIB_DIR` (see
//! `scripts/fetch-vosk.sh`), but `rustc-link-arg` applies only to the package that emits
//! it, so each package with binaries that may link vosk repeats the search path and the
//! rpath here. Decision: act whenever `VOSK_LIB_DIR` is set, whatever the features
//! (an unused rpath is harmless, and this package's `vosk` feature may only forward to
//! `waymark-voice/vosk`); do nothing otherwise. A vosk build without `VOSK_LIB_DIR` is
//! stopped by `waymark-voice/build.rs` with the fix to apply.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-env-changed=VOSK_LIB_DIR");
    if let Ok(dir) = std::env::var("VOSK_LIB_DIR")
        && !dir.is_empty()
    {
        println!("cargo:rustc-link-search=native={dir}");
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
}
