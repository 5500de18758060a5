//! What the front-ends share around the pipelines: atomic file writes and a terminal
//! progress bar for [`Progress`].

use std::io::Write as _;
use std::path::Path;
use std::time::Duration;

use anyhow::Context;
use waymark_pipeline::prepare::{Progress, Stage};

/// Writes bytes to a file atomically: temp file beside it, fsync, rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    use std::io::Write;
    let tmp = path.with_extension("tmp");
    let result = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.with_context(|| format!("cannot write {}", path.display()))
}

/// A terminal progress bar (indicatif) showing the stage and the fraction done; hidden
/// when `quiet`.
pub struct Bar(indicatif::ProgressBar);

/// Steps of the bar: the fraction done in thousandths.
const BAR_STEPS: u64 = 1000;

impl Bar {
    /// A bar, or a hidden one.
    pub fn new(quiet: bool) -> Self {
        if quiet {
            return Self(indicatif::ProgressBar::hidden());
        }
        let pb = indicatif::ProgressBar::new(BAR_STEPS);
        pb.set_style(
            indicatif::ProgressStyle::with_template("{spinner} {percent:>3}% {msg} ({elapsed})")
                .unwrap_or_else(|_| indicatif::ProgressStyle::default_spinner()),
        );
        pb.enable_steady_tick(Duration::from_millis(120));
        Self(pb)
    }

    /// Shows a message of the front-end's own (reading the map).
    pub fn message(&self, text: &'static str) {
        self.0.set_message(text);
    }

    /// Clears the bar.
    pub fn finish(&self) {
        self.0.finish_and_clear();
    }
}

impl Progress for Bar {
    fn stage(&mut self, stage: Stage, fraction: f64) {
        self.0
            .set_position((fraction.clamp(0.0, 1.0) * BAR_STEPS as f64) as u64);
        self.0.set_message(stage.label());
    }
}

impl Drop for Bar {
    fn drop(&mut self) {
        self.0.finish_and_clear();
    }
}

/// Writes a line to standard output, returning the error instead of panicking (a closed
/// pipe, `waymark … | head`, is an error `main` treats as the end of output).
pub fn write_stdout(args: std::fmt::Arguments<'_>) -> std::io::Result<()> {
    let mut out = std::io::stdout().lock();
    out.write_fmt(args)?;
    out.write_all(b"\n")
}

/// `println!` that returns the error (see [`write_stdout`]); use with `?`.
#[macro_export]
macro_rules! outln {
    () => {
        $crate::files::write_stdout(format_args!(""))
    };
    ($($arg:tt)*) => {
        $crate::files::write_stdout(format_args!($($arg)*))
    };
}

/// True when `err` is, or was caused by, a closed standard output (a reader that went
/// away): the end of output, not a failure.
pub fn is_broken_pipe(err: &anyhow::Error) -> bool {
    err.chain().any(|e| {
        e.downcast_ref::<std::io::Error>()
            .is_some_and(|io| io.kind() == std::io::ErrorKind::BrokenPipe)
    })
}
