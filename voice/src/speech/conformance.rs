//! The conformance suites every [`Synthesizer`] and [`Speaker`] backend must pass
//! (public with the `testing` feature, so that a backend in another crate runs the same
//! checks).

#![cfg(any(test, feature = "testing"))]

use std::time::Duration;

use super::{Speaker, Synthesizer};

/// Checks the contract of [`Synthesizer`]: a name; a short prompt renders as audible,
/// mono samples at a sample rate between 8 and 48 kHz, lasting 0.3–5 s; a prompt three
/// times as long lasts longer by at least half; the same text renders alike (within
/// 10 %); empty text is no panic (an error, or under half a second).
///
/// Panics (it is a test) with a message naming what broke the contract.
pub fn synthesizer_conformance(s: &mut dyn Synthesizer) {
    assert!(!s.name().is_empty(), "a synthesizer needs a name");
    let short = "Turn slowly left.";
    let long = "Turn slowly left. Go straight for ten metres. Room 104 is on your right.";
    let a = s
        .synthesize(short)
        .unwrap_or_else(|e| panic!("synthesizing {short:?} failed: {e}"));
    assert!(
        (8_000..=48_000).contains(&a.sample_rate),
        "sample rate {} Hz",
        a.sample_rate
    );
    let d = a.duration_s();
    assert!((0.3..=5.0).contains(&d), "{short:?} lasts {d} s");
    assert!(
        a.rms() > 0.01,
        "{short:?} is nearly silent (RMS {})",
        a.rms()
    );
    let b = s
        .synthesize(long)
        .unwrap_or_else(|e| panic!("synthesizing {long:?} failed: {e}"));
    assert!(
        b.duration_s() > 1.5 * d,
        "a prompt three times as long lasts {} s against {d} s",
        b.duration_s()
    );
    let again = s
        .synthesize(short)
        .unwrap_or_else(|e| panic!("synthesizing {short:?} again failed: {e}"));
    assert!(
        (again.duration_s() - d).abs() <= 0.1 * d,
        "the same text lasted {d} s, then {} s",
        again.duration_s()
    );
    if let Ok(empty) = s.synthesize("") {
        assert!(
            empty.duration_s() < 0.5,
            "empty text lasts {} s",
            empty.duration_s()
        );
    }
}

/// Checks the contract of [`Speaker`]: a name; silent before anything is said; `speak`
/// returns at once and the speaker is speaking soon after; `stop` silences it within
/// `stop_within`; a second prompt cuts off the first; a prompt runs to its end on its
/// own within `limit`. `pass(dt)` lets `dt` of the speaker's time go by (sleeps for a
/// real speaker, advances a mock clock).
///
/// Panics (it is a test) with a message naming what broke the contract.
pub fn speaker_conformance(
    s: &mut dyn Speaker,
    pass: &mut dyn FnMut(Duration),
    stop_within: Duration,
    limit: Duration,
) {
    assert!(!s.name().is_empty(), "a speaker needs a name");
    assert!(!s.is_speaking(), "speaking before anything was said");
    let speaking_soon = |s: &mut dyn Speaker, pass: &mut dyn FnMut(Duration)| {
        let mut waited = Duration::ZERO;
        while !s.is_speaking() {
            assert!(waited < limit, "not speaking {waited:?} after speak");
            pass(Duration::from_millis(10));
            waited += Duration::from_millis(10);
        }
        waited
    };
    let long = "Go straight for ten metres, then turn slowly left. Room 104 is on your right.";
    s.speak(long)
        .unwrap_or_else(|e| panic!("speak failed: {e}"));
    speaking_soon(s, pass);
    s.stop().unwrap_or_else(|e| panic!("stop failed: {e}"));
    let mut waited = Duration::ZERO;
    while s.is_speaking() {
        assert!(
            waited <= stop_within,
            "still speaking {waited:?} after stop"
        );
        pass(Duration::from_millis(5));
        waited += Duration::from_millis(5);
    }
    // A second prompt cuts off the first: the short one ends long before the long one
    // would have.
    s.speak(long)
        .unwrap_or_else(|e| panic!("speak failed: {e}"));
    speaking_soon(s, pass);
    s.speak("Stop.")
        .unwrap_or_else(|e| panic!("speak failed: {e}"));
    let mut waited = speaking_soon(s, pass);
    while s.is_speaking() {
        assert!(waited < limit, "\"Stop.\" still speaking after {waited:?}");
        pass(Duration::from_millis(10));
        waited += Duration::from_millis(10);
    }
    let short_took = waited;
    s.speak(long)
        .unwrap_or_else(|e| panic!("speak failed: {e}"));
    let mut waited = speaking_soon(s, pass);
    while s.is_speaking() {
        assert!(
            waited < limit,
            "the long prompt still speaking after {waited:?}"
        );
        pass(Duration::from_millis(10));
        waited += Duration::from_millis(10);
    }
    assert!(
        short_took < waited,
        "\"Stop.\" after a cut-off prompt took {short_took:?}, the long prompt alone {waited:?}"
    );
}
