//! The conformance suite every [`Recognizer`] backend must pass (public with the
//! `testing` feature, so that a recognizer in another crate runs the same checks).

#![cfg(any(test, feature = "testing"))]

use super::{Heard, Recognizer};

/// One utterance of the suite: 16 kHz mono audio and what it must be heard as (`None`:
/// it must be rejected — silence, or speech outside the grammar).
#[derive(Clone, Copy, Debug)]
pub struct Utterance<'a> {
    /// The audio.
    pub pcm: &'a [i16],
    /// The transcript it must give, or `None` for a rejection.
    pub expected: Option<&'a str>,
}

/// Checks the contract of [`Recognizer`] on `utterances`, each heard three times:
/// 1. whole ([`Recognizer::recognize`]): the expected transcript with a confidence in
///    `(0, 1]`, or rejected (confidence 0);
/// 2. fed in pieces of 0.1 s between `begin` and `end`: the same verdict (accepted
///    with the same transcript, or rejected);
/// 3. after an utterance abandoned half-way (`begin`, half the audio, then `begin`
///    again): the same verdict again, so nothing leaks between
///    utterances.
///
/// (A recognizer of typed lines hears its next line at each `end`: give it each
/// expected line three times.) Returns what was heard whole. Panics (it is a test) with
/// a message naming the utterance that broke the contract.
pub fn recognizer_conformance(r: &mut dyn Recognizer, utterances: &[Utterance<'_>]) -> Vec<Heard> {
    assert!(!r.name().is_empty(), "a recognizer needs a name");
    let mut heard_whole = Vec::with_capacity(utterances.len());
    for (i, u) in utterances.iter().enumerate() {
        let whole = r
            .recognize(u.pcm)
            .unwrap_or_else(|e| panic!("utterance {i}: recognize failed: {e}"));
        check(i, "whole", &whole, u.expected);

        r.begin()
            .unwrap_or_else(|e| panic!("utterance {i}: begin failed: {e}"));
        for piece in u.pcm.chunks(1600) {
            r.feed(piece)
                .unwrap_or_else(|e| panic!("utterance {i}: feed failed: {e}"));
        }
        let pieces = r
            .end()
            .unwrap_or_else(|e| panic!("utterance {i}: end failed: {e}"));
        check(i, "in pieces", &pieces, u.expected);
        assert_eq!(
            verdict(&pieces),
            verdict(&whole),
            "utterance {i}: fed in pieces it was heard differently"
        );

        r.begin()
            .unwrap_or_else(|e| panic!("utterance {i}: begin failed: {e}"));
        r.feed(&u.pcm[..u.pcm.len() / 2])
            .unwrap_or_else(|e| panic!("utterance {i}: feed failed: {e}"));
        let again = r
            .recognize(u.pcm)
            .unwrap_or_else(|e| panic!("utterance {i}: recognize after an abandoned one: {e}"));
        check(i, "after an abandoned utterance", &again, u.expected);
        assert_eq!(
            verdict(&again),
            verdict(&whole),
            "utterance {i}: an abandoned utterance changed what was heard"
        );
        heard_whole.push(whole);
    }
    heard_whole
}

/// What the dialog acts on: the transcript of an accepted utterance, nothing of a
/// rejected one (whose best guess may differ from one hearing to the next).
fn verdict(heard: &Heard) -> Option<&str> {
    (!heard.rejected()).then_some(heard.text.as_str())
}

fn check(i: usize, how: &str, heard: &Heard, expected: Option<&str>) {
    assert!(
        (0.0..=1.0).contains(&heard.confidence),
        "utterance {i} ({how}): confidence {}",
        heard.confidence
    );
    match expected {
        Some(text) => {
            assert!(
                !heard.rejected(),
                "utterance {i} ({how}): {text:?} was rejected ({heard:?})"
            );
            assert_eq!(heard.text, text, "utterance {i} ({how})");
        }
        None => assert!(
            heard.rejected(),
            "utterance {i} ({how}): should be rejected, heard {heard:?}"
        ),
    }
}
