//! The error for a backend this build does not contain, the same for every kind of
//! backend in waymark.

/// A backend that this build does not contain: chosen in the config, but its cargo
/// feature was off when waymark was built. Retrying does not help: rebuild with the
/// feature (or `full`), or choose another backend.
///
/// The same shape and message as `waymark_backends::NotInBuild` (this crate may not
/// depend on that one): "the espeak synthesizer is not in this build; rebuild waymark
/// with `--features espeak`".
#[derive(Clone, Copy, Debug, PartialEq, Eq, thiserror::Error)]
#[error("the {backend} {kind} is not in this build; {}", remedy(*.feature))]
pub struct NotInBuild {
    /// The kind: `"recognizer"`, `"synthesizer"`, `"speaker"`.
    pub kind: &'static str,
    /// The backend's name in the config: `"pocketsphinx"`, `"espeak"` …
    pub backend: &'static str,
    /// The cargo feature of the `waymark` app that builds it (a backend that needs two,
    /// like espeak played through cpal, names them `"espeak,cpal"`); `None` when no
    /// feature of this version does.
    pub feature: Option<&'static str>,
}

fn remedy(feature: Option<&'static str>) -> String {
    match feature {
        Some(f) => format!("rebuild waymark with `--features {f}`"),
        None => "no feature of this version provides it; choose another backend".to_owned(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_message_names_the_feature() {
        let e = NotInBuild {
            kind: "recognizer",
            backend: "vosk",
            feature: Some("vosk"),
        };
        assert_eq!(
            e.to_string(),
            "the vosk recognizer is not in this build; rebuild waymark with `--features vosk`"
        );
    }
}
