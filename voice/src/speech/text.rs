//! A [`Speaker`] that writes each prompt as a line of text (always built).
//!
//! For consoles, logs of scripted runs and tests: the line goes to a [`Write`] (stdout by
//! default) at once, and [`Speaker::is_speaking`] stays true for as long as the prompt
//! would take to say at the configured rate, so the dialog and the prompt queue see the
//! same timing as with a real voice.

use std::io::Write;
use std::time::Instant;

use super::{SpeakError, Speaker};

/// A clock in seconds since some fixed start.
pub type Clock = Box<dyn FnMut() -> f64 + Send>;

/// Seconds it takes to say `text` at `rate_wpm`: words at the rate, plus a short pause
/// after each sentence and clause (`.`, `?`, `!`, `,`, `;`, `:`).
pub fn estimate_duration_s(text: &str, rate_wpm: u32) -> f64 {
    let words = text.split_whitespace().count();
    if words == 0 {
        return 0.0;
    }
    let pauses = text
        .chars()
        .filter(|c| matches!(c, '.' | '?' | '!' | ',' | ';' | ':'))
        .count();
    let rate = f64::from(rate_wpm.max(1));
    words as f64 * 60.0 / rate + pauses as f64 * 0.15
}

/// Speaks by writing lines; "speaking" for the estimated time of each line.
pub struct TextSpeaker {
    out: Box<dyn Write + Send>,
    rate_wpm: u32,
    clock: Clock,
    until_s: Option<f64>,
}

impl std::fmt::Debug for TextSpeaker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TextSpeaker")
            .field("rate_wpm", &self.rate_wpm)
            .field("until_s", &self.until_s)
            .finish_non_exhaustive()
    }
}

impl TextSpeaker {
    /// Writes to stdout, timed by the wall clock.
    pub fn stdout(rate_wpm: u32) -> Self {
        let start = Instant::now();
        Self::new(
            Box::new(std::io::stdout()),
            rate_wpm,
            Box::new(move || start.elapsed().as_secs_f64()),
        )
    }

    /// Writes to `out`, timed by `clock` (seconds; a test passes a mock).
    pub fn new(out: Box<dyn Write + Send>, rate_wpm: u32, clock: Clock) -> Self {
        Self {
            out,
            rate_wpm: rate_wpm.max(1),
            clock,
            until_s: None,
        }
    }
}

impl Speaker for TextSpeaker {
    fn name(&self) -> &str {
        "text"
    }

    fn speak(&mut self, text: &str) -> Result<(), SpeakError> {
        let now = (self.clock)();
        writeln!(self.out, "{text}")
            .and_then(|()| self.out.flush())
            .map_err(|e| SpeakError::Speak {
                backend: "text",
                reason: "cannot write the prompt".to_owned(),
                source: Some(Box::new(e)),
            })?;
        self.until_s = Some(now + estimate_duration_s(text, self.rate_wpm));
        Ok(())
    }

    fn is_speaking(&mut self) -> bool {
        match self.until_s {
            Some(until) if (self.clock)() < until => true,
            Some(_) => {
                self.until_s = None;
                false
            }
            None => false,
        }
    }

    fn stop(&mut self) -> Result<(), SpeakError> {
        self.until_s = None;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::{Arc, Mutex};

    #[derive(Clone, Default)]
    struct Shared(Arc<Mutex<Vec<u8>>>);
    impl Write for Shared {
        fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
            self.0.lock().unwrap().extend_from_slice(b);
            Ok(b.len())
        }
        fn flush(&mut self) -> std::io::Result<()> {
            Ok(())
        }
    }

    fn mock() -> (TextSpeaker, Shared, Arc<Mutex<f64>>) {
        let out = Shared::default();
        let t = Arc::new(Mutex::new(0.0));
        let tc = t.clone();
        let s = TextSpeaker::new(
            Box::new(out.clone()),
            120,
            Box::new(move || *tc.lock().unwrap()),
        );
        (s, out, t)
    }

    #[test]
    fn speaks_for_the_estimated_time() {
        let (mut s, out, t) = mock();
        assert!(!s.is_speaking());
        s.speak("Turn slowly left.").unwrap(); // 3 words at 2 words/s + one pause
        assert_eq!(
            String::from_utf8(out.0.lock().unwrap().clone()).unwrap(),
            "Turn slowly left.\n"
        );
        *t.lock().unwrap() = 1.6;
        assert!(s.is_speaking());
        *t.lock().unwrap() = 1.7;
        assert!(!s.is_speaking());
    }

    #[test]
    fn stop_and_a_new_prompt_restart_the_timing() {
        let (mut s, out, t) = mock();
        s.speak("Room 104. Shall I take you there? Say yes or no.")
            .unwrap();
        *t.lock().unwrap() = 1.0;
        assert!(s.is_speaking());
        s.stop().unwrap();
        assert!(!s.is_speaking());
        s.speak("Stop.").unwrap();
        assert!(s.is_speaking());
        *t.lock().unwrap() = 2.0;
        assert!(!s.is_speaking());
        assert_eq!(
            out.0
                .lock()
                .unwrap()
                .iter()
                .filter(|&&b| b == b'\n')
                .count(),
            2
        );
    }

    #[test]
    fn estimate_scales_with_rate() {
        let text = "Room 104. Shall I take you there? Say yes or no.";
        assert!(estimate_duration_s(text, 320) < estimate_duration_s(text, 160));
        assert_eq!(estimate_duration_s("   ", 160), 0.0);
    }
}
