//! Sample-rate conversion (`rubato`'s FFT resampler, delay-trimmed).

use rubato::Resampler;
use rubato::audioadapter_buffers::direct::InterleavedSlice;

use super::{AudioError, Pcm};

/// `pcm` at `rate` Hz. The output length is the input duration at the new rate.
pub fn to_rate(pcm: &Pcm, rate: u32) -> Result<Pcm, AudioError> {
    if pcm.sample_rate == rate || pcm.samples.is_empty() {
        return Ok(Pcm::new(pcm.samples.clone(), rate));
    }
    let err = |reason: String| AudioError::Resample {
        from: pcm.sample_rate,
        to: rate,
        reason,
    };
    let input: Vec<f32> = pcm
        .samples
        .iter()
        .map(|&s| f32::from(s) / 32768.0)
        .collect();
    let mut resampler = rubato::Fft::<f32>::new(
        pcm.sample_rate as usize,
        rate as usize,
        1024,
        1,
        rubato::FixedSync::Both,
    )
    .map_err(|e| err(e.to_string()))?;
    let adapter = InterleavedSlice::new(&input, 1, input.len()).map_err(|e| err(e.to_string()))?;
    let out = resampler
        .process_all(&adapter, input.len(), None)
        .map_err(|e| err(e.to_string()))?
        .take_data();
    let samples = out
        .into_iter()
        .map(|v| (v * 32768.0).round().clamp(-32768.0, 32767.0) as i16)
        .collect();
    Ok(Pcm::new(samples, rate))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn espeak_rate_to_16k_keeps_duration_and_a_tone() -> Result<(), AudioError> {
        let rate = 22_050;
        let samples: Vec<i16> = (0..rate * 2)
            .map(|i| {
                ((i as f64 * 2.0 * std::f64::consts::PI * 440.0 / f64::from(rate)).sin() * 10_000.0)
                    as i16
            })
            .collect();
        let pcm = Pcm::new(samples, rate);
        let out = to_rate(&pcm, 16_000)?;
        assert_eq!(out.sample_rate, 16_000);
        assert!(
            (out.samples.len() as i64 - 32_000).abs() <= 2,
            "{}",
            out.samples.len()
        );
        // Same loudness (a 440 Hz tone passes the filter), measured away from the edges.
        let mid = Pcm::new(out.samples[4000..28000].to_vec(), 16_000);
        assert!(
            (mid.rms() - pcm.rms()).abs() < 0.01,
            "{} vs {}",
            mid.rms(),
            pcm.rms()
        );
        Ok(())
    }

    #[test]
    fn same_rate_and_empty_pass_through() -> Result<(), AudioError> {
        let pcm = Pcm::new(vec![1, 2, 3], 16_000);
        assert_eq!(to_rate(&pcm, 16_000)?, pcm);
        assert!(
            to_rate(&Pcm::new(vec![], 22_050), 16_000)?
                .samples
                .is_empty()
        );
        Ok(())
    }
}
