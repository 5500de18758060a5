//! Typed input instead of speech, for development and tests.
//!
//! [`TextRecognizer`] ignores the audio it is fed; each [`Recognizer::end`] reads the
//! next line of its source and returns it, normalised, with confidence 1. A blank line
//! is heard as nothing (rejected, confidence 0); the end of the input is an
//! [`AsrError::Decode`].

use std::collections::VecDeque;
use std::io::BufRead;

use crate::asr::{AsrError, Heard, Recognizer};
use crate::numbers;

/// Where the lines come from.
enum Source {
    Reader(Box<dyn BufRead + Send>),
    Lines(VecDeque<String>),
}

/// A recognizer that hears typed lines.
pub struct TextRecognizer {
    source: Source,
}

/// A typed line as a recognizer would report it: lowercase words, punctuation dropped
/// (apostrophes inside words kept), confidence 1; nothing typed is rejected.
///
/// ```
/// use waymark_voice::asr::text::heard;
/// assert_eq!(heard("  Take me to Room 104!").text, "take me to room 104");
/// assert!(heard("   ").rejected());
/// ```
pub fn heard(line: &str) -> Heard {
    let text = numbers::split_words(line).join(" ");
    let confidence = if text.is_empty() { 0.0 } else { 1.0 };
    Heard { text, confidence }
}

impl TextRecognizer {
    /// Reads lines from standard input.
    pub fn stdin() -> Self {
        Self::from_reader(Box::new(std::io::BufReader::new(std::io::stdin())))
    }

    /// Reads lines from `reader`.
    pub fn from_reader(reader: Box<dyn BufRead + Send>) -> Self {
        Self {
            source: Source::Reader(reader),
        }
    }

    /// Hears these lines, one per utterance, then reports the end of input.
    pub fn from_lines<I: IntoIterator<Item = S>, S: Into<String>>(lines: I) -> Self {
        Self {
            source: Source::Lines(lines.into_iter().map(Into::into).collect()),
        }
    }

    fn next_line(&mut self) -> Result<String, AsrError> {
        let ended = || AsrError::Decode("the text input ended".to_owned());
        match &mut self.source {
            Source::Lines(lines) => lines.pop_front().ok_or_else(ended),
            Source::Reader(reader) => {
                let mut line = String::new();
                match reader.read_line(&mut line) {
                    Ok(0) => Err(ended()),
                    Ok(_) => Ok(line),
                    Err(source) => Err(AsrError::Input { source }),
                }
            }
        }
    }
}

impl Recognizer for TextRecognizer {
    fn name(&self) -> &str {
        "text"
    }

    fn begin(&mut self) -> Result<(), AsrError> {
        Ok(())
    }

    fn feed(&mut self, _pcm: &[i16]) -> Result<(), AsrError> {
        Ok(())
    }

    fn end(&mut self) -> Result<Heard, AsrError> {
        self.next_line().map(|l| heard(&l))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lines_are_heard_in_order_then_the_input_ends() {
        let mut r = TextRecognizer::from_lines(["Yes.", "", "Where am I?"]);
        assert_eq!(
            r.recognize(&[0; 160]).unwrap(),
            Heard {
                text: "yes".into(),
                confidence: 1.0
            }
        );
        assert!(r.recognize(&[]).unwrap().rejected());
        assert_eq!(r.recognize(&[]).unwrap().text, "where am i");
        assert!(matches!(r.recognize(&[]), Err(AsrError::Decode(_))));
        let mut r = TextRecognizer::from_reader(Box::new(std::io::Cursor::new("men’s room\n")));
        assert_eq!(r.end().unwrap().text, "men's room");
        assert!(r.end().is_err());
    }

    #[test]
    fn text_recognizer_conformance() {
        use crate::asr::conformance::{Utterance, recognizer_conformance};
        let mut r = TextRecognizer::from_lines([
            "Yes.",
            "yes",
            "YES",
            "",
            " ",
            "",
            "Take me to Room 104",
            "take me to room 104",
            "take me to room 104",
        ]);
        let audio = vec![0i16; 8000];
        recognizer_conformance(
            &mut r,
            &[
                Utterance {
                    pcm: &audio,
                    expected: Some("yes"),
                },
                Utterance {
                    pcm: &audio,
                    expected: None,
                },
                Utterance {
                    pcm: &audio,
                    expected: Some("take me to room 104"),
                },
            ],
        );
    }
}
