//! Keeps the system LAPACK and BLAS ahead of libvosk.so in every binary that links Vosk.
//!
//! libvosk.so (the PyPI wheel) exports OpenBLAS's BLAS and part of LAPACK (`dgemm_`,
//! `dlamch_`, `dgetrf_` …). Listed before OpenCV's libraries, it would take over calls
//! that Debian's liblapack makes into BLAS and its own helpers, and OpenCV's
//! `calibrateCamera` then computes NaN ("On entry to DLASCL parameter number 4 had an
//! illegal value"). A reference to one LAPACK function from this crate's own code makes
//! the linker record liblapack as needed *here*, which is before `-lvosk` on the command
//! line, so the dynamic linker finds LAPACK's own routines in liblapack first. BLAS is
//! left to libvosk's OpenBLAS (liblapack's BLAS calls go there too; that is the
//! standard Fortran interface), so that Vosk keeps its fast matrix products.
//! Nothing is ever called; the functions are only named. Compiled only when the build
//! finds Debian's liblapack.so.3 and libblas.so.3 (`build.rs` sets `waymark_lapack_first`;
//! OpenCV depends on them, so a machine with OpenCV has them).
#![allow(unsafe_code)]

#[link(name = "liblapack.so.3", kind = "dylib", modifiers = "+verbatim")]
unsafe extern "C" {
    fn dlamch_(cmach: *const u8) -> f64;
}

/// The function, named so that the linker keeps the library (see the module docs).
#[used]
static NAMED: unsafe extern "C" fn(*const u8) -> f64 = dlamch_;
