//! Hearing a recording as the wearable hears it: the endpointer finds the utterances, the
//! recognizer decodes each, and the dialog says what it would make of it — act, ask or
//! refuse, and which intent. `waymark listen` prints this for rig bring-up, and the
//! speech evaluation scores with it, so both see exactly what `guide` would.

use std::time::Instant;

use waymark_voice::asr::{AsrError, Recognizer};
use waymark_voice::dialog::{Decision, Dialog, Interpretation};
use waymark_voice::intent::Intent;
use waymark_voice::vad::{Endpointer, VadConfig, VadEvent};

/// One utterance of a recording and what became of it.
#[derive(Clone, Debug, PartialEq)]
pub struct Utterance {
    /// Where the endpointer found it: start and end of speech, seconds into the file.
    pub speech_s: (f64, f64),
    /// The recognizer's words (empty when it found nothing in the grammar).
    pub heard: String,
    /// The recognizer's confidence, 0–1.
    pub confidence: f32,
    /// The dialog's reading of it.
    pub interpretation: Interpretation,
    /// Wall time of the recognizer's final step (after the end of speech), milliseconds.
    pub decode_ms: f64,
}

impl Utterance {
    /// True when the dialog acts on it.
    pub fn accepted(&self) -> bool {
        self.interpretation.decision == Decision::Act
    }

    /// The intent it acts on or asks about; `None` when refused.
    pub fn intent(&self) -> Option<&Intent> {
        match self.interpretation.decision {
            Decision::Act | Decision::Ask => Some(&self.interpretation.intent),
            Decision::Reject(_) => None,
        }
    }
}

/// Finds and decodes every utterance of `pcm` (16 kHz mono), and interprets each as
/// `dialog` would. The recognizer keeps its state between calls (as it does between
/// the utterances of one conversation).
pub fn listen(
    pcm: &[i16],
    vad: &VadConfig,
    recognizer: &mut dyn Recognizer,
    dialog: &Dialog,
) -> Result<Vec<Utterance>, AsrError> {
    let mut endpointer = Endpointer::new(vad.clone(), waymark_voice::audio::RATE_HZ);
    let mut out = Vec::new();
    let mut in_utterance = false;
    let mut events = Vec::new();
    for chunk in pcm.chunks(1600) {
        events.extend(endpointer.push(chunk));
        handle(&mut events, &mut in_utterance, recognizer, dialog, &mut out)?;
    }
    events.extend(endpointer.flush());
    handle(&mut events, &mut in_utterance, recognizer, dialog, &mut out)?;
    Ok(out)
}

fn handle(
    events: &mut Vec<VadEvent>,
    in_utterance: &mut bool,
    recognizer: &mut dyn Recognizer,
    dialog: &Dialog,
    out: &mut Vec<Utterance>,
) -> Result<(), AsrError> {
    for ev in events.drain(..) {
        match ev {
            VadEvent::Started { .. } => {
                recognizer.begin()?;
                *in_utterance = true;
            }
            VadEvent::Audio(a) => {
                if *in_utterance {
                    recognizer.feed(&a)?;
                }
            }
            VadEvent::Discarded => {
                if *in_utterance {
                    recognizer.end()?;
                }
                *in_utterance = false;
            }
            VadEvent::Ended {
                start_s,
                speech_end_s,
                ..
            } => {
                *in_utterance = false;
                let t0 = Instant::now();
                let heard = recognizer.end()?;
                let decode_ms = t0.elapsed().as_secs_f64() * 1e3;
                let interpretation = dialog.interpret(&heard.text, heard.confidence);
                out.push(Utterance {
                    speech_s: (start_s, speech_end_s),
                    heard: heard.text,
                    confidence: heard.confidence,
                    interpretation,
                    decode_ms,
                });
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use waymark_voice::asr::text::TextRecognizer;
    use waymark_voice::dialog::DialogConfig;

    /// Silence, a 0.5 s burst at 1.0 s, silence: one utterance at the burst, interpreted
    /// by the dialog (here "yes", accepted; a typed blank line, refused).
    #[test]
    fn each_utterance_is_found_decoded_and_interpreted() {
        let dialog = Dialog::new(Vec::new(), DialogConfig::default());
        let mut pcm = vec![0i16; 16000];
        pcm.extend((0..8000).map(|i| ((i as f64 * 0.2).sin() * 8000.0) as i16));
        pcm.extend(vec![0i16; 16000]);
        let mut r = TextRecognizer::from_lines(["yes", ""]);
        let got = listen(&pcm, &VadConfig::default(), &mut r, &dialog).unwrap();
        assert_eq!(got.len(), 1);
        let u = &got[0];
        assert!((u.speech_s.0 - 0.75).abs() < 0.05 && (u.speech_s.1 - 1.5).abs() < 0.05);
        assert_eq!((u.heard.as_str(), u.accepted()), ("yes", true));
        assert_eq!(u.intent(), Some(&Intent::Yes));
        let got = listen(&pcm, &VadConfig::default(), &mut r, &dialog).unwrap();
        assert!(!got[0].accepted() && got[0].intent().is_none());
        assert!(
            listen(&vec![0; 16000], &VadConfig::default(), &mut r, &dialog)
                .unwrap()
                .is_empty()
        );
    }
}
