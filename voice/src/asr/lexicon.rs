//! The recognizer's pronunciation dictionary, and the words of a map's destinations that
//! it lacks.
//!
//! A recognizer can only hear words its dictionary can pronounce: PocketSphinx refuses a
//! grammar with a word missing from its dictionary ([`super::Grammar::check_words`]).
//! [`Lexicon`] reads a dictionary in the CMU format PocketSphinx uses (Debian's is
//! `/usr/share/pocketsphinx/model/en-us/cmudict-en-us.dict`): one pronunciation per line,
//! `word PHONE PHONE …`, further pronunciations of a word as `word(2) …`; lines starting
//! with `;;;` or `#` and the rest of a line after ` #` are comments. Words are compared
//! exactly, as PocketSphinx looks them up: the grammar's words are lowercase, so is
//! Debian's dictionary.
//!
//! [`Lexicon::check`] lists, for a set of destinations, every name, alias and
//! pronunciation with words the dictionary lacks, each spoken the way the recognizer's
//! grammar speaks it (the same spoken forms [`super::Grammar::for_dialog`] builds: "Room
//! 104" is "room one oh four", "room one zero four", "room one hundred four" …), with the
//! fix. Nothing here needs a cargo feature: it only reads a text file.
//!
//! [`Lexicon::for_grammar`] is the other half of the fix for a name: the destinations as
//! the grammar should see them, with the texts the dictionary cannot say left out and a
//! name replaced by its pronunciation when only the pronunciation can be said. Build the
//! grammar from its result and the recognizer loads; the dialog still matches every name
//! (typed, or heard by a recognizer that knows the word).

use std::collections::{BTreeSet, HashSet};
use std::fmt;
use std::path::{Path, PathBuf};

use waymark_maps::destination::Destination;

use super::grammar::spoken_forms;

/// Why a dictionary could not be read.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum LexiconError {
    /// The file could not be read (missing, unreadable). Retrying helps only once the
    /// file is there (`apt-get install pocketsphinx-en-us` for Debian's).
    #[error("cannot read the pronunciation dictionary: {source}: {}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// What the system said.
        #[source]
        source: std::io::Error,
    },
    /// A line is not `word PHONE …`. The file is not a CMU dictionary, or is damaged.
    #[error(
        "line {line} of the pronunciation dictionary {label} is not `word PHONE PHONE …`: \
         {text:?}"
    )]
    Malformed {
        /// The dictionary, as the caller named it.
        label: String,
        /// The line, from 1.
        line: usize,
        /// Its text.
        text: String,
    },
}

/// The words of a pronunciation dictionary.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Lexicon {
    words: HashSet<String>,
}

impl Lexicon {
    /// Reads a dictionary in the CMU format (see the module docs); `label` names it in
    /// errors.
    pub fn parse(text: &str, label: &str) -> Result<Lexicon, LexiconError> {
        let mut words = HashSet::new();
        for (i, raw) in text.lines().enumerate() {
            let line = raw.trim();
            if line.is_empty() || line.starts_with(";;;") || line.starts_with('#') {
                continue;
            }
            let line = line.split_once(" #").map_or(line, |(l, _)| l);
            let mut tokens = line.split_whitespace();
            let word = tokens.next().unwrap_or_default();
            let phones: Vec<&str> = tokens.collect();
            let phones_ok = !phones.is_empty()
                && phones
                    .iter()
                    .all(|p| p.chars().all(|c| c.is_ascii_alphanumeric() || c == '_'));
            if !phones_ok {
                return Err(LexiconError::Malformed {
                    label: label.to_owned(),
                    line: i + 1,
                    text: raw.to_owned(),
                });
            }
            words.insert(base_word(word).to_owned());
        }
        Ok(Lexicon { words })
    }

    /// Reads a dictionary file (Debian's is at
    /// [`super::PocketSphinxConfig::default`]`().dict_path`).
    pub fn load(path: &Path) -> Result<Lexicon, LexiconError> {
        let bytes = std::fs::read(path).map_err(|source| LexiconError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Lexicon::parse(
            &String::from_utf8_lossy(&bytes),
            &path.display().to_string(),
        )
    }

    /// A lexicon of exactly these words (tests, tools).
    pub fn from_words<I: IntoIterator<Item = S>, S: Into<String>>(words: I) -> Lexicon {
        Lexicon {
            words: words.into_iter().map(Into::into).collect(),
        }
    }

    /// True when the dictionary can pronounce `word` (compared exactly).
    pub fn contains(&self, word: &str) -> bool {
        self.words.contains(word)
    }

    /// Number of words (pronunciation variants of one word count once).
    pub fn len(&self) -> usize {
        self.words.len()
    }

    /// True when the dictionary has no word.
    pub fn is_empty(&self) -> bool {
        self.words.is_empty()
    }

    /// The words of `text`, spoken the way the grammar speaks it, that the dictionary
    /// lacks, in order of appearance, without repeats; and the first spoken form.
    fn missing_in(&self, text: &str) -> (String, Vec<String>) {
        let forms = spoken_forms(text);
        let first = forms.first().cloned().unwrap_or_default();
        let mut missing: Vec<String> = Vec::new();
        for form in &forms {
            for w in form.split_whitespace() {
                if !self.contains(w) && !missing.iter().any(|m| m == w) {
                    missing.push(w.to_owned());
                }
            }
        }
        (first, missing)
    }

    /// True when every word of every spoken form of `text` is in the dictionary.
    pub fn can_say(&self, text: &str) -> bool {
        self.missing_in(text).1.is_empty()
    }

    /// Every name, alias and pronunciation of `destinations` with a word the dictionary
    /// lacks, in the order of the destinations (see the module docs). A name whose
    /// destination has a pronunciation the dictionary can say is not listed: the
    /// pronunciation is what the grammar of [`Lexicon::for_grammar`] hears.
    pub fn check(&self, destinations: &[Destination]) -> Vec<Unsayable> {
        let mut out = Vec::new();
        for d in destinations {
            let pronounceable = d.pronunciation.as_deref().is_some_and(|p| self.can_say(p));
            let mut texts: Vec<(SpokenField, &str)> = Vec::new();
            if !pronounceable {
                texts.push((SpokenField::Name, &d.name));
            }
            texts.extend(
                d.aliases
                    .iter()
                    .enumerate()
                    .map(|(i, a)| (SpokenField::Alias(i), a.as_str())),
            );
            texts.extend(
                d.pronunciation
                    .iter()
                    .map(|p| (SpokenField::Pronunciation, p.as_str())),
            );
            for (field, text) in texts {
                let (spoken, missing) = self.missing_in(text);
                if missing.is_empty() {
                    continue;
                }
                let suggestion = self.respelling(text, &spoken, &missing);
                out.push(Unsayable {
                    destination: d.id.clone(),
                    name: d.name.clone(),
                    field,
                    text: text.to_owned(),
                    spoken,
                    missing,
                    suggestion,
                });
            }
        }
        out
    }

    /// The destinations as the recognizer's grammar should see them: aliases and
    /// pronunciations with a word the dictionary lacks left out; a name it cannot say
    /// replaced by the pronunciation when that can be said, else the destination left
    /// out (it cannot be asked for by voice; [`Lexicon::check`] says so). Ids, positions
    /// and everything else are kept.
    pub fn for_grammar(&self, destinations: &[Destination]) -> Vec<Destination> {
        destinations
            .iter()
            .filter_map(|d| {
                let mut g = d.clone();
                g.aliases.retain(|a| self.can_say(a));
                g.pronunciation = d.pronunciation.clone().filter(|p| self.can_say(p));
                if !self.can_say(&g.name) {
                    g.name = g.pronunciation.take()?;
                }
                Some(g)
            })
            .collect()
    }

    /// A spoken form of `text` with its missing words respelled in words the dictionary
    /// has, when every missing word can be: a possessive without its `'s`, a compound
    /// split ("breakroom" → "break room"), or an acronym (written in capitals, or a short
    /// word without vowels) read letter by letter ("HVAC" → "h v a c").
    fn respelling(&self, text: &str, spoken: &str, missing: &[String]) -> Option<String> {
        let acronyms: Vec<String> = text
            .split(|c: char| !c.is_alphanumeric())
            .filter(|t| t.chars().count() >= 2 && t.chars().all(|c| c.is_uppercase()))
            .map(str::to_lowercase)
            .collect();
        let mut out = Vec::new();
        for w in spoken.split_whitespace() {
            if !missing.iter().any(|m| m == w) {
                out.push(w.to_owned());
                continue;
            }
            out.push(self.respell_word(w, acronyms.iter().any(|a| a == w))?);
        }
        Some(out.join(" "))
    }

    fn respell_word(&self, w: &str, acronym: bool) -> Option<String> {
        if let Some(base) = w.strip_suffix("'s")
            && self.contains(base)
        {
            return Some(base.to_owned());
        }
        if let Some(split) = self.split(w, 3) {
            return Some(split.join(" "));
        }
        let letters: Vec<String> = w.chars().map(|c| c.to_string()).collect();
        let vowelless = !w.chars().any(|c| "aeiouy".contains(c)) && w.chars().count() <= 5;
        ((acronym || vowelless) && letters.iter().all(|l| self.contains(l)))
            .then(|| letters.join(" "))
    }

    /// `w` as at most `parts` dictionary words of at least two letters each, the first
    /// as long as possible.
    fn split(&self, w: &str, parts: usize) -> Option<Vec<String>> {
        if parts == 0 {
            return None;
        }
        if self.contains(w) {
            return Some(vec![w.to_owned()]);
        }
        let cuts: Vec<usize> = w.char_indices().map(|(i, _)| i).skip(2).collect();
        for &cut in cuts.iter().rev() {
            let (head, tail) = w.split_at(cut);
            if tail.chars().count() < 2 || !self.contains(head) {
                continue;
            }
            if let Some(mut rest) = self.split(tail, parts - 1) {
                let mut v = vec![head.to_owned()];
                v.append(&mut rest);
                return Some(v);
            }
        }
        None
    }
}

/// A dictionary word without its variant number: `read(2)` → `read`.
fn base_word(word: &str) -> &str {
    match word.strip_suffix(')').and_then(|w| w.rsplit_once('(')) {
        Some((base, n)) if !base.is_empty() && n.chars().all(|c| c.is_ascii_digit()) => base,
        _ => word,
    }
}

/// Which text of a destination [`Unsayable`] is about.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SpokenField {
    /// The name.
    Name,
    /// The alias with this index (from 0).
    Alias(usize),
    /// The pronunciation.
    Pronunciation,
}

/// A name, alias or pronunciation with words the recognizer's dictionary lacks: a
/// warning for the operator, with the fix.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Unsayable {
    /// The destination's id.
    pub destination: String,
    /// The destination's name.
    pub name: String,
    /// Which of its texts.
    pub field: SpokenField,
    /// The text as written.
    pub text: String,
    /// The text as the grammar says it (its first spoken form).
    pub spoken: String,
    /// The words the dictionary lacks.
    pub missing: Vec<String>,
    /// The spoken form respelled in words the dictionary has, when one was found.
    pub suggestion: Option<String>,
}

impl fmt::Display for Unsayable {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let what = match self.field {
            SpokenField::Name => "its name".to_owned(),
            SpokenField::Alias(i) => format!("its alias {}", i + 1),
            SpokenField::Pronunciation => "its pronunciation".to_owned(),
        };
        let missing: BTreeSet<&str> = self.missing.iter().map(String::as_str).collect();
        let words = missing.into_iter().collect::<Vec<_>>().join(", ");
        let (plural, some) = if self.missing.len() == 1 {
            ("", "a word")
        } else {
            ("s", "words")
        };
        write!(
            f,
            "{:?} (id `{}`): {what} {:?}, said \"{}\", has {some} the recognizer's \
             dictionary lacks: {words}; ",
            self.name, self.destination, self.text, self.spoken
        )?;
        let example = match &self.suggestion {
            Some(s) => format!("e.g. `{s}`"),
            None => "spelled the way it sounds".to_owned(),
        };
        match self.field {
            SpokenField::Name => write!(
                f,
                "add `pronunciation:` spelled with words the recognizer knows ({example}), \
                 or add the word{plural} to the dictionary"
            ),
            SpokenField::Alias(_) => write!(
                f,
                "spell the alias with words the recognizer knows ({example}), or add the \
                 word{plural} to the dictionary"
            ),
            SpokenField::Pronunciation => write!(
                f,
                "spell the pronunciation with words the recognizer knows ({example}), or add \
                 the word{plural} to the dictionary"
            ),
        }
    }
}

#[cfg(test)]
mod tests {
    use nalgebra::Point2;
    use waymark_maps::destination::{Category, DestinationsFile};

    use super::*;
    use crate::asr::Grammar;

    /// A small dictionary in the CMU format: every word of the grammar's fixed sentences
    /// and prefixes, a few place words, and none of "zero", "nguyen's", "breakroom".
    const SMALL: &str = "\
;;; a comment line
# another comment
yes Y EH S
speak S P IY K
faster F AE S T ER
slower S L OW ER
louder L AW D ER
quieter K W AY AH T ER
more M AO R
less L EH S
detail D IH T EY L
pause P AO Z
guidance G AY D AH N S
resume R IH Z UW M
around ER AW N D
yeah Y AE
please P L IY Z
correct K ER EH K T
no N OW
nope N OW P
thanks TH AE NG K S
cancel K AE N S AH L
stop S T AA P
never N EH V ER
mind M AY N D
where W EH R
where(2) HH W EH R
am AE M
i AY
repeat R IH P IY T
that DH AE T
say S EY
again AH G EH N
again(2) AH G EY N
help HH EH L P
what W AH T
can K AE N
is IH Z
next N EH K S T
how HH AW
far F AA R
much M AH CH
further F ER DH ER
the DH AH
first F ER S T
second S EH K AH N D
third TH ER D
fourth F AO R TH
last L AE S T
option AA P SH AH N
one W AH N
two T UW
three TH R IY
four F AO R
oh OW
hundred HH AH N D R AH D
and AH N D  # the unstressed one
take T EY K
me M IY
to T UW
go G OW
navigate N AE V AH G EY T
nearest N IH R AH S T
room R UW M
dr D AA K T ER
nguyen N UW Y EH N
office AO F AH S
doctor D AA K T ER
win's W IH N Z
break B R EY K
kitchen K IH CH AH N
restroom R EH S T R UW M
toilet T OY L AH T
h EY CH
v V IY
a AH
c S IY
";

    fn small() -> Lexicon {
        Lexicon::parse(SMALL, "small.dict").unwrap()
    }

    fn place(id: &str, name: &str, aliases: &[&str], pronunciation: Option<&str>) -> Destination {
        let mut d = Destination::named(id, name, aliases, Category::Room, Point2::origin());
        d.pronunciation = pronunciation.map(str::to_owned);
        d
    }

    #[test]
    fn the_cmu_format_is_read_with_variants_and_comments() {
        let lex = small();
        assert!(lex.contains("where"));
        assert!(lex.contains("again"));
        assert!(lex.contains("and"));
        assert!(!lex.contains("where(2)"));
        assert!(
            !lex.contains("Where"),
            "compared exactly, as PocketSphinx does"
        );
        assert!(!lex.contains("#"));
        assert_eq!(lex.len(), SMALL.lines().count() - 4);
        assert_eq!(base_word("read(2)"), "read");
        assert_eq!(base_word("(2)"), "(2)");
        assert_eq!(base_word("f(x)"), "f(x)");
        let e = Lexicon::parse("yes Y EH S\nnope\n", "bad.dict").unwrap_err();
        assert_eq!(
            e.to_string(),
            "line 2 of the pronunciation dictionary bad.dict is not `word PHONE PHONE …`: \
             \"nope\""
        );
        let e = Lexicon::parse("a,b c-d\n", "bad.dict").unwrap_err();
        assert!(matches!(e, LexiconError::Malformed { line: 1, .. }), "{e}");
        let e = Lexicon::load(Path::new("/nonexistent/cmudict.dict")).unwrap_err();
        assert!(
            e.to_string()
                .starts_with("cannot read the pronunciation dictionary: ")
                && e.to_string().ends_with(": /nonexistent/cmudict.dict"),
            "{e}"
        );
        assert!(std::error::Error::source(&e).is_some());
    }

    #[test]
    fn words_are_checked_the_way_the_grammar_speaks_them() {
        let lex = small();
        // "Room 104" is also said "room one zero four": the grammar has that form, and
        // the small dictionary has no "zero".
        let found = lex.check(&[place("room-104", "Room 104", &[], None)]);
        assert_eq!(found.len(), 1, "{found:?}");
        assert_eq!(found[0].missing, ["zero"]);
        assert_eq!(found[0].spoken, "room one hundred and four");
        let mut with_zero = small();
        with_zero.words.insert("zero".into());
        assert_eq!(
            with_zero.check(&[place("room-104", "Room 104", &[], None)]),
            vec![]
        );
        // The grammar of those destinations needs exactly the words the check checks.
        let d = [place("room-104", "Room 104", &[], None)];
        assert!(
            Grammar::for_dialog(&d)
                .check_words(|w| lex.contains(w))
                .is_err()
        );
        assert!(
            Grammar::for_dialog(&d)
                .check_words(|w| with_zero.contains(w))
                .is_ok()
        );
    }

    #[test]
    fn unsayable_texts_get_the_fix() {
        let lex = small();
        let d = [
            place(
                "nguyen",
                "Dr. Nguyen's office",
                &["breakroom", "HVAC"],
                None,
            ),
            place("kitchen", "Kitchen", &["restroom"], Some("Kitchenette")),
        ];
        let found = lex.check(&d);
        let summary: Vec<(SpokenField, &str, Vec<&str>, Option<&str>)> = found
            .iter()
            .map(|u| {
                (
                    u.field,
                    u.spoken.as_str(),
                    u.missing.iter().map(String::as_str).collect(),
                    u.suggestion.as_deref(),
                )
            })
            .collect();
        assert_eq!(
            summary,
            vec![
                (
                    SpokenField::Name,
                    "dr nguyen's office",
                    vec!["nguyen's"],
                    Some("dr nguyen office")
                ),
                (
                    SpokenField::Alias(0),
                    "breakroom",
                    vec!["breakroom"],
                    Some("break room")
                ),
                (SpokenField::Alias(1), "hvac", vec!["hvac"], Some("h v a c")),
                (
                    SpokenField::Pronunciation,
                    "kitchenette",
                    vec!["kitchenette"],
                    None
                ),
            ]
        );
        assert_eq!(
            found[0].to_string(),
            "\"Dr. Nguyen's office\" (id `nguyen`): its name \"Dr. Nguyen's office\", said \"dr \
             nguyen's office\", has a word the recognizer's dictionary lacks: nguyen's; add \
             `pronunciation:` spelled with words the recognizer knows (e.g. `dr nguyen \
             office`), or add the word to the dictionary"
        );
        assert!(
            found[1]
                .to_string()
                .contains("its alias 1 \"breakroom\", said \"breakroom\"")
        );
        assert!(found[1].to_string().contains("spell the alias with words"));
        assert!(
            found[3]
                .to_string()
                .contains("spell the pronunciation with words the recognizer knows (spelled the way it sounds)"),
            "{}",
            found[3]
        );
        // A name with a pronunciation the dictionary can say needs nothing more.
        let fixed = [place(
            "nguyen",
            "Dr. Nguyen's office",
            &[],
            Some("Doctor Win's office"),
        )];
        assert_eq!(lex.check(&fixed), vec![]);
    }

    #[test]
    fn the_grammar_of_for_grammar_loads_where_the_raw_one_does_not() {
        let lex = small();
        let d = vec![
            place(
                "nguyen",
                "Dr. Nguyen's office",
                &["breakroom"],
                Some("Doctor Win's office"),
            ),
            place(
                "kitchen",
                "Kitchen",
                &["break kitchen", "kitchenette"],
                None,
            ),
            place("gone", "Breakroom", &[], None),
        ];
        assert!(
            Grammar::for_dialog(&d)
                .check_words(|w| lex.contains(w))
                .is_err()
        );
        let g = lex.for_grammar(&d);
        assert!(
            Grammar::for_dialog(&g)
                .check_words(|w| lex.contains(w))
                .is_ok()
        );
        assert_eq!(
            g.len(),
            2,
            "the unsayable place without a pronunciation is left out"
        );
        assert_eq!(g[0].id, "nguyen");
        assert_eq!(g[0].name, "Doctor Win's office");
        assert_eq!(g[0].pronunciation, None);
        assert!(g[0].aliases.is_empty());
        assert_eq!(g[1].aliases, ["break kitchen"]);
        // The grammar still takes the wearer to the right place.
        let phrases = Grammar::for_dialog(&g).phrases();
        assert!(phrases.contains(&"take me to doctor win's office".to_owned()));
        assert!(phrases.contains(&"take me to break kitchen".to_owned()));
    }

    #[test]
    fn the_debian_dictionary_knows_every_word_of_the_willow_destinations() {
        let path = crate::asr::PocketSphinxConfig::default().dict_path;
        if !path.is_file() {
            println!(
                "skipping: no pronunciation dictionary at {} (apt-get install \
                 pocketsphinx-en-us)",
                path.display()
            );
            return;
        }
        let lex = Lexicon::load(&path).unwrap();
        assert!(lex.len() > 100_000, "{}", lex.len());
        let file_path = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../tests/fixtures/sites/willow/destinations.yaml");
        let text = std::fs::read_to_string(&file_path).unwrap();
        let file = DestinationsFile::parse(&text, "willow").unwrap();
        let destinations: Vec<Destination> =
            file.entries.iter().map(|e| e.to_destination()).collect();
        assert_eq!(lex.check(&destinations), vec![]);
        assert_eq!(lex.for_grammar(&destinations), destinations);
        let g = Grammar::for_dialog(&destinations);
        assert!(g.check_words(|w| lex.contains(w)).is_ok());
        assert!(
            g.phrases()
                .contains(&"take me to room one twelve".to_owned())
        );
        assert!(g.phrases().contains(&"take me to p r two lab".to_owned()));
        // And a name it cannot say, with the fix.
        let found = lex.check(&[place("nguyen", "Dr. Nguyen's office", &[], None)]);
        assert_eq!(found.len(), 1);
        assert_eq!(found[0].missing, ["nguyen's"]);
        assert_eq!(found[0].suggestion.as_deref(), Some("dr nguyen office"));
    }

    /// The real recognizer agrees: PocketSphinx refuses the grammar of a name the check
    /// flags, naming the same word, and loads the grammar of [`Lexicon::for_grammar`].
    #[cfg(feature = "pocketsphinx")]
    #[test]
    fn pocketsphinx_refuses_what_the_check_flags_and_loads_the_fixed_grammar() {
        use crate::asr::AsrError;
        use crate::asr::pocketsphinx::PocketSphinx;
        let cfg = crate::asr::PocketSphinxConfig::default();
        if !cfg.dict_path.is_file() || !cfg.hmm_dir.is_dir() {
            println!(
                "skipping: no PocketSphinx model at {}",
                cfg.hmm_dir.display()
            );
            return;
        }
        let lex = Lexicon::load(&cfg.dict_path).unwrap();
        let d = vec![
            place(
                "nguyen",
                "Dr. Nguyen's office",
                &["breakroom"],
                Some("Doctor Win's office"),
            ),
            place("room-104", "Room 104", &[], None),
        ];
        let flagged: Vec<String> = lex.check(&d).into_iter().flat_map(|u| u.missing).collect();
        assert_eq!(flagged, ["breakroom"]);
        match PocketSphinx::new(&cfg, &Grammar::for_dialog(&d)) {
            Err(AsrError::Grammar(msg)) => {
                assert!(
                    msg.contains("breakroom") && msg.contains("nguyen's"),
                    "{msg}"
                );
            }
            Err(e) => panic!("{e}"),
            Ok(_) => panic!("PocketSphinx loaded words its dictionary lacks"),
        }
        PocketSphinx::new(&cfg, &Grammar::for_dialog(&lex.for_grammar(&d))).unwrap();
    }
}
