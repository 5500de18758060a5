//! Links the native speech libraries of the optional recognizers.
//!
//! - `pocketsphinx`: Debian's libpocketsphinx 0.8 and libsphinxbase, found with
//!   `pkg-config pocketsphinx` (falls back to the plain library names).
//! - `vosk`: libvosk.so is not packaged; `scripts/fetch-vosk.sh DIR` unpacks it from the
//!   PyPI wheel and `VOSK_LIB_DIR=DIR` tells this script where it is (unset: the
//!   default cache `~/.cache/waymark-vosk/0.3.45`, when it holds the library). The directory goes
//!   on the link search path and, as an rpath, into this package's binaries (tests,
//!   benches). `rustc-link-arg` does not reach dependent packages, so `app/build.rs` and
//!   `tests/build.rs` add the rpath for their own binaries.

use std::env;
use std::process::Command;

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    println!("cargo:rerun-if-changed=build/vosk_lib_dir.rs");
    if env::var_os("CARGO_FEATURE_POCKETSPHINX").is_some() {
        link_pocketsphinx();
    }
    println!("cargo::rustc-check-cfg=cfg(waymark_lapack_first)");
    if env::var_os("CARGO_FEATURE_VOSK").is_some() {
        // See src/lapack_first.rs: the system LAPACK and BLAS ahead of libvosk.
        let dirs = [
            "/usr/lib/x86_64-linux-gnu",
            "/usr/lib/aarch64-linux-gnu",
            "/usr/lib64",
            "/usr/lib",
        ];
        if dirs.iter().any(|d| {
            let d = std::path::Path::new(d);
            d.join("liblapack.so.3").exists() && d.join("libblas.so.3").exists()
        }) {
            println!("cargo:rustc-cfg=waymark_lapack_first");
        }
        match vosk_lib_dir() {
            Some(dir) => {
                println!("cargo:rustc-link-search=native={dir}");
                println!("cargo:rustc-link-arg=-Wl,-rpath,{dir}");
            }
            None => {
                eprintln!(
                    "error: the `vosk` feature needs libvosk.so: run `scripts/fetch-vosk.sh` \
                     (it fills ~/.cache/waymark-vosk/0.3.45), or `scripts/fetch-vosk.sh DIR` \
                     and set VOSK_LIB_DIR=DIR"
                );
                std::process::exit(1);
            }
        }
    }
}

fn link_pocketsphinx() {
    let out = Command::new("pkg-config")
        .args(["--libs", "pocketsphinx"])
        .output();
    let flags = match out {
        Ok(o) if o.status.success() => String::from_utf8_lossy(&o.stdout).into_owned(),
        _ => "-lpocketsphinx -lsphinxbase".to_owned(),
    };
    for flag in flags.split_whitespace() {
        if let Some(lib) = flag.strip_prefix("-l") {
            println!("cargo:rustc-link-lib={lib}");
        } else if let Some(dir) = flag.strip_prefix("-L") {
            println!("cargo:rustc-link-search=native={dir}");
        }
    }
}

include!("build/vosk_lib_dir.rs");
