//! espeak-ng through its C library (feature `espeak`): text → 22 050 Hz mono [`Pcm`].
//!
//! Requires `libespeak-ng-dev` (and `clang` for bindgen) to build, `espeak-ng-data` to run.
//! libespeak-ng keeps one global state (voice, rate, callback), so the process has one
//! engine behind a [`Mutex`]; every [`EspeakSynthesizer`] sets its own voice, rate and
//! pitch on each call, so several with different voices can be used from several threads.
#![allow(unsafe_code)]

use std::ffi::{CString, c_int, c_short};
use std::ptr;
use std::sync::{Mutex, OnceLock};

use espeakng_sys as es;

use super::{SpeakError, Synthesizer, VoiceSettings};
use crate::audio::Pcm;

/// espeak-ng's normal pitch (its scale is 0–100).
const NORMAL_PITCH: c_int = 50;

/// The one initialised library; holds its output rate.
struct Engine {
    sample_rate: u32,
}

static ENGINE: OnceLock<Result<Mutex<Engine>, String>> = OnceLock::new();

fn engine() -> Result<&'static Mutex<Engine>, SpeakError> {
    ENGINE
        .get_or_init(|| {
            // SAFETY: called once (OnceLock); a null path selects the installed
            // espeak-ng-data; synchronous mode makes espeak_Synth call our callback on the
            // calling thread before it returns.
            let rate = unsafe {
                es::espeak_Initialize(
                    es::espeak_AUDIO_OUTPUT_AUDIO_OUTPUT_SYNCHRONOUS,
                    0,
                    ptr::null(),
                    0,
                )
            };
            if rate <= 0 {
                return Err(format!(
                    "libespeak-ng failed to initialise (code {rate}); is espeak-ng-data installed?"
                ));
            }
            // SAFETY: `collect` matches the callback type the library expects and only
            // touches the buffer passed through `user_data`.
            unsafe { es::espeak_SetSynthCallback(Some(collect)) };
            tracing::debug!(sample_rate = rate, "libespeak-ng initialised");
            Ok(Mutex::new(Engine {
                sample_rate: rate as u32,
            }))
        })
        .as_ref()
        .map_err(|e| SpeakError::init("espeak", e.clone()))
}

/// The synth callback: appends each chunk of samples to the `Vec<i16>` in `user_data`.
unsafe extern "C" fn collect(wav: *mut c_short, n: c_int, events: *mut es::espeak_EVENT) -> c_int {
    if wav.is_null() || n <= 0 || events.is_null() {
        return 0;
    }
    // SAFETY: `events` is the non-null event list of this chunk; every event carries the
    // `user_data` given to espeak_Synth, which is a `*mut Vec<i16>` that `synthesize`
    // keeps alive and borrows exclusively (under the engine lock) until espeak_Synth
    // returns.
    let buf = unsafe { (*events).user_data.cast::<Vec<i16>>() };
    if buf.is_null() {
        return 0;
    }
    // SAFETY: the library hands `n` valid samples at `wav`; `buf` is valid as above.
    unsafe { (*buf).extend_from_slice(std::slice::from_raw_parts(wav, n as usize)) };
    0 // go on
}

/// A [`Synthesizer`] on libespeak-ng: one voice, rate and pitch.
#[derive(Debug, Clone)]
pub struct EspeakSynthesizer {
    voice: CString,
    rate_wpm: u32,
    pitch: Option<u8>,
    sample_rate: u32,
    /// The wearer's changes to rate and volume.
    adjust: super::VoiceAdjust,
}

impl EspeakSynthesizer {
    /// A synthesizer with `cfg`'s voice, rate (clamped to 80–450 words per minute) and
    /// pitch.
    ///
    /// Errors: [`SpeakError::Init`] when the library cannot start or the voice is unknown
    /// (`espeak-ng --voices` lists them).
    pub fn new(cfg: &VoiceSettings) -> Result<Self, SpeakError> {
        let sample_rate = {
            let eng = lock(engine()?)?;
            eng.sample_rate
        };
        let mut synth = Self {
            voice: CString::default(),
            rate_wpm: cfg.clamped_rate_wpm(),
            pitch: cfg.clamped_pitch(),
            sample_rate,
            adjust: super::VoiceAdjust::default(),
        };
        synth.set_voice(&cfg.voice)?;
        Ok(synth)
    }

    /// Switches to `voice`, checking that the library knows it.
    ///
    /// Errors: [`SpeakError::Init`] naming the voice when it is unknown.
    pub fn set_voice(&mut self, voice: &str) -> Result<(), SpeakError> {
        let c = CString::new(voice).map_err(|_| {
            SpeakError::init("espeak", format!("espeak-ng voice {voice:?} contains NUL"))
        })?;
        let _eng = lock(engine()?)?;
        apply_voice(&c)?;
        self.voice = c;
        Ok(())
    }

    /// Sets the rate in words per minute (clamped to 80–450).
    pub fn set_rate_wpm(&mut self, rate_wpm: u32) {
        self.rate_wpm = rate_wpm.clamp(super::MIN_RATE_WPM, super::MAX_RATE_WPM);
    }

    /// The rate in words per minute.
    pub fn rate_wpm(&self) -> u32 {
        self.rate_wpm
    }

    /// The voice name.
    pub fn voice(&self) -> &str {
        self.voice.to_str().unwrap_or("")
    }

    /// The output rate, Hz (22 050 with the Debian data).
    pub fn sample_rate(&self) -> u32 {
        self.sample_rate
    }
}

fn lock(m: &'static Mutex<Engine>) -> Result<std::sync::MutexGuard<'static, Engine>, SpeakError> {
    // A panic while holding the lock cannot leave the C library half-configured in a way
    // that matters: every call sets voice, rate and pitch again.
    Ok(m.lock().unwrap_or_else(std::sync::PoisonError::into_inner))
}

/// Sets the library's voice; the caller holds the engine lock.
fn apply_voice(voice: &CString) -> Result<(), SpeakError> {
    // SAFETY: `voice` is a valid NUL-terminated string; the caller holds the engine lock,
    // so no other thread uses the library meanwhile.
    let err = unsafe { es::espeak_SetVoiceByName(voice.as_ptr()) };
    if err != es::espeak_ERROR_EE_OK {
        return Err(SpeakError::init(
            "espeak",
            format!(
                "espeak-ng has no voice {:?} (error {err}); `espeak-ng --voices` lists them",
                voice.to_string_lossy()
            ),
        ));
    }
    Ok(())
}

/// Sets one parameter; the caller holds the engine lock.
fn set_parameter(param: es::espeak_PARAMETER, value: c_int) -> Result<(), SpeakError> {
    // SAFETY: plain values; the caller holds the engine lock.
    let err = unsafe { es::espeak_SetParameter(param, value, 0) };
    if err != es::espeak_ERROR_EE_OK {
        return Err(SpeakError::speak(
            "espeak",
            format!("espeak-ng refused parameter {param} = {value} (error {err})"),
        ));
    }
    Ok(())
}

impl Synthesizer for EspeakSynthesizer {
    fn name(&self) -> &str {
        "espeak"
    }

    fn adjust(&mut self, voice: super::VoiceAdjust) {
        self.adjust = voice;
    }

    fn synthesize(&mut self, text: &str) -> Result<Pcm, SpeakError> {
        let c = CString::new(text.replace('\0', " ")).map_err(|e| SpeakError::Speak {
            backend: "espeak",
            reason: "the text cannot be passed to espeak-ng".to_owned(),
            source: Some(Box::new(e)),
        })?;
        let eng = lock(engine()?)?;
        apply_voice(&self.voice)?;
        let rate = (self.rate_wpm as f32 * self.adjust.rate).round() as u32;
        let rate = rate.clamp(super::MIN_RATE_WPM, super::MAX_RATE_WPM);
        set_parameter(es::espeak_PARAMETER_espeakRATE, rate as c_int)?;
        set_parameter(
            es::espeak_PARAMETER_espeakVOLUME,
            (100.0 * self.adjust.volume).round().clamp(0.0, 200.0) as c_int,
        )?;
        set_parameter(
            es::espeak_PARAMETER_espeakPITCH,
            self.pitch.map_or(NORMAL_PITCH, c_int::from),
        )?;
        let mut buf: Vec<i16> = Vec::with_capacity(text.len() * 1_500);
        let size = c.as_bytes_with_nul().len();
        // SAFETY: `c` is NUL-terminated and `size` bytes long including the NUL; in
        // synchronous mode espeak_Synth runs the callback on this thread and returns only
        // when done, so `buf` (passed as user_data) outlives every use of it, and the
        // engine lock keeps other threads out of the library.
        let err = unsafe {
            es::espeak_Synth(
                c.as_ptr().cast(),
                size,
                0,
                es::espeak_POSITION_TYPE_POS_CHARACTER,
                0,
                es::espeakCHARS_UTF8,
                ptr::null_mut(),
                (&mut buf as *mut Vec<i16>).cast(),
            )
        };
        // SAFETY: no arguments; waits for nothing in synchronous mode but is harmless.
        unsafe { es::espeak_Synchronize() };
        if err != es::espeak_ERROR_EE_OK {
            return Err(SpeakError::speak(
                "espeak",
                format!("espeak-ng failed to synthesise {text:?} (error {err})"),
            ));
        }
        Ok(Pcm::new(buf, eng.sample_rate))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rate_is_clamped() {
        let mut s = EspeakSynthesizer::new(&VoiceSettings::default()).unwrap();
        s.set_rate_wpm(10);
        assert_eq!(s.rate_wpm(), 80);
        s.set_rate_wpm(1000);
        assert_eq!(s.rate_wpm(), 450);
        assert_eq!(s.voice(), "en-us");
        assert_eq!(s.sample_rate(), 22_050);
    }
}
