//! Sound as samples: [`Pcm`] buffers, WAV files and resampling.
//!
//! Everything the recognizers see is 16 kHz mono signed 16-bit ([`RATE_HZ`]); WAV files
//! of any common format are read and converted ([`wav::read`]), synthesised prompts
//! (22 050 Hz from espeak-ng) are resampled with [`resample::to_rate`]. Pure Rust
//! (`hound`, `rubato`); the live devices sit behind the `cpal` feature.

#[cfg(feature = "cpal")]
pub mod cpal;
pub mod mix;
pub mod resample;
pub mod streaming;
pub mod wav;

/// The sample rate of every recognizer input, Hz.
pub const RATE_HZ: u32 = 16_000;

/// Mono 16-bit audio at a sample rate.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Pcm {
    /// The samples, mono.
    pub samples: Vec<i16>,
    /// Samples per second.
    pub sample_rate: u32,
}

impl Pcm {
    /// A buffer of `samples` at `sample_rate`.
    pub fn new(samples: Vec<i16>, sample_rate: u32) -> Self {
        Self {
            samples,
            sample_rate,
        }
    }

    /// `seconds` of silence.
    pub fn silence(seconds: f64, sample_rate: u32) -> Self {
        let n = (seconds.max(0.0) * f64::from(sample_rate)).round() as usize;
        Self::new(vec![0; n], sample_rate)
    }

    /// Length in seconds.
    pub fn duration_s(&self) -> f64 {
        if self.sample_rate == 0 {
            return 0.0;
        }
        self.samples.len() as f64 / f64::from(self.sample_rate)
    }

    /// Root-mean-square level in `[0, 1]` of full scale.
    pub fn rms(&self) -> f64 {
        rms(&self.samples)
    }

    /// The same audio at [`RATE_HZ`].
    pub fn to_16k(&self) -> Result<Pcm, AudioError> {
        resample::to_rate(self, RATE_HZ)
    }

    /// Appends `other` (same rate) to the end.
    pub fn append(&mut self, other: &Pcm) -> Result<(), AudioError> {
        if other.sample_rate != self.sample_rate && !other.samples.is_empty() {
            return Err(AudioError::RateMismatch {
                expected: self.sample_rate,
                got: other.sample_rate,
            });
        }
        self.samples.extend_from_slice(&other.samples);
        Ok(())
    }
}

/// Root-mean-square level of samples, in `[0, 1]` of full scale (0 when empty).
pub fn rms(samples: &[i16]) -> f64 {
    if samples.is_empty() {
        return 0.0;
    }
    let sum: f64 = samples
        .iter()
        .map(|&s| {
            let v = f64::from(s) / 32768.0;
            v * v
        })
        .sum();
    (sum / samples.len() as f64).sqrt()
}

/// What can go wrong with audio files and buffers.
#[derive(Debug, thiserror::Error)]
pub enum AudioError {
    /// The file could not be opened, read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: std::path::PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The file is not a WAV file we can read.
    #[error("{path}: not a readable WAV file ({reason})")]
    Format {
        /// The file.
        path: std::path::PathBuf,
        /// What is wrong, in words.
        reason: String,
    },
    /// Two buffers of different rates were joined.
    #[error("sample rates differ: expected {expected} Hz, got {got} Hz")]
    RateMismatch {
        /// The rate of the buffer appended to.
        expected: u32,
        /// The rate of the buffer appended.
        got: u32,
    },
    /// The resampler refused.
    #[error("cannot resample {from} Hz to {to} Hz: {reason}")]
    Resample {
        /// Source rate.
        from: u32,
        /// Target rate.
        to: u32,
        /// Why.
        reason: String,
    },
    /// A live audio device (feature `cpal`) was not found, refused to open or start, or
    /// was lost while running (unplugged). The message names the device and lists those
    /// available; reopening the device is the retry.
    #[error("audio device: {0}")]
    Device(String),
}
