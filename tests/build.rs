//! Puts libvosk.so's directory into this package's binaries as an rpath.
//!
//! `waymark-voice/build.rs` links libvosk.so from `VOSK_LIB_DIR` (see
//! `scripts/fetch-vosk.sh`), but `rustc-link-arg` applies only to the package that emits
//! it, so each package with binaries that may link vosk repeats the search path and the
//! rpath here. Decision: act whenever libvosk's directory is known (`VOSK_LIB_DIR`, else the
//! default cache when it holds the library), whatever the features
//! (an unused rpath is harmless, and this package's `vosk` feature may only forward to
//! `waymark-voice/vosk`); do nothing otherwise. A vosk build without `VOSK_LIB_DIR` is
//! stopped by `waymark-voice/build.rs` with the fix to apply.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=../voice/build/vosk_lib_dir.rs");
    if let Some(dir) = vosk_lib_dir() {
        println!("cargo:rustc-link-search=native={dir}");
        println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
    }
}

include!("../voice/build/vosk_lib_dir.rs");
