//! The PocketSphinx recognizer: Debian's libpocketsphinx 0.8 through a small FFI.
//!
//! A grammar search always finds *some* sentence, even for speech outside the grammar
//! ("turn left slowly" comes out as "no"), and `ps_get_prob` is 0 in grammar mode.
//! Rejection is therefore a second pass: a second decoder runs a free phone loop
//! (`-allphone`, the model's phone language model) on the same audio, fed alongside the
//! grammar decoder so that `end()` stays fast. The acoustic log-likelihood ratio of the
//! grammar path against the phone loop per 10 ms frame is near 0 (or above) when the
//! grammar explains the audio as well as free phones do, and falls when the grammar
//! had to force it. Below a threshold the utterance is rejected (confidence 0, the
//! transcript kept as the best guess); above, the ratio maps linearly onto a confidence
//! (threshold → 0.5, ratio 0 or more → 1). An empty transcript (no grammar path reached
//! the end) is rejected too.
//!
//! The threshold depends on what the sentence would do: strict
//! ([`PocketSphinxConfig::reject_below_per_frame`]) for answers and cancel, which act at
//! once; looser for questions and looser still for requests to go somewhere, which the
//! dialog confirms with a yes/no question. Measured on the fixtures the ratio separates
//! only partly (see the tests' table): with one threshold of −16, 34 of 64 in-grammar
//! fixtures came through; weighted (−16.5 / −22 / −23.5), 40 do, and every
//! out-of-grammar sentence that gets through becomes a question or a confirmed request,
//! never a yes, no or cancel. The requests' threshold is not lower because real speech
//! outside the grammar ("go forward ten meters", PocketSphinx's own test recording)
//! scores −24.4 as "go to fire extinguisher". A garbage alternative inside
//! the JSGF (a loop of common words) was tried and won even on clean in-grammar speech
//! whatever its weight; it is not used.
//!
//! Since the noise work, the sentences that act at once (yes, no, a choice, cancel, stop,
//! pause, resume) are judged more strictly. Those that commit or move the wearer (yes,
//! no, a choice, resume) by their *worst-matched word*: each word's score against the
//! phone loop's score of the same frames, at −4 — just above every wrong acting reading
//! of the tune split (`scripts/make-eval-set.sh`, `scripts/tune-rejection.py`) plus a
//! margin. Those that stop the wearer (stop, cancel, pause) by the average, each against
//! a threshold of its own ([`crate::asr::ActingThresholds`]): the worst-word rule let only
//! one real "cancel" in ten through, and a wearer who says "stop" must be heard. Requests
//! between −28 and −23.5 are doubtful: the dialog asks "Did you say …?".
//!
//! A failed utterance never breaks the next: [`Recognizer::end`] ends both decoders'
//! utterances whatever the first one's result, and each decoder remembers whether its
//! utterance is still open, so that the next [`Recognizer::begin`] closes one that a
//! failure left open before starting again.
//!
//! The library is not thread-safe per decoder; [`PocketSphinx`] owns its decoders
//! exclusively (it is `Send`, not `Sync`), and every call goes through `&mut self`.
#![allow(unsafe_code)]

use std::ffi::{CStr, CString, c_char, c_int, c_void};
use std::path::Path;
use std::ptr;

use crate::asr::{ActingThresholds, AsrError, Grammar, Heard, PocketSphinxConfig, Recognizer};
use crate::intent::Stakes;

/// Opaque `ps_decoder_t`.
#[repr(C)]
struct PsDecoder {
    _private: [u8; 0],
}
/// Opaque `cmd_ln_t`.
#[repr(C)]
struct CmdLn {
    _private: [u8; 0],
}
/// Opaque `arg_t`.
#[repr(C)]
struct Arg {
    _private: [u8; 0],
}
/// Opaque `ps_seg_t`.
#[repr(C)]
struct PsSeg {
    _private: [u8; 0],
}

// Declarations from /usr/include/pocketsphinx/pocketsphinx.h, ps_search.h and
// sphinxbase/cmd_ln.h, ckd_alloc.h of Debian's 0.8+5prealpha (int32 is int).
unsafe extern "C" {
    fn ps_args() -> *const Arg;
    fn cmd_ln_parse_r(
        inout: *mut CmdLn,
        defn: *const Arg,
        argc: i32,
        argv: *mut *mut c_char,
        strict: i32,
    ) -> *mut CmdLn;
    fn cmd_ln_free_r(cmdln: *mut CmdLn) -> c_int;
    fn ps_init(config: *mut CmdLn) -> *mut PsDecoder;
    fn ps_free(ps: *mut PsDecoder) -> c_int;
    fn ps_lookup_word(ps: *mut PsDecoder, word: *const c_char) -> *mut c_char;
    fn ckd_free(ptr: *mut c_void);
    fn ps_set_jsgf_string(ps: *mut PsDecoder, name: *const c_char, jsgf: *const c_char) -> c_int;
    fn ps_set_search(ps: *mut PsDecoder, name: *const c_char) -> c_int;
    fn ps_start_utt(ps: *mut PsDecoder) -> c_int;
    fn ps_process_raw(
        ps: *mut PsDecoder,
        data: *const i16,
        n_samples: usize,
        no_search: c_int,
        full_utt: c_int,
    ) -> c_int;
    fn ps_end_utt(ps: *mut PsDecoder) -> c_int;
    fn ps_get_hyp(ps: *mut PsDecoder, out_best_score: *mut i32) -> *const c_char;
    fn ps_get_n_frames(ps: *mut PsDecoder) -> c_int;
    fn ps_seg_iter(ps: *mut PsDecoder) -> *mut PsSeg;
    fn ps_seg_next(seg: *mut PsSeg) -> *mut PsSeg;
    fn ps_seg_word(seg: *mut PsSeg) -> *const c_char;
    fn ps_seg_frames(seg: *mut PsSeg, out_sf: *mut c_int, out_ef: *mut c_int);
    fn ps_seg_prob(
        seg: *mut PsSeg,
        out_ascr: *mut i32,
        out_lscr: *mut i32,
        out_lback: *mut i32,
    ) -> i32;
}

/// One decoder and the configuration it was made from.
struct Decoder {
    ps: *mut PsDecoder,
    config: *mut CmdLn,
    /// The argument strings `config` points into; they must outlive it.
    _args: Vec<CString>,
    /// True from a successful `ps_start_utt` until a successful `ps_end_utt`: an
    /// utterance that [`Decoder::start`] must close before starting another.
    in_utterance: bool,
    /// Tests: the next [`Decoder::finish`] fails before ending the utterance, as a
    /// failing `ps_end_utt` would leave it.
    #[cfg(test)]
    fail_next_finish: bool,
}

// SAFETY: a `Decoder` exclusively owns its `ps_decoder_t` and `cmd_ln_t` (no clone, no
// shared pointer escapes), and libpocketsphinx keeps no thread-affine state in them, so
// moving the owner to another thread is sound. It is not `Sync`: every use goes through
// `&mut self`, so the decoder is never used from two threads at once.
unsafe impl Send for Decoder {}

fn cstring(s: &str) -> Result<CString, AsrError> {
    CString::new(s).map_err(|_| AsrError::Decode(format!("NUL byte in {s:?}")))
}

fn path_str(p: &Path) -> Result<&str, AsrError> {
    p.to_str()
        .ok_or_else(|| AsrError::Model(format!("model path is not UTF-8: {}", p.display())))
}

/// PocketSphinx 0.8's start-up is not thread-safe: `ps_init` opens and closes the model
/// files and the library's global log stream, and two decoders started at once in one
/// process deadlocked inside glibc's stdio (seen in the test suite: two threads in
/// `fopen`/`fclose` under `ps_reinit`, waiting for ever). Every decoder is made and freed
/// under this lock; decoding itself is per decoder.
static START_UP: std::sync::Mutex<()> = std::sync::Mutex::new(());

impl Decoder {
    /// A decoder configured with `args` (`-name value` pairs).
    fn new(args: &[(&str, &str)]) -> Result<Decoder, AsrError> {
        let _one_at_a_time = START_UP
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        let mut owned = vec![cstring("waymark")?];
        for (k, v) in args {
            owned.push(cstring(k)?);
            owned.push(cstring(v)?);
        }
        let mut argv: Vec<*mut c_char> = owned.iter().map(|c| c.as_ptr().cast_mut()).collect();
        let argc = i32::try_from(argv.len())
            .map_err(|_| AsrError::Decode("too many decoder arguments".into()))?;
        // SAFETY: `ps_args()` returns the library's static argument table; `argv` holds
        // `argc` valid NUL-terminated strings that stay alive in `owned`, which the
        // returned `Decoder` keeps for as long as `config` exists. The library does not
        // write through argv.
        let config =
            unsafe { cmd_ln_parse_r(ptr::null_mut(), ps_args(), argc, argv.as_mut_ptr(), 1) };
        if config.is_null() {
            return Err(AsrError::Model(format!(
                "PocketSphinx rejected its configuration: {args:?}"
            )));
        }
        // SAFETY: `config` is a valid configuration just created; `ps_init` takes its
        // own reference to it (we free ours in `Drop`).
        let ps = unsafe { ps_init(config) };
        if ps.is_null() {
            // SAFETY: `config` is valid and ours; nothing else refers to it.
            unsafe { cmd_ln_free_r(config) };
            return Err(AsrError::Model(format!(
                "PocketSphinx could not load its model: {args:?}"
            )));
        }
        Ok(Decoder {
            ps,
            config,
            _args: owned,
            in_utterance: false,
            #[cfg(test)]
            fail_next_finish: false,
        })
    }

    /// True when `word` is in the pronunciation dictionary.
    fn knows(&mut self, word: &str) -> bool {
        let Ok(w) = CString::new(word) else {
            return false;
        };
        // SAFETY: `self.ps` is a live decoder and `w` a valid C string for the call.
        let phones = unsafe { ps_lookup_word(self.ps, w.as_ptr()) };
        if phones.is_null() {
            return false;
        }
        // SAFETY: the header says the returned string is allocated for the caller, with
        // sphinxbase's allocator; `ckd_free` is its free, called once.
        unsafe { ckd_free(phones.cast()) };
        true
    }

    fn set_jsgf(&mut self, name: &str, jsgf: &str) -> Result<(), AsrError> {
        let (n, j) = (cstring(name)?, cstring(jsgf)?);
        // SAFETY: live decoder; both strings are valid for the call and copied by it.
        let rc = unsafe { ps_set_jsgf_string(self.ps, n.as_ptr(), j.as_ptr()) };
        if rc < 0 {
            return Err(AsrError::Grammar(
                "PocketSphinx could not compile the JSGF grammar".into(),
            ));
        }
        // SAFETY: as above; the search of that name now exists.
        let rc = unsafe { ps_set_search(self.ps, n.as_ptr()) };
        if rc < 0 {
            return Err(AsrError::Grammar(
                "PocketSphinx could not activate the grammar".into(),
            ));
        }
        Ok(())
    }

    /// Starts an utterance, first closing one that is still open (abandoned, or left
    /// open by a failure): the library refuses to start while one is open.
    fn start(&mut self) -> Result<(), AsrError> {
        if self.in_utterance {
            // SAFETY: live decoder, exclusively borrowed. The result is not needed: the
            // utterance is being thrown away.
            let rc = unsafe { ps_end_utt(self.ps) };
            tracing::debug!(rc, "pocketsphinx: closed an utterance left open");
            self.in_utterance = false;
        }
        // SAFETY: live decoder, exclusively borrowed.
        if unsafe { ps_start_utt(self.ps) } < 0 {
            return Err(AsrError::Decode("ps_start_utt failed".into()));
        }
        self.in_utterance = true;
        Ok(())
    }

    fn process(&mut self, pcm: &[i16]) -> Result<(), AsrError> {
        if pcm.is_empty() {
            return Ok(());
        }
        // SAFETY: live decoder in an utterance; `pcm` is valid for `pcm.len()` samples
        // and only read during the call.
        if unsafe { ps_process_raw(self.ps, pcm.as_ptr(), pcm.len(), 0, 0) } < 0 {
            return Err(AsrError::Decode("ps_process_raw failed".into()));
        }
        Ok(())
    }

    /// Ends the utterance: the hypothesis (without fillers), the summed acoustic score
    /// of its path and the number of frames.
    fn finish(&mut self) -> Result<Decoded, AsrError> {
        #[cfg(test)]
        if std::mem::take(&mut self.fail_next_finish) {
            return Err(AsrError::Decode("ps_end_utt failed (injected)".into()));
        }
        // SAFETY: live decoder, exclusively borrowed.
        if unsafe { ps_end_utt(self.ps) } < 0 {
            return Err(AsrError::Decode("ps_end_utt failed".into()));
        }
        self.in_utterance = false;
        let mut score = 0i32;
        // SAFETY: live decoder; `score` is a valid out pointer. The returned string is
        // owned by the decoder and valid until the next decoder call, so it is copied
        // at once.
        let hyp = unsafe {
            let p = ps_get_hyp(self.ps, &mut score);
            if p.is_null() {
                String::new()
            } else {
                CStr::from_ptr(p).to_string_lossy().into_owned()
            }
        };
        // SAFETY: live decoder.
        let frames = unsafe { ps_get_n_frames(self.ps) }.max(0);
        let mut ascr_sum = 0i64;
        let mut segments = Vec::new();
        // SAFETY: the iterator comes from the live decoder and is advanced to its end,
        // where `ps_seg_next` frees it and returns NULL; the out pointers are valid; the
        // word string belongs to the decoder and is copied at once.
        unsafe {
            let mut seg = ps_seg_iter(self.ps);
            while !seg.is_null() {
                let (mut ascr, mut lscr, mut lback) = (0i32, 0i32, 0i32);
                ps_seg_prob(seg, &mut ascr, &mut lscr, &mut lback);
                ascr_sum += i64::from(ascr);
                let (mut sf, mut ef) = (0 as c_int, 0 as c_int);
                ps_seg_frames(seg, &mut sf, &mut ef);
                let w = ps_seg_word(seg);
                let word = if w.is_null() {
                    String::new()
                } else {
                    CStr::from_ptr(w).to_string_lossy().into_owned()
                };
                segments.push(Segment {
                    word,
                    frames: (sf, ef),
                    ascr: i64::from(ascr),
                });
                seg = ps_seg_next(seg);
            }
        }
        Ok(Decoded {
            text: hyp.split_whitespace().collect::<Vec<_>>().join(" "),
            score: i64::from(score),
            ascr: ascr_sum,
            frames: frames as u32,
            segments,
        })
    }
}

impl Drop for Decoder {
    fn drop(&mut self) {
        // Freeing closes what start-up opened: not while another decoder starts.
        let _one_at_a_time = START_UP
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        // SAFETY: both pointers are live and ours; after this nothing uses them. The
        // argument strings are dropped after this body.
        unsafe {
            ps_free(self.ps);
            cmd_ln_free_r(self.config);
        }
    }
}

/// What one decoder made of an utterance.
#[derive(Clone, Debug, Default, PartialEq)]
struct Decoded {
    text: String,
    score: i64,
    ascr: i64,
    frames: u32,
    segments: Vec<Segment>,
}

/// One word (or phone, or silence) of a decoder's best path.
#[derive(Clone, Debug, Default, PartialEq)]
struct Segment {
    word: String,
    /// First and last frame, inclusive.
    frames: (i32, i32),
    ascr: i64,
}

/// True for the segments that are not speech: silence, sentence marks, fillers, noise.
fn is_filler(word: &str) -> bool {
    word.starts_with(['<', '[', '+']) || word == "SIL"
}

/// The log-likelihood ratio per frame of the grammar path's worst-matched word: each
/// word's acoustic score against the phone loop's score of the same frames. Speech outside
/// the grammar forced onto a short answer ("the door is open" as "the fourth one") leaves
/// at least one word that the phone loop explains far better, while the average over the
/// utterance, diluted by the frames around the words, can still pass.
fn worst_word_llr(grammar: &Decoded, phone: &Decoded) -> Option<f64> {
    let words: Vec<&Segment> = grammar
        .segments
        .iter()
        .filter(|s| !is_filler(&s.word) && s.frames.1 >= s.frames.0)
        .collect();
    // The phone loop's score of frames `a..=b`: each phone segment counts in the
    // proportion of its frames inside.
    let phone_score = |a: i32, b: i32| -> f64 {
        phone
            .segments
            .iter()
            .filter(|s| s.frames.1 >= s.frames.0 && s.frames.1 >= a && s.frames.0 <= b)
            .map(|s| {
                let n = s.frames.1 - s.frames.0 + 1;
                let k = s.frames.1.min(b) - s.frames.0.max(a) + 1;
                s.ascr as f64 * f64::from(k) / f64::from(n)
            })
            .sum()
    };
    words
        .iter()
        .map(|w| {
            let n = f64::from(w.frames.1 - w.frames.0 + 1);
            (w.ascr as f64 - phone_score(w.frames.0, w.frames.1)) / n
        })
        .reduce(f64::min)
}

/// The scores behind the last result, for tuning and logs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Scores {
    /// The grammar decoder's transcript.
    pub text: String,
    /// Acoustic score of the grammar path (log domain, score units).
    pub grammar_ascr: i64,
    /// Acoustic score of the free phone loop (0 without the second pass).
    pub phone_ascr: i64,
    /// 10 ms frames in the utterance.
    pub frames: u32,
    /// `(grammar_ascr - phone_ascr) / frames` (0 without the second pass, −∞ for a
    /// rejected transcript): near 0 for speech the grammar
    /// explains.
    pub llr_per_frame: f64,
}

/// Rejection thresholds by what a false accept would cost (log-likelihood ratio per
/// frame). Measured on the fixtures (`cargo run --release -p waymark-voice --features
/// pocketsphinx --example asr_scores`): long sentences score lower than one-word
/// answers for the right words, so one threshold either rejects half the requests or
/// lets out-of-grammar speech through as "no". Weighting by consequence keeps every
/// false accept harmless: out-of-grammar speech may become a question ("what can I
/// say") or a request that is then confirmed, never a yes, a no or a cancel.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Thresholds {
    /// Answers, choices, cancel/stop, pause/resume: they act at once. Applied to the
    /// worst-matched word (speech-frame scoring) or to the average (all-frame scoring).
    strict: f64,
    /// Voice settings (faster, louder, less detail): easy to undo.
    settings: f64,
    /// Questions: a false accept makes waymark say something.
    questions: f64,
    /// Requests to go somewhere: confirmed before anything happens.
    requests: f64,
    /// Requests scoring from this up to `requests` are doubtful: reported with a
    /// confidence of 0.25–0.5, which the dialog asks about ("Did you say …?").
    ask_requests: f64,
    /// Acting sentences with a threshold of their own (on the average).
    acting: ActingThresholds,
}

impl Thresholds {
    /// The confidence of a sentence with these scores: the average ratio over the
    /// utterance's frames, and that of its worst-matched word.
    fn confidence(&self, text: &str, llr: f64, worst: f64, acting_by_average: bool) -> f32 {
        let intent = crate::intent::parse(text);
        match intent.stakes() {
            Stakes::Request => {
                let ask = self.ask_requests;
                if llr < self.requests && llr >= ask && ask < self.requests {
                    (0.25 + 0.25 * (llr - ask) / (self.requests - ask)) as f32
                } else {
                    PocketSphinx::confidence(llr, self.requests)
                }
            }
            Stakes::Question => PocketSphinx::confidence(llr, self.questions),
            Stakes::Setting => PocketSphinx::confidence(llr, self.settings),
            Stakes::Acting if acting_by_average => PocketSphinx::confidence(llr, self.strict),
            Stakes::Acting => match self.acting.of(&intent) {
                Some(t) => PocketSphinx::confidence(llr, t.min(-1e-3)),
                // No word of it may be forced: the worst word's ratio decides.
                None => PocketSphinx::confidence(worst, self.strict.min(-1e-3)),
            },
        }
    }
}

/// The PocketSphinx recognizer with garbage-loop rejection.
pub struct PocketSphinx {
    grammar: Decoder,
    /// The second pass and its thresholds.
    phone: Option<(Decoder, Thresholds)>,
    /// The sentences that are accepted.
    phrases: std::collections::HashSet<String>,
    /// Acting sentences judged by the average like the others (the method before the
    /// noise work), not by their worst word.
    acting_by_average: bool,
    in_utterance: bool,
    last: Scores,
}

/// Checks that a model file or directory exists, naming it when it does not.
fn require(path: &Path, what: &str) -> Result<(), AsrError> {
    if path.exists() {
        Ok(())
    } else {
        Err(AsrError::Model(format!(
            "{what} not found: {}",
            path.display()
        )))
    }
}

impl PocketSphinx {
    /// Loads the model of `cfg` (`hmm_dir`, `dict_path`, `phone_lm_path`) restricted to
    /// `grammar`. Missing files are [`AsrError::Model`] naming the path; words missing
    /// from the dictionary are [`AsrError::Grammar`] naming the words.
    pub fn new(cfg: &PocketSphinxConfig, grammar: &Grammar) -> Result<Self, AsrError> {
        require(&cfg.hmm_dir, "acoustic model directory")?;
        for file in ["mdef", "means", "variances", "transition_matrices"] {
            require(&cfg.hmm_dir.join(file), "acoustic model file")?;
        }
        require(&cfg.dict_path, "pronunciation dictionary")?;
        if cfg.reject_below_per_frame.is_some() {
            require(&cfg.phone_lm_path, "phone language model")?;
        }
        if grammar.is_empty() {
            return Err(AsrError::Grammar("the grammar has no sentence".into()));
        }
        let hmm = path_str(&cfg.hmm_dir)?;
        let dict = path_str(&cfg.dict_path)?;
        let common = [("-hmm", hmm), ("-dict", dict), ("-logfn", "/dev/null")];
        let started = std::time::Instant::now();
        let mut g = Decoder::new(&common)?;
        grammar.check_words(|w| g.knows(w))?;
        g.set_jsgf("grammar", &grammar.jsgf())?;
        let phone = match cfg.reject_below_per_frame {
            Some(threshold) => {
                let mut phone_args = common.to_vec();
                phone_args.push(("-allphone", path_str(&cfg.phone_lm_path)?));
                // Context-independent phones and narrower beams: the full triphone loop
                // decoded at several times real time on this machine.
                phone_args.extend([
                    ("-allphone_ci", "yes"),
                    ("-beam", "1e-20"),
                    ("-pbeam", "1e-20"),
                ]);
                Some((
                    Decoder::new(&phone_args)?,
                    Thresholds {
                        strict: threshold,
                        settings: cfg.reject_settings_below_per_frame,
                        questions: cfg.reject_questions_below_per_frame,
                        requests: cfg.reject_requests_below_per_frame,
                        ask_requests: cfg.ask_requests_above_per_frame,
                        acting: cfg.acting_below_per_frame,
                    },
                ))
            }
            None => None,
        };
        tracing::debug!(
            elapsed_ms = started.elapsed().as_millis() as u64,
            words = grammar.words().len(),
            "pocketsphinx loaded"
        );
        Ok(Self {
            grammar: g,
            phone,
            phrases: grammar.phrases().into_iter().collect(),
            acting_by_average: cfg.acting_by_average,
            in_utterance: false,
            last: Scores::default(),
        })
    }

    /// The scores behind the last [`Recognizer::end`].
    pub fn last_scores(&self) -> &Scores {
        &self.last
    }

    /// The confidence of a log-likelihood ratio per frame: 0 below the threshold
    /// (rejected), then linear from 0.5 at the threshold up to 1 at a ratio of 0. An
    /// accepted result is never below 0.5, so the dialog's default `min_confidence`
    /// (0.5) acts on exactly what the recognizer accepts.
    pub fn confidence(llr_per_frame: f64, reject_below: f64) -> f32 {
        if llr_per_frame < reject_below || reject_below >= 0.0 {
            return 0.0;
        }
        let c = 1.0 - llr_per_frame / reject_below;
        (0.5 + 0.5 * c.clamp(0.0, 1.0)) as f32
    }
}

impl Recognizer for PocketSphinx {
    fn name(&self) -> &str {
        "pocketsphinx"
    }

    fn begin(&mut self) -> Result<(), AsrError> {
        // Each decoder closes an utterance still open (an abandoned one, or one that a
        // failure left open) before starting.
        self.in_utterance = false;
        self.grammar.start()?;
        if let Some((p, _)) = &mut self.phone {
            p.start()?;
        }
        self.in_utterance = true;
        Ok(())
    }

    fn feed(&mut self, pcm: &[i16]) -> Result<(), AsrError> {
        if !self.in_utterance {
            self.begin()?;
        }
        self.grammar.process(pcm)?;
        match &mut self.phone {
            Some((p, _)) => p.process(pcm),
            None => Ok(()),
        }
    }

    fn end(&mut self) -> Result<Heard, AsrError> {
        if !self.in_utterance {
            return Ok(Heard {
                text: String::new(),
                confidence: 0.0,
            });
        }
        self.in_utterance = false;
        // End both utterances before looking at either result: a failure of one must
        // not leave the other open.
        let g = self.grammar.finish();
        let p = self.phone.as_mut().map(|(p, t)| (p.finish(), *t));
        let g = g?;
        let in_grammar = self.phrases.contains(&g.text);
        let (phone_ascr, llr_per_frame, worst_word, confidence) = match p {
            Some((p, thresholds)) => {
                let p = p?;
                let (all, worst) = if g.frames == 0 || !in_grammar {
                    (f64::NEG_INFINITY, f64::NEG_INFINITY)
                } else {
                    (
                        (g.ascr - p.ascr) as f64 / f64::from(g.frames),
                        worst_word_llr(&g, &p).unwrap_or(f64::NEG_INFINITY),
                    )
                };
                let c = thresholds.confidence(&g.text, all, worst, self.acting_by_average);
                (p.ascr, all, worst, c)
            }
            None => (0, 0.0, 0.0, if in_grammar { 1.0 } else { 0.0 }),
        };
        let p = Decoded {
            ascr: phone_ascr,
            ..Decoded::default()
        };
        tracing::debug!(
            text = g.text,
            grammar_ascr = g.ascr,
            phone_ascr = p.ascr,
            grammar_score = g.score,
            frames = g.frames,
            llr_per_frame,
            worst_word,
            confidence,
            "pocketsphinx"
        );
        self.last = Scores {
            text: g.text.clone(),
            grammar_ascr: g.ascr,
            phone_ascr: p.ascr,
            frames: g.frames,
            llr_per_frame,
        };
        Ok(Heard {
            text: g.text,
            confidence,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::audio::wav;

    fn fixture(name: &str) -> Vec<i16> {
        let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("../tests/fixtures/wav")
            .join(name);
        wav::read_16k(&path).unwrap().samples
    }

    fn recognizer() -> PocketSphinx {
        let grammar = Grammar::for_sentences(&[
            "yes".to_owned(),
            "no".to_owned(),
            "cancel".to_owned(),
            "where am i".to_owned(),
        ]);
        PocketSphinx::new(&PocketSphinxConfig::default(), &grammar).unwrap()
    }

    /// What `r` hears of `yes` twice in a row, with the scores (PocketSphinx adapts its
    /// cepstral mean from utterance to utterance, so history matters).
    fn twice(r: &mut PocketSphinx, yes: &[i16]) -> Vec<(Heard, Scores)> {
        (0..2)
            .map(|i| {
                let heard = r
                    .recognize(yes)
                    .unwrap_or_else(|e| panic!("utterance {i} after the failure: {e}"));
                (heard, r.last_scores().clone())
            })
            .collect()
    }

    /// The defect: `end()` gave up at the grammar decoder's failure and left the phone
    /// decoder in its utterance, so the library refused every later start. Fails on the
    /// code before the fix (every later utterance is an error). After a failed end the
    /// next utterances decode exactly as after a `cancel` that ended normally.
    #[test]
    fn a_failed_end_does_not_break_the_next_utterance() {
        let yes = fixture("en-us-190-yes-clean.wav");
        let cancel = fixture("en-us-130-cancel-clean.wav");
        let mut normal = recognizer();
        assert_eq!(normal.recognize(&cancel).unwrap().text, "cancel");
        let expected = twice(&mut normal, &yes);
        assert_eq!(expected[0].0.text, "yes");

        for failing in ["grammar", "phone"] {
            let mut r = recognizer();
            r.begin().unwrap();
            r.feed(&cancel).unwrap();
            match failing {
                "grammar" => r.grammar.fail_next_finish = true,
                _ => r.phone.as_mut().unwrap().0.fail_next_finish = true,
            }
            assert!(matches!(r.end(), Err(AsrError::Decode(_))));
            assert_eq!(
                twice(&mut r, &yes),
                expected,
                "after a failed {failing} end"
            );
        }
    }

    /// An utterance abandoned half-way (begin, feed, begin again) is closed as if it had
    /// ended, and the next one decodes as after a normal one.
    #[test]
    fn an_abandoned_utterance_is_closed() {
        let yes = fixture("en-us-190-yes-clean.wav");
        let cancel = fixture("en-us-130-cancel-clean.wav");
        let mut normal = recognizer();
        normal.recognize(&cancel).unwrap();
        let expected = twice(&mut normal, &yes);
        let mut r = recognizer();
        r.begin().unwrap();
        r.feed(&cancel).unwrap();
        assert_eq!(twice(&mut r, &yes), expected);
    }
}
