//! WAV files in and out (`hound`).
//!
//! [`read`] takes any PCM WAV hound can parse — 8/16/24/32-bit integer or 32-bit float,
//! any number of channels, any rate — and gives mono 16-bit at the file's rate
//! (channels averaged); [`read_16k`] also resamples to 16 kHz. A file that is not WAV, is
//! truncated or is empty is an [`AudioError::Format`] naming the file. [`write()`] writes
//! 16-bit mono through a temporary file and a rename, so a crash never leaves half a file.

use std::path::Path;

use super::{AudioError, Pcm, RATE_HZ};

/// Reads a WAV file as mono 16-bit at its own sample rate.
pub fn read(path: &Path) -> Result<Pcm, AudioError> {
    let format = |reason: String| AudioError::Format {
        path: path.to_path_buf(),
        reason,
    };
    let mut reader = hound::WavReader::open(path).map_err(|e| match e {
        hound::Error::IoError(source) => AudioError::Io {
            path: path.to_path_buf(),
            source,
        },
        other => format(other.to_string()),
    })?;
    let spec = reader.spec();
    if spec.channels == 0 {
        return Err(format("it declares zero channels".to_string()));
    }
    if spec.sample_rate < 4_000 || spec.sample_rate > 384_000 {
        return Err(format(format!(
            "a sample rate of {} Hz is outside 4 kHz–384 kHz",
            spec.sample_rate
        )));
    }
    let channels = usize::from(spec.channels);
    let interleaved: Vec<f32> = match (spec.sample_format, spec.bits_per_sample) {
        (hound::SampleFormat::Float, 32) => reader
            .samples::<f32>()
            .collect::<Result<_, _>>()
            .map_err(|e| format(e.to_string()))?,
        (hound::SampleFormat::Int, bits @ 1..=32) => {
            let scale = 1.0 / (1u64 << (bits - 1)) as f32;
            reader
                .samples::<i32>()
                .map(|s| s.map(|v| v as f32 * scale))
                .collect::<Result<_, _>>()
                .map_err(|e| format(e.to_string()))?
        }
        (f, bits) => {
            return Err(format(format!(
                "{bits}-bit {} samples are not supported (use 16-bit PCM)",
                match f {
                    hound::SampleFormat::Float => "float",
                    hound::SampleFormat::Int => "integer",
                }
            )));
        }
    };
    if interleaved.is_empty() {
        return Err(format("it holds no samples".to_string()));
    }
    let samples = interleaved
        .chunks(channels)
        .map(|frame| {
            let mean = frame.iter().sum::<f32>() / frame.len() as f32;
            (mean * 32768.0).round().clamp(-32768.0, 32767.0) as i16
        })
        .collect();
    Ok(Pcm::new(samples, spec.sample_rate))
}

/// Reads a WAV file as mono 16-bit at 16 kHz, resampling when needed.
pub fn read_16k(path: &Path) -> Result<Pcm, AudioError> {
    let pcm = read(path)?;
    if pcm.sample_rate == RATE_HZ {
        Ok(pcm)
    } else {
        pcm.to_16k()
    }
}

/// Reads headerless little-endian signed 16-bit mono samples (e.g. PocketSphinx's
/// `goforward.raw`) at `sample_rate`.
pub fn read_raw_s16le(path: &Path, sample_rate: u32) -> Result<Pcm, AudioError> {
    let bytes = std::fs::read(path).map_err(|source| AudioError::Io {
        path: path.to_path_buf(),
        source,
    })?;
    if bytes.len() % 2 != 0 {
        return Err(AudioError::Format {
            path: path.to_path_buf(),
            reason: "raw 16-bit audio must have an even number of bytes".to_string(),
        });
    }
    let samples = bytes
        .chunks_exact(2)
        .map(|b| i16::from_le_bytes([b[0], b[1]]))
        .collect();
    Ok(Pcm::new(samples, sample_rate))
}

/// Writes `pcm` as a 16-bit mono WAV file, atomically (temporary file + rename).
pub fn write(path: &Path, pcm: &Pcm) -> Result<(), AudioError> {
    let io = |source: std::io::Error| AudioError::Io {
        path: path.to_path_buf(),
        source,
    };
    let spec = hound::WavSpec {
        channels: 1,
        sample_rate: pcm.sample_rate,
        bits_per_sample: 16,
        sample_format: hound::SampleFormat::Int,
    };
    let mut bytes = std::io::Cursor::new(Vec::with_capacity(44 + 2 * pcm.samples.len()));
    {
        let mut w = hound::WavWriter::new(&mut bytes, spec).map_err(|e| hound_io(path, e))?;
        for &s in &pcm.samples {
            w.write_sample(s).map_err(|e| hound_io(path, e))?;
        }
        w.finalize().map_err(|e| hound_io(path, e))?;
    }
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "audio.wav".to_string());
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    std::fs::write(&tmp, bytes.into_inner()).map_err(io)?;
    std::fs::rename(&tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(&tmp);
        io(e)
    })
}

fn hound_io(path: &Path, e: hound::Error) -> AudioError {
    match e {
        hound::Error::IoError(source) => AudioError::Io {
            path: path.to_path_buf(),
            source,
        },
        other => AudioError::Format {
            path: path.to_path_buf(),
            reason: other.to_string(),
        },
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tone(n: usize, rate: u32) -> Pcm {
        Pcm::new(
            (0..n)
                .map(|i| ((i as f64 * 0.05).sin() * 8000.0) as i16)
                .collect(),
            rate,
        )
    }

    #[test]
    fn round_trip_is_exact() -> Result<(), AudioError> {
        let dir = tempfile::tempdir().map_err(|source| AudioError::Io {
            path: "tempdir".into(),
            source,
        })?;
        let p = dir.path().join("t.wav");
        let pcm = tone(16_000, 16_000);
        write(&p, &pcm)?;
        assert_eq!(read(&p)?, pcm);
        assert_eq!(read_16k(&p)?, pcm);
        Ok(())
    }

    #[test]
    fn stereo_float_and_8_bit_are_converted() -> Result<(), Box<dyn std::error::Error>> {
        let dir = tempfile::tempdir()?;
        let p = dir.path().join("stereo.wav");
        let spec = hound::WavSpec {
            channels: 2,
            sample_rate: 16_000,
            bits_per_sample: 32,
            sample_format: hound::SampleFormat::Float,
        };
        let mut w = hound::WavWriter::create(&p, spec)?;
        for _ in 0..100 {
            w.write_sample(0.5f32)?;
            w.write_sample(0.0f32)?;
        }
        w.finalize()?;
        let pcm = read(&p)?;
        assert_eq!(pcm.samples.len(), 100);
        assert!(pcm.samples.iter().all(|&s| s == 8192));

        let p8 = dir.path().join("u8.wav");
        let spec = hound::WavSpec {
            channels: 1,
            sample_rate: 8_000,
            bits_per_sample: 8,
            sample_format: hound::SampleFormat::Int,
        };
        let mut w = hound::WavWriter::create(&p8, spec)?;
        for i in 0..8000 {
            w.write_sample(if i % 2 == 0 { 64i8 } else { -64 })?;
        }
        w.finalize()?;
        let pcm = read_16k(&p8)?;
        assert_eq!(pcm.sample_rate, 16_000);
        assert!(
            (pcm.duration_s() - 1.0).abs() < 0.01,
            "{}",
            pcm.duration_s()
        );
        Ok(())
    }

    #[test]
    fn garbage_truncated_and_missing_files_are_clear_errors()
    -> Result<(), Box<dyn std::error::Error>> {
        let dir = tempfile::tempdir()?;
        let junk = dir.path().join("junk.wav");
        std::fs::write(&junk, b"this is not a wav file at all, just text")?;
        let e = read(&junk).err().ok_or("junk accepted")?;
        assert!(matches!(e, AudioError::Format { .. }), "{e}");
        assert!(e.to_string().contains("junk.wav"), "{e}");

        let good = dir.path().join("good.wav");
        write(&good, &tone(4000, 16_000))?;
        let bytes = std::fs::read(&good)?;
        let cut = dir.path().join("cut.wav");
        std::fs::write(&cut, &bytes[..30])?;
        assert!(read(&cut).is_err());

        let empty = dir.path().join("empty.wav");
        write(&empty, &Pcm::new(Vec::new(), 16_000))?;
        let e = read(&empty).err().ok_or("empty accepted")?;
        assert!(e.to_string().contains("no samples"), "{e}");

        let e = read(&dir.path().join("absent.wav"))
            .err()
            .ok_or("absent accepted")?;
        assert!(matches!(e, AudioError::Io { .. }), "{e}");
        Ok(())
    }

    #[test]
    fn write_leaves_no_temporary_file_and_fails_cleanly() -> Result<(), Box<dyn std::error::Error>>
    {
        let dir = tempfile::tempdir()?;
        write(&dir.path().join("a.wav"), &tone(100, 16_000))?;
        let names: Vec<_> = std::fs::read_dir(dir.path())?
            .map(|e| e.map(|e| e.file_name()))
            .collect::<Result<_, _>>()?;
        assert_eq!(names.len(), 1);
        let e = write(&dir.path().join("no/such/dir/a.wav"), &tone(10, 16_000));
        assert!(e.is_err());
        Ok(())
    }
}
