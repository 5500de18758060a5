//! Streaming sample-rate conversion for live audio: samples go in as the device delivers
//! them, in blocks of any size, and come out at the new rate with no block constraints.
//!
//! A windowed-sinc interpolator (Blackman window, 24 zero crossings each side, cut-off
//! at 90 % of the lower Nyquist frequency) with a precomputed polyphase table: exact phases
//! for rational ratios with up to [`MAX_PHASES`] phases (every common rate pair), the
//! nearest of [`MAX_PHASES`] phases otherwise. Output sample `k` is the input signal at time
//! `k / to_hz`, so there is no delay to trim; the cost is a look-ahead of 27 periods of
//! the lower rate (1.7 ms when one side is 16 kHz). Silence is assumed before the first
//! sample. For whole buffers, [`super::resample::to_rate`] is the one to use.

/// Most phases of the polyphase table.
pub const MAX_PHASES: usize = 1024;

/// Zero crossings of the sinc on each side of the centre.
const ZERO_CROSSINGS: f64 = 24.0;

/// Cut-off as a fraction of the lower of the two Nyquist frequencies.
const ROLLOFF: f64 = 0.9;

/// A rate converter that keeps state between blocks.
#[derive(Clone, Debug)]
pub struct StreamResampler {
    from_hz: u32,
    to_hz: u32,
    /// Output step in input periods is `down / up` (the reduced ratio `from / to`).
    up: u64,
    down: u64,
    /// Taps each side of the centre.
    half: usize,
    /// Rows of `2 * half` taps; row `r` is for the fractional position `r / rows_minus_one`.
    table: Vec<f32>,
    /// Rows minus one: the fractional-position denominator of the table.
    phases: usize,
    /// Input not yet consumed, starting `half - 1` samples before the current position.
    buf: Vec<f32>,
    /// Index in `buf` of the integer part of the current output time.
    pos: usize,
    /// Fractional part of the current output time, in units of `1 / up`.
    frac: u64,
}

impl StreamResampler {
    /// A converter from `from_hz` to `to_hz`; equal rates pass samples through unchanged.
    ///
    /// Rates of 0 are treated as 1 Hz (cpal never reports them).
    pub fn new(from_hz: u32, to_hz: u32) -> Self {
        let (from, to) = (u64::from(from_hz.max(1)), u64::from(to_hz.max(1)));
        let g = gcd(from, to);
        let (down, up) = (from / g, to / g);
        // Cut-off in cycles per input period.
        let cutoff = 0.5 * ROLLOFF * (to as f64 / from as f64).min(1.0);
        let half = (ZERO_CROSSINGS / (2.0 * cutoff)).ceil() as usize;
        let phases = (up as usize).min(MAX_PHASES);
        let mut table = Vec::with_capacity((phases + 1) * 2 * half);
        for row in 0..=phases {
            let frac = row as f64 / phases as f64;
            let start = table.len();
            for k in 0..2 * half {
                // Offset of tap k from the output time, in input periods.
                let x = (k as f64 - half as f64 + 1.0) - frac;
                table.push(kernel(x, cutoff, half as f64) as f32);
            }
            // Unity gain at DC for every phase.
            let sum: f32 = table[start..].iter().sum();
            if sum.abs() > f32::EPSILON {
                table[start..].iter_mut().for_each(|t| *t /= sum);
            }
        }
        Self {
            from_hz,
            to_hz,
            up,
            down,
            half,
            table,
            phases,
            buf: vec![0.0; half.saturating_sub(1)],
            pos: half.saturating_sub(1),
            frac: 0,
        }
    }

    /// The input rate, Hz.
    pub fn from_hz(&self) -> u32 {
        self.from_hz
    }

    /// The output rate, Hz.
    pub fn to_hz(&self) -> u32 {
        self.to_hz
    }

    /// Converts the next block of input, appending the output samples to `out`.
    pub fn process(&mut self, input: &[f32], out: &mut Vec<f32>) {
        if self.from_hz == self.to_hz {
            out.extend_from_slice(input);
            return;
        }
        self.buf.extend_from_slice(input);
        let taps = 2 * self.half;
        while self.pos + self.half < self.buf.len() {
            let row = if self.phases as u64 == self.up {
                self.frac as usize
            } else {
                ((self.frac * self.phases as u64 + self.up / 2) / self.up) as usize
            };
            let coeffs = &self.table[row * taps..(row + 1) * taps];
            let first = self.pos + 1 - self.half;
            let window = &self.buf[first..first + taps];
            let y: f32 = coeffs.iter().zip(window).map(|(c, x)| c * x).sum();
            out.push(y);
            self.frac += self.down;
            self.pos += (self.frac / self.up) as usize;
            self.frac %= self.up;
        }
        // Keep only what the next outputs can reach.
        let keep_from = (self.pos + 1).saturating_sub(self.half).min(self.buf.len());
        self.buf.drain(..keep_from);
        self.pos -= keep_from;
    }

    /// Feeds silence until every output sample whose time lies within the input so far has
    /// been produced, then returns to the start state.
    pub fn flush(&mut self, out: &mut Vec<f32>) {
        if self.from_hz != self.to_hz {
            let pending = self.buf.len().saturating_sub(self.pos);
            let before = out.len();
            self.process(&vec![0.0; self.half + 1], out);
            // Outputs past the end of the input are not wanted.
            let wanted =
                (pending as u64 * self.up).saturating_sub(self.frac) as f64 / self.down as f64;
            out.truncate(before + wanted.ceil() as usize);
        }
        *self = Self::new(self.from_hz, self.to_hz);
    }
}

/// Windowed sinc at `x` input periods from the centre.
fn kernel(x: f64, cutoff: f64, half: f64) -> f64 {
    let w = x / half;
    if w.abs() >= 1.0 {
        return 0.0;
    }
    let arg = 2.0 * cutoff * x;
    let sinc = if arg.abs() < 1e-12 {
        1.0
    } else {
        (std::f64::consts::PI * arg).sin() / (std::f64::consts::PI * arg)
    };
    let pw = std::f64::consts::PI * w;
    let blackman = 0.42 + 0.5 * pw.cos() + 0.08 * (2.0 * pw).cos();
    2.0 * cutoff * sinc * blackman
}

fn gcd(mut a: u64, mut b: u64) -> u64 {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a.max(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A speech-band test signal: two tones and a 200 Hz → 3.5 kHz chirp, faded in.
    fn signal(t: f64) -> f64 {
        use std::f64::consts::PI;
        let fade = (t / 0.02).min(1.0);
        let chirp = (2.0 * PI * (200.0 * t + 0.5 * 3300.0 * t * t)).sin();
        fade * (0.3 * (2.0 * PI * 440.0 * t).sin()
            + 0.2 * (2.0 * PI * 2500.0 * t).sin()
            + 0.3 * chirp)
    }

    /// Converts one second of `signal` in odd-sized blocks and returns the error against the
    /// signal evaluated at the output times, in dB relative to the signal.
    fn error_db(from: u32, to: u32) -> f64 {
        let input: Vec<f32> = (0..from)
            .map(|i| signal(f64::from(i) / f64::from(from)) as f32)
            .collect();
        let mut rs = StreamResampler::new(from, to);
        let mut out = Vec::new();
        for block in input.chunks(317) {
            rs.process(block, &mut out);
        }
        rs.flush(&mut out);
        assert!(
            (out.len() as i64 - i64::from(to)).abs() <= 1,
            "{from}→{to}: {} samples",
            out.len()
        );
        // Away from the end, where the input stops abruptly.
        let n = (to as usize) * 9 / 10;
        let (mut err, mut sig) = (0.0, 0.0);
        for (k, &y) in out.iter().take(n).enumerate() {
            let want = signal(k as f64 / f64::from(to));
            err += (f64::from(y) - want).powi(2);
            sig += want * want;
        }
        10.0 * (err / sig).log10()
    }

    #[test]
    fn common_rates_convert_speech_band_cleanly() {
        for (from, to) in [
            (44_100, 16_000),
            (48_000, 16_000),
            (22_050, 16_000),
            (8_000, 16_000),
            (16_000, 48_000),
            (32_000, 16_000),
        ] {
            let db = error_db(from, to);
            eprintln!("{from} → {to} Hz: error {db:.1} dB");
            assert!(db < -80.0, "{from}→{to}: {db:.1} dB");
        }
    }

    #[test]
    fn odd_rates_use_the_nearest_phase() {
        // gcd(44_101, 16_000) = 1: 16 000 phases, the table keeps 1024.
        let db = error_db(44_101, 16_000);
        eprintln!("44101 → 16000 Hz: error {db:.1} dB");
        assert!(db < -75.0, "{db:.1} dB");
    }

    #[test]
    fn equal_rates_pass_through() {
        let mut rs = StreamResampler::new(16_000, 16_000);
        let mut out = Vec::new();
        rs.process(&[0.5, -0.25], &mut out);
        rs.flush(&mut out);
        assert_eq!(out, vec![0.5, -0.25]);
    }

    #[test]
    fn output_keeps_pace_with_input() {
        let mut rs = StreamResampler::new(48_000, 16_000);
        let mut out = Vec::new();
        for _ in 0..100 {
            rs.process(&[0.0; 480], &mut out);
        }
        // 48 000 in → 16 000 out, less the look-ahead (80 input samples, 1.7 ms).
        assert!(out.len() <= 16_000 && out.len() >= 15_970, "{}", out.len());
    }
}
