//! Speech in noise, as in a corridor: a sentence with the noise running before, during
//! and after it, at a signal-to-noise ratio measured over the speech.
//!
//! Used by `waymark listen --noise … --snr …` and the evaluation tests, so that every
//! condition of the evaluation set is made the same way from its clean sentence and a
//! noise bed (`scripts/make-eval-set.sh`), in memory and repeatably.

/// Frame length for the level measurement (10 ms at 16 kHz).
const FRAME: usize = 160;

/// Frames more than this far (dB) below the loudest frame are pauses, not speech.
const ACTIVE_RANGE_DB: f64 = 30.0;

/// The RMS level (of full scale) of the speech in `samples`: over the frames within
/// 30 dB of the loudest, so that the silence around a sentence and its pauses do not
/// lower it (as ITU-T P.56's active speech level does, more simply). 0 for silence.
pub fn active_rms(samples: &[i16]) -> f64 {
    let levels: Vec<f64> = samples
        .chunks(FRAME)
        .map(|c| c.iter().map(|&s| f64::from(s).powi(2)).sum::<f64>() / c.len() as f64)
        .collect();
    let peak = levels.iter().copied().fold(0.0, f64::max);
    if peak <= 0.0 {
        return 0.0;
    }
    let floor = peak * 10f64.powf(-ACTIVE_RANGE_DB / 10.0);
    let active: Vec<f64> = levels.into_iter().filter(|&l| l >= floor).collect();
    (active.iter().sum::<f64>() / active.len() as f64).sqrt() / 32768.0
}

/// How a sentence is placed in noise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mix {
    /// Signal-to-noise ratio, dB, of the speech's active level over the noise's RMS;
    /// `None` for clean speech (silence around it).
    pub snr_db: Option<f64>,
    /// Noise (or silence) before the speech, samples.
    pub lead: usize,
    /// Noise (or silence) after the speech, samples.
    pub tail: usize,
    /// Where in the noise bed to start, samples (wraps around).
    pub offset: usize,
}

/// `speech` with `lead` samples before and `tail` after, and `noise` (looped from
/// `offset`) added under the whole at `snr_db`. Saturates instead of wrapping. An empty
/// or silent `noise` or speech gives the padded speech unchanged.
pub fn in_noise(speech: &[i16], noise: &[i16], mix: Mix) -> Vec<i16> {
    let n = mix.lead + speech.len() + mix.tail;
    let mut out = vec![0f64; n];
    for (o, &s) in out[mix.lead..].iter_mut().zip(speech) {
        *o = f64::from(s);
    }
    if let Some(snr) = mix.snr_db
        && !noise.is_empty()
    {
        let noise_rms = super::rms(noise);
        let speech_rms = active_rms(speech);
        if noise_rms > 0.0 && speech_rms > 0.0 {
            let gain = speech_rms / noise_rms * 10f64.powf(-snr / 20.0);
            for (i, o) in out.iter_mut().enumerate() {
                *o += gain * f64::from(noise[(mix.offset + i) % noise.len()]);
            }
        }
    }
    out.into_iter()
        .map(|v| v.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tone(n: usize, amp: f64) -> Vec<i16> {
        (0..n)
            .map(|i| (amp * (i as f64 * 0.3).sin()) as i16)
            .collect()
    }

    #[test]
    fn the_snr_is_measured_over_the_speech_not_the_pauses() {
        // A tone with a long pause in the middle: the active level is the tone's.
        let mut speech = tone(8000, 10000.0);
        speech.extend(vec![0; 16000]);
        speech.extend(tone(8000, 10000.0));
        let active = active_rms(&speech);
        assert!(
            (active - 10000.0 / 2f64.sqrt() / 32768.0).abs() < 1e-3,
            "{active}"
        );
        let noise: Vec<i16> = (0..5000)
            .map(|i| if i % 2 == 0 { 1000 } else { -1000 })
            .collect();
        let mix = Mix {
            snr_db: Some(10.0),
            lead: 16000,
            tail: 8000,
            offset: 7,
        };
        let out = in_noise(&speech, &noise, mix);
        assert_eq!(out.len(), 16000 + speech.len() + 8000);
        // The lead is noise only, at the speech's active level − 10 dB.
        let lead_rms = super::super::rms(&out[..16000]);
        let want = active * 10f64.powf(-0.5);
        assert!((lead_rms / want - 1.0).abs() < 0.01, "{lead_rms} vs {want}");
    }

    #[test]
    fn clean_is_padded_with_silence() {
        let speech = tone(100, 5000.0);
        let mix = Mix {
            snr_db: None,
            lead: 10,
            tail: 5,
            offset: 0,
        };
        let out = in_noise(&speech, &[1, 2, 3], mix);
        assert_eq!(&out[..10], &[0; 10]);
        assert_eq!(&out[10..110], &speech[..]);
        assert_eq!(&out[110..], &[0; 5]);
    }
}
