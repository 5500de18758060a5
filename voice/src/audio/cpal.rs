//! Live audio devices through `cpal` (ALSA on Linux): the [`Microphone`] delivers 16 kHz
//! mono chunks, the [`Playback`] plays [`Pcm`] buffers and can be cut off, and the
//! [`PlaybackSpeaker`] joins a [`Synthesizer`] to a [`Playback`] as a [`Speaker`].
//!
//! Devices are named as in the configuration: `None` or `"default"` is the system's default
//! device; anything else is a cpal device id (`"alsa:null"`, `"alsa:plughw:CARD=USB,DEV=0"`),
//! a bare ALSA PCM name (`"voicetest"`, `"plughw:1,0"`) or a device's description
//! (`"voice test"`). A name that matches nothing gives [`AudioError::Device`] with the list
//! of devices there are.
//!
//! Streams run on cpal's own device threads (`cpal_alsa_in`, `cpal_alsa_out`); all
//! conversion (to mono, to 16 kHz, to `i16`) happens there, in the callback. A lost device
//! (an unplugged USB microphone) is reported by the next [`Microphone::recv_timeout`] or
//! [`Playback::play`] as [`AudioError::Device`], never by a panic or a silent wait.
//!
//! Headless machines have no sound card: `alsa:null` always exists (zeros in, output
//! discarded), and `packaging/alsa/asoundrc.file` makes a device that captures from a raw
//! file and plays into a WAV file. Both are unclocked: they run as fast as the consumer, so
//! tests count samples and never sleep; with [`MicrophoneOptions::paced`] and
//! [`PlaybackOptions::paced`] they keep real time instead, like a sound card.

use std::collections::VecDeque;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard};
use std::time::{Duration, Instant};

use cpal::traits::{DeviceTrait, HostTrait, StreamTrait};
use cpal::{SampleFormat, SizedSample, StreamConfig, SupportedStreamConfigRange};

use super::streaming::StreamResampler;
use super::{AudioError, Pcm, RATE_HZ, resample};
use crate::speech::{SpeakError, Speaker, Synthesizer};

/// Which way a device is used, for lookups and messages.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Direction {
    Input,
    Output,
}

impl Direction {
    fn noun(self) -> &'static str {
        match self {
            Self::Input => "input",
            Self::Output => "output",
        }
    }
}

/// The audio devices of this machine, as `id — description` lines, sorted: what
/// [`AudioError::Device`] lists when a name matches nothing, and what a rig's set-up
/// prints to choose `input` and `output`.
pub fn device_list() -> Vec<String> {
    let host = cpal::default_host();
    let mut list: Vec<String> = match host.devices() {
        Ok(devices) => devices.map(|d| describe(&d)).collect(),
        Err(e) => vec![format!("(cannot list devices: {e})")],
    };
    list.sort();
    list
}

fn describe(device: &cpal::Device) -> String {
    let id = device
        .id()
        .map(|id| id.to_string())
        .unwrap_or_else(|_| "?".into());
    let desc = device
        .description()
        .map(|d| d.name().lines().next().unwrap_or_default().to_owned())
        .unwrap_or_default();
    let dir = match (device.supports_input(), device.supports_output()) {
        (true, true) => "in/out",
        (true, false) => "in",
        (false, true) => "out",
        (false, false) => "-",
    };
    format!("{id} ({dir}) {desc}")
}

/// Finds the device called `name` (see the module docs for the forms a name takes).
fn find_device(name: Option<&str>, dir: Direction) -> Result<(cpal::Device, String), AudioError> {
    let host = cpal::default_host();
    let name = name.map(str::trim).filter(|n| !n.is_empty());
    let found = match name {
        None | Some("default") => match dir {
            Direction::Input => host.default_input_device(),
            Direction::Output => host.default_output_device(),
        },
        Some(name) => {
            let by_id = name
                .parse::<cpal::DeviceId>()
                .ok()
                .and_then(|id| host.device_by_id(&id))
                .or_else(|| host.device_by_id(&cpal::DeviceId::new(host.id(), name)));
            by_id.or_else(|| {
                host.devices().ok().and_then(|mut all| {
                    all.find(|d| {
                        d.description().is_ok_and(|desc| {
                            desc.name()
                                .lines()
                                .next()
                                .is_some_and(|first| first.trim().eq_ignore_ascii_case(name))
                        })
                    })
                })
            })
        }
    };
    let label = name.unwrap_or("default").to_owned();
    match found {
        // Whether it has this direction shows when its configurations are listed: cpal's
        // own flag is not reliable for the `default` device.
        Some(device) => Ok((device, label)),
        None => Err(AudioError::Device(format!(
            "no {} device \"{label}\"; devices: {}",
            dir.noun(),
            device_list().join(", ")
        ))),
    }
}

/// Sample formats we convert, best first.
const FORMATS: [SampleFormat; 7] = [
    SampleFormat::I16,
    SampleFormat::F32,
    SampleFormat::I32,
    SampleFormat::F64,
    SampleFormat::U16,
    SampleFormat::U8,
    SampleFormat::I8,
];

/// Picks the stream configuration: a format we convert (i16, then f32, then others), the
/// rate closest to what we want without resampling if possible, then the fewest channels.
fn choose_config(
    ranges: impl Iterator<Item = SupportedStreamConfigRange>,
    rates: &[u32],
) -> Option<(StreamConfig, SampleFormat)> {
    let rate_for = |r: &SupportedStreamConfigRange| -> (usize, u32) {
        for (rank, &rate) in rates.iter().enumerate() {
            if r.min_sample_rate() <= rate && rate <= r.max_sample_rate() {
                return (rank, rate);
            }
        }
        // Nothing we asked for: the rate nearest to the first choice.
        let want = rates.first().copied().unwrap_or(RATE_HZ);
        let rate = want.clamp(r.min_sample_rate(), r.max_sample_rate());
        (rates.len(), rate)
    };
    ranges
        .filter_map(|r| {
            let format_rank = FORMATS.iter().position(|f| *f == r.sample_format())?;
            let tier = usize::from(format_rank >= 2);
            let (rate_rank, rate) = rate_for(&r);
            let key = (tier, rate_rank, r.channels(), format_rank);
            Some((key, r, rate))
        })
        .filter(|(_, r, _)| r.channels() > 0)
        .min_by_key(|(key, _, _)| *key)
        .map(|(_, r, rate)| {
            let format = r.sample_format();
            (r.with_sample_rate(rate).config(), format)
        })
}

/// A device that was found but would not open or start; the list helps choose another.
fn device_error(label: &str, what: &str, e: impl std::fmt::Display) -> AudioError {
    AudioError::Device(format!(
        "\"{label}\": {what}: {e}; devices: {}",
        device_list().join(", ")
    ))
}

/// Whether a stream error ends the stream (the device is gone) or is a glitch to count.
fn is_fatal(kind: cpal::ErrorKind) -> bool {
    use cpal::ErrorKind as K;
    matches!(
        kind,
        K::DeviceNotAvailable | K::StreamInvalidated | K::HostUnavailable | K::PermissionDenied
    )
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    // A panic while holding the lock cannot leave these plain buffers inconsistent.
    m.lock().unwrap_or_else(std::sync::PoisonError::into_inner)
}

/// Counts glitches and logs the first and then every power of two, so a broken device
/// cannot flood the log.
fn note_glitch(counter: &AtomicU64, label: &str, e: &cpal::Error) {
    let n = counter.fetch_add(1, Ordering::Relaxed) + 1;
    if n.is_power_of_two() {
        tracing::warn!(device = label, count = n, "audio stream glitch: {e}");
    }
}

/// A software clock for unclocked devices (files, `alsa:null`): holds the device thread
/// back so that frames pass at the device rate in real time, as on a sound card.
#[derive(Debug)]
struct Pacer {
    rate_hz: u32,
    start: Option<Instant>,
    frames: u64,
}

impl Pacer {
    fn new(rate_hz: u32) -> Self {
        Self {
            rate_hz: rate_hz.max(1),
            start: None,
            frames: 0,
        }
    }

    /// Waits until `frames` more frames would have passed on a real device.
    fn pass(&mut self, frames: usize) {
        let start = *self.start.get_or_insert_with(Instant::now);
        self.frames += frames as u64;
        let due = start + Duration::from_secs_f64(self.frames as f64 / f64::from(self.rate_hz));
        let now = Instant::now();
        if due > now {
            std::thread::sleep(due - now);
        }
    }
}

// ---------------------------------------------------------------------------------------
// Capture

/// How a [`Microphone`] is opened; [`MicrophoneOptions::default`] suits a live microphone.
#[derive(Clone, Debug, PartialEq)]
pub struct MicrophoneOptions {
    /// Run the device at this rate (it must support it) instead of choosing one; the
    /// chunks are still 16 kHz. `None`: 16 kHz if the device has it, else 48, 32, 44.1 kHz…
    pub device_rate_hz: Option<u32>,
    /// Chunks kept for a slow consumer, in seconds of 16 kHz audio; beyond it the oldest
    /// are dropped and counted ([`Microphone::dropped_samples`]).
    pub queue_secs: f64,
    /// Make the device wait for the consumer instead of dropping. Only for unclocked
    /// devices (files, `alsa:null`, tests): a live microphone would overrun.
    pub wait_when_full: bool,
    /// Pace an unclocked device (files, `alsa:null`) to real time in software, so that a
    /// file plays the part of a live microphone. Never for a sound card, which has its own
    /// clock.
    pub paced: bool,
}

impl Default for MicrophoneOptions {
    fn default() -> Self {
        Self {
            device_rate_hz: None,
            queue_secs: 2.0,
            wait_when_full: false,
            paced: false,
        }
    }
}

/// What the capture callback shares with the [`Microphone`].
struct Capture {
    state: Mutex<CaptureState>,
    ready: Condvar,
    space: Condvar,
    dropped: AtomicU64,
    glitches: AtomicU64,
    label: String,
}

struct CaptureState {
    chunks: VecDeque<Vec<i16>>,
    queued: usize,
    capacity: usize,
    wait_when_full: bool,
    /// The stream's end: the device was lost (the message), sticky.
    failed: Option<String>,
    /// The [`Microphone`] is being dropped: never wait for space again.
    closed: bool,
}

impl Capture {
    fn push(&self, chunk: Vec<i16>) {
        if chunk.is_empty() {
            return;
        }
        let mut st = lock(&self.state);
        if st.wait_when_full {
            while !st.closed && st.queued + chunk.len() > st.capacity && st.queued > 0 {
                st = self
                    .space
                    .wait(st)
                    .unwrap_or_else(std::sync::PoisonError::into_inner);
            }
            if st.closed {
                return;
            }
        } else {
            let mut dropped = 0;
            while st.queued + chunk.len() > st.capacity {
                let Some(old) = st.chunks.pop_front() else {
                    break;
                };
                st.queued -= old.len();
                dropped += old.len() as u64;
            }
            if dropped > 0 {
                let before = self.dropped.fetch_add(dropped, Ordering::Relaxed);
                // Log when the total crosses a second of audio, not every time.
                if before / u64::from(RATE_HZ) != (before + dropped) / u64::from(RATE_HZ)
                    || before == 0
                {
                    tracing::warn!(
                        device = %self.label,
                        dropped_samples = before + dropped,
                        "microphone consumer too slow: oldest audio dropped"
                    );
                }
            }
        }
        st.queued += chunk.len();
        st.chunks.push_back(chunk);
        drop(st);
        self.ready.notify_one();
    }

    fn on_error(&self, e: cpal::Error) {
        if is_fatal(e.kind()) {
            let msg = format!("microphone \"{}\" was lost: {e}", self.label);
            tracing::error!(device = %self.label, "{msg}");
            let mut st = lock(&self.state);
            st.failed.get_or_insert(msg);
            drop(st);
            self.ready.notify_all();
        } else {
            note_glitch(&self.glitches, &self.label, &e);
        }
    }
}

/// Converts device samples to 16 kHz mono `i16` in the callback thread.
struct Converter {
    channels: usize,
    resampler: Option<StreamResampler>,
    mono: Vec<f32>,
    out: Vec<f32>,
}

impl Converter {
    fn convert<T>(&mut self, data: &[T]) -> Vec<i16>
    where
        T: cpal::Sample,
        f32: cpal::FromSample<T>,
    {
        self.mono.clear();
        let scale = 1.0 / self.channels as f32;
        for frame in data.chunks_exact(self.channels) {
            let sum: f32 = frame.iter().map(|s| s.to_sample::<f32>()).sum();
            self.mono.push(sum * scale);
        }
        let samples: &[f32] = match &mut self.resampler {
            Some(rs) => {
                self.out.clear();
                rs.process(&self.mono, &mut self.out);
                &self.out
            }
            None => &self.mono,
        };
        samples.iter().map(|&v| to_i16(v)).collect()
    }
}

fn to_i16(v: f32) -> i16 {
    (v * 32768.0).round().clamp(-32768.0, 32767.0) as i16
}

/// A live microphone delivering 16 kHz mono chunks ([`RATE_HZ`]).
///
/// Dropping it stops the stream.
pub struct Microphone {
    shared: Arc<Capture>,
    stream: Option<cpal::Stream>,
    device_rate_hz: u32,
    device_channels: u16,
}

impl std::fmt::Debug for Microphone {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Microphone")
            .field("device", &self.shared.label)
            .field("device_rate_hz", &self.device_rate_hz)
            .field("device_channels", &self.device_channels)
            .finish_non_exhaustive()
    }
}

impl Microphone {
    /// Opens the input device `device` (`None`: the default) with the default options.
    ///
    /// # Errors
    /// [`AudioError::Device`] if no device has that name (the message lists those there
    /// are), if it has no input, or if it refuses every configuration we can convert.
    pub fn open(device: Option<&str>) -> Result<Self, AudioError> {
        Self::open_with(device, &MicrophoneOptions::default())
    }

    /// Opens the input device `device` with `options`.
    ///
    /// # Errors
    /// As [`Microphone::open`]; also if the device does not support
    /// [`MicrophoneOptions::device_rate_hz`].
    pub fn open_with(
        device: Option<&str>,
        options: &MicrophoneOptions,
    ) -> Result<Self, AudioError> {
        let (device, label) = find_device(device, Direction::Input)?;
        let ranges = device
            .supported_input_configs()
            .map_err(|e| device_error(&label, "cannot list input configurations", e))?;
        let rates: Vec<u32> = match options.device_rate_hz {
            Some(rate) => vec![rate],
            None => vec![RATE_HZ, 48_000, 32_000, 44_100, 96_000, 22_050, 8_000],
        };
        let (config, format) = choose_config(ranges, &rates).ok_or_else(|| {
            AudioError::Device(format!(
                "\"{label}\" offers no input format we can convert (i16, f32, i32, u16, u8)"
            ))
        })?;
        if let Some(rate) = options.device_rate_hz
            && rate != config.sample_rate
        {
            return Err(AudioError::Device(format!(
                "\"{label}\" cannot capture at {rate} Hz"
            )));
        }
        let capacity = (options.queue_secs.max(0.01) * f64::from(RATE_HZ)) as usize;
        let shared = Arc::new(Capture {
            state: Mutex::new(CaptureState {
                chunks: VecDeque::new(),
                queued: 0,
                capacity,
                wait_when_full: options.wait_when_full,
                failed: None,
                closed: false,
            }),
            ready: Condvar::new(),
            space: Condvar::new(),
            dropped: AtomicU64::new(0),
            glitches: AtomicU64::new(0),
            label: label.clone(),
        });
        let converter = Converter {
            channels: usize::from(config.channels.max(1)),
            resampler: (config.sample_rate != RATE_HZ)
                .then(|| StreamResampler::new(config.sample_rate, RATE_HZ)),
            mono: Vec::new(),
            out: Vec::new(),
        };
        let pacer = options.paced.then(|| Pacer::new(config.sample_rate));
        let stream = match format {
            SampleFormat::I16 => build_input::<i16>(&device, config, converter, pacer, &shared),
            SampleFormat::F32 => build_input::<f32>(&device, config, converter, pacer, &shared),
            SampleFormat::I32 => build_input::<i32>(&device, config, converter, pacer, &shared),
            SampleFormat::F64 => build_input::<f64>(&device, config, converter, pacer, &shared),
            SampleFormat::U16 => build_input::<u16>(&device, config, converter, pacer, &shared),
            SampleFormat::U8 => build_input::<u8>(&device, config, converter, pacer, &shared),
            _ => build_input::<i8>(&device, config, converter, pacer, &shared),
        }
        .map_err(|e| device_error(&label, "cannot open for capture", e))?;
        stream
            .play()
            .map_err(|e| device_error(&label, "cannot start capture", e))?;
        tracing::info!(
            device = %label,
            rate_hz = config.sample_rate,
            channels = config.channels,
            format = ?format,
            "microphone open"
        );
        Ok(Self {
            shared,
            stream: Some(stream),
            device_rate_hz: config.sample_rate,
            device_channels: config.channels,
        })
    }

    /// The next chunk of 16 kHz mono audio, waiting at most `timeout`; `Ok(None)` when
    /// nothing came in time. Chunks are as long as the device's periods (a few ms to tens
    /// of ms).
    ///
    /// # Errors
    /// [`AudioError::Device`] once the device is lost (unplugged), after the audio captured
    /// before has been delivered; every later call returns it too. Reopen to retry.
    pub fn recv_timeout(&self, timeout: Duration) -> Result<Option<Vec<i16>>, AudioError> {
        // A timeout too long for an `Instant` (`Duration::MAX`) waits a year at a time.
        let deadline = Instant::now().checked_add(timeout);
        let mut st = lock(&self.shared.state);
        loop {
            if let Some(chunk) = st.chunks.pop_front() {
                st.queued -= chunk.len();
                drop(st);
                self.shared.space.notify_one();
                return Ok(Some(chunk));
            }
            if let Some(msg) = &st.failed {
                return Err(AudioError::Device(msg.clone()));
            }
            let now = Instant::now();
            let left = match deadline {
                Some(d) if now >= d => return Ok(None),
                Some(d) => d - now,
                None => Duration::from_secs(365 * 24 * 3600),
            };
            st = self
                .shared
                .ready
                .wait_timeout(st, left)
                .unwrap_or_else(std::sync::PoisonError::into_inner)
                .0;
        }
    }

    /// Samples (at 16 kHz) dropped because the consumer was too slow, since opening.
    pub fn dropped_samples(&self) -> u64 {
        self.shared.dropped.load(Ordering::Relaxed)
    }

    /// The rate the device runs at, Hz (chunks are always [`RATE_HZ`]).
    pub fn device_rate_hz(&self) -> u32 {
        self.device_rate_hz
    }

    /// The device's channel count (chunks are always mono: the channels' mean).
    pub fn device_channels(&self) -> u16 {
        self.device_channels
    }

    /// The device's name as it was asked for.
    pub fn device_name(&self) -> &str {
        &self.shared.label
    }
}

impl Drop for Microphone {
    fn drop(&mut self) {
        // Release a callback waiting for space before the stream joins its thread.
        lock(&self.shared.state).closed = true;
        self.shared.space.notify_all();
        self.stream.take();
    }
}

fn build_input<T>(
    device: &cpal::Device,
    config: StreamConfig,
    mut converter: Converter,
    mut pacer: Option<Pacer>,
    shared: &Arc<Capture>,
) -> Result<cpal::Stream, cpal::Error>
where
    T: SizedSample + Send + 'static,
    f32: cpal::FromSample<T>,
{
    let channels = usize::from(config.channels.max(1));
    let data_shared = Arc::clone(shared);
    let err_shared = Arc::clone(shared);
    device.build_input_stream::<T, _, _>(
        config,
        move |data: &[T], _: &cpal::InputCallbackInfo| {
            if let Some(p) = &mut pacer {
                p.pass(data.len() / channels);
            }
            data_shared.push(converter.convert(data));
        },
        move |e| err_shared.on_error(e),
        Some(Duration::from_secs(2)),
    )
}

// ---------------------------------------------------------------------------------------
// Playback

/// What the playback callback shares with the [`Playback`].
struct Output {
    state: Mutex<OutputState>,
    glitches: AtomicU64,
    label: String,
}

#[derive(Default)]
struct OutputState {
    /// The current buffer at the device rate, mono.
    samples: Arc<Vec<f32>>,
    /// Frames of it handed to the device.
    pos: usize,
    /// When its first frame was handed to the device.
    started_at: Option<Instant>,
    /// When the device expected that frame to sound.
    sounds_at: Option<Instant>,
    /// The device was lost (the message), sticky.
    failed: Option<String>,
}

impl Output {
    /// Fills one device period; `delay` is how long the device says the period's first
    /// frame takes to sound.
    fn fill<T>(&self, data: &mut [T], channels: usize, delay: Option<Duration>)
    where
        T: cpal::Sample + cpal::FromSample<f32>,
    {
        let mut st = lock(&self.state);
        let remaining = st.samples.len() - st.pos;
        let frames = (data.len() / channels).min(remaining);
        if frames > 0 {
            if st.pos == 0 {
                let now = Instant::now();
                st.started_at = Some(now);
                st.sounds_at = delay.and_then(|d| now.checked_add(d));
            }
            let start = st.pos;
            let src = Arc::clone(&st.samples);
            for (frame, &v) in data
                .chunks_exact_mut(channels)
                .zip(&src[start..start + frames])
            {
                let s = T::from_sample(v);
                frame.iter_mut().for_each(|x| *x = s);
            }
            st.pos += frames;
        }
        drop(st);
        let silence = T::EQUILIBRIUM;
        data[frames * channels..]
            .iter_mut()
            .for_each(|x| *x = silence);
    }

    fn on_error(&self, e: cpal::Error) {
        if is_fatal(e.kind()) {
            let msg = format!("loudspeaker \"{}\" was lost: {e}", self.label);
            tracing::error!(device = %self.label, "{msg}");
            let mut st = lock(&self.state);
            st.failed.get_or_insert(msg);
            st.samples = Arc::new(Vec::new());
            st.pos = 0;
        } else {
            note_glitch(&self.glitches, &self.label, &e);
        }
    }
}

/// A live output device playing one [`Pcm`] buffer at a time.
///
/// Dropping it stops the stream (and finalises a file-backed device's WAV).
pub struct Playback {
    shared: Arc<Output>,
    stream: Option<cpal::Stream>,
    device_rate_hz: u32,
    device_channels: u16,
}

impl std::fmt::Debug for Playback {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Playback")
            .field("device", &self.shared.label)
            .field("device_rate_hz", &self.device_rate_hz)
            .field("device_channels", &self.device_channels)
            .finish_non_exhaustive()
    }
}

/// How a [`Playback`] is opened; [`PlaybackOptions::default`] suits a loudspeaker.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct PlaybackOptions {
    /// Run the device at this rate (it must support it) instead of choosing one.
    /// `None`: 48 kHz if the device has it, else 44.1, 16, 22.05 kHz…
    pub device_rate_hz: Option<u32>,
    /// Pace an unclocked device (files, `alsa:null`) to real time in software, so that a
    /// file device's WAV grows at the device rate, not as fast as the disk allows. Never
    /// for a sound card, which has its own clock.
    pub paced: bool,
}

impl Playback {
    /// Opens the output device `device` (`None`: the default) with the default options:
    /// 48 kHz if it has it (else 44.1, 16, 22.05 kHz…), the fewest channels it offers.
    ///
    /// # Errors
    /// [`AudioError::Device`] if no device has that name (the message lists those there
    /// are), if it has no output, or if it refuses every configuration we can convert.
    pub fn open(device: Option<&str>) -> Result<Self, AudioError> {
        Self::open_with(device, &PlaybackOptions::default())
    }

    /// Opens the output device `device` with `options`.
    ///
    /// # Errors
    /// As [`Playback::open`]; also if the device does not support
    /// [`PlaybackOptions::device_rate_hz`].
    pub fn open_with(device: Option<&str>, options: &PlaybackOptions) -> Result<Self, AudioError> {
        let rate_hz = options.device_rate_hz;
        let (device, label) = find_device(device, Direction::Output)?;
        let ranges = device
            .supported_output_configs()
            .map_err(|e| device_error(&label, "cannot list output configurations", e))?;
        let rates: Vec<u32> = match rate_hz {
            Some(rate) => vec![rate],
            None => vec![48_000, 44_100, RATE_HZ, 22_050, 32_000, 96_000],
        };
        let (config, format) = choose_config(ranges, &rates).ok_or_else(|| {
            AudioError::Device(format!(
                "\"{label}\" offers no output format we can convert (i16, f32, i32, u16, u8)"
            ))
        })?;
        if let Some(rate) = rate_hz
            && rate != config.sample_rate
        {
            return Err(AudioError::Device(format!(
                "\"{label}\" cannot play at {rate} Hz"
            )));
        }
        let shared = Arc::new(Output {
            state: Mutex::new(OutputState::default()),
            glitches: AtomicU64::new(0),
            label: label.clone(),
        });
        let pacer = options.paced.then(|| Pacer::new(config.sample_rate));
        let stream = match format {
            SampleFormat::I16 => build_output::<i16>(&device, config, pacer, &shared),
            SampleFormat::F32 => build_output::<f32>(&device, config, pacer, &shared),
            SampleFormat::I32 => build_output::<i32>(&device, config, pacer, &shared),
            SampleFormat::F64 => build_output::<f64>(&device, config, pacer, &shared),
            SampleFormat::U16 => build_output::<u16>(&device, config, pacer, &shared),
            SampleFormat::U8 => build_output::<u8>(&device, config, pacer, &shared),
            _ => build_output::<i8>(&device, config, pacer, &shared),
        }
        .map_err(|e| device_error(&label, "cannot open for playback", e))?;
        stream
            .play()
            .map_err(|e| device_error(&label, "cannot start playback", e))?;
        tracing::info!(
            device = %label,
            rate_hz = config.sample_rate,
            channels = config.channels,
            format = ?format,
            "loudspeaker open"
        );
        Ok(Self {
            shared,
            stream: Some(stream),
            device_rate_hz: config.sample_rate,
            device_channels: config.channels,
        })
    }

    /// Starts playing `pcm` (resampled to the device rate, copied to every channel),
    /// cutting off what was playing; returns at once.
    ///
    /// # Errors
    /// [`AudioError::Device`] if the device was lost (every later call too; reopen to
    /// retry); [`AudioError::Resample`] if `pcm`'s rate cannot be converted.
    pub fn play(&mut self, pcm: &Pcm) -> Result<(), AudioError> {
        if let Some(msg) = &lock(&self.shared.state).failed {
            return Err(AudioError::Device(msg.clone()));
        }
        let at_rate = if pcm.sample_rate == self.device_rate_hz {
            None
        } else {
            Some(resample::to_rate(pcm, self.device_rate_hz)?)
        };
        let samples: Vec<f32> = at_rate
            .as_ref()
            .unwrap_or(pcm)
            .samples
            .iter()
            .map(|&s| f32::from(s) / 32768.0)
            .collect();
        let mut st = lock(&self.shared.state);
        st.samples = Arc::new(samples);
        st.pos = 0;
        st.started_at = None;
        st.sounds_at = None;
        Ok(())
    }

    /// Why the device stopped working (unplugged, its stream failed), once it has: a
    /// lost device stays lost, reopen it to retry.
    pub fn failed(&self) -> Option<String> {
        lock(&self.shared.state).failed.clone()
    }

    /// Cuts off what is playing (the device plays silence from its next period).
    pub fn stop(&mut self) {
        let mut st = lock(&self.shared.state);
        st.samples = Arc::new(Vec::new());
        st.pos = 0;
    }

    /// True until the last frame of the current buffer has been handed to the device
    /// (the device's own buffer, a few tens of ms, is still to sound then).
    pub fn is_playing(&self) -> bool {
        let st = lock(&self.shared.state);
        st.pos < st.samples.len()
    }

    /// When the first frame of the buffer last given to [`Playback::play`] was handed to the
    /// device; `None` before that (or after [`Playback::stop`] cut it off before it began).
    pub fn started_at(&self) -> Option<Instant> {
        lock(&self.shared.state).started_at
    }

    /// When the first frame of that buffer is (or was) heard: [`Playback::started_at`] plus
    /// the delay the device reported for it (its buffered frames); `None` if the device
    /// reports no delay. For measuring the latency from a decision to sound.
    pub fn sounds_at(&self) -> Option<Instant> {
        lock(&self.shared.state).sounds_at
    }

    /// Frames of the current buffer handed to the device so far (at the device rate).
    pub fn frames_played(&self) -> usize {
        lock(&self.shared.state).pos
    }

    /// The rate the device runs at, Hz.
    pub fn device_rate_hz(&self) -> u32 {
        self.device_rate_hz
    }

    /// The device's channel count (every channel plays the same mono signal).
    pub fn device_channels(&self) -> u16 {
        self.device_channels
    }

    /// The device's name as it was asked for.
    pub fn device_name(&self) -> &str {
        &self.shared.label
    }
}

impl Drop for Playback {
    fn drop(&mut self) {
        self.stream.take();
    }
}

fn build_output<T>(
    device: &cpal::Device,
    config: StreamConfig,
    mut pacer: Option<Pacer>,
    shared: &Arc<Output>,
) -> Result<cpal::Stream, cpal::Error>
where
    T: SizedSample + cpal::FromSample<f32> + Send + 'static,
{
    let channels = usize::from(config.channels.max(1));
    let data_shared = Arc::clone(shared);
    let err_shared = Arc::clone(shared);
    device.build_output_stream::<T, _, _>(
        config,
        move |data: &mut [T], info: &cpal::OutputCallbackInfo| {
            if let Some(p) = &mut pacer {
                p.pass(data.len() / channels);
            }
            let ts = info.timestamp();
            data_shared.fill(
                data,
                channels,
                ts.playback.checked_duration_since(ts.callback),
            );
        },
        move |e| err_shared.on_error(e),
        Some(Duration::from_secs(2)),
    )
}

// ---------------------------------------------------------------------------------------
// Speaker

/// A [`Speaker`] that synthesises each prompt to a buffer and plays it on a [`Playback`]:
/// the live-mode speaker for espeak-ng (or any [`Synthesizer`]).
pub struct PlaybackSpeaker {
    synth: Box<dyn Synthesizer>,
    out: Playback,
    name: String,
}

impl std::fmt::Debug for PlaybackSpeaker {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PlaybackSpeaker")
            .field("name", &self.name)
            .field("out", &self.out)
            .finish_non_exhaustive()
    }
}

impl PlaybackSpeaker {
    /// Speaks with `synth` through `out`.
    pub fn new(synth: Box<dyn Synthesizer>, out: Playback) -> Self {
        let name = format!("{} on {}", synth.name(), out.device_name());
        Self { synth, out, name }
    }

    /// The playback, e.g. for [`Playback::started_at`] when measuring latency.
    pub fn playback(&self) -> &Playback {
        &self.out
    }
}

impl Speaker for PlaybackSpeaker {
    fn name(&self) -> &str {
        &self.name
    }

    /// Cuts off what is playing, synthesises `text` and starts playing it.
    ///
    /// # Errors
    /// [`SpeakError::Speak`] if synthesis fails or the device was lost.
    fn speak(&mut self, text: &str) -> Result<(), SpeakError> {
        self.out.stop();
        let pcm = self.synth.synthesize(text)?;
        self.out.play(&pcm).map_err(|e| SpeakError::Speak {
            backend: "espeak",
            reason: "cannot play the prompt".to_owned(),
            source: Some(Box::new(e)),
        })
    }

    fn is_speaking(&mut self) -> bool {
        self.out.is_playing()
    }

    fn stop(&mut self) -> Result<(), SpeakError> {
        self.out.stop();
        Ok(())
    }

    fn check(&mut self) -> Result<(), SpeakError> {
        match self.out.failed() {
            None => Ok(()),
            Some(reason) => Err(SpeakError::Speak {
                backend: "espeak",
                reason,
                source: None,
            }),
        }
    }

    fn adjust(&mut self, voice: crate::speech::VoiceAdjust) {
        self.synth.adjust(voice);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn range(ch: u16, min: u32, max: u32, f: SampleFormat) -> SupportedStreamConfigRange {
        SupportedStreamConfigRange::new(ch, min, max, cpal::SupportedBufferSize::Unknown, f)
    }

    #[test]
    fn config_prefers_16k_then_mono_then_i16() {
        let ranges = [
            range(2, 8_000, 48_000, SampleFormat::I16),
            range(1, 44_100, 48_000, SampleFormat::I16),
            range(1, 8_000, 48_000, SampleFormat::F32),
            range(1, 8_000, 48_000, SampleFormat::I16),
            range(1, 8_000, 48_000, SampleFormat::DsdU8),
        ];
        let rates = [16_000, 48_000];
        let (c, f) = choose_config(ranges.into_iter(), &rates).expect("a config");
        assert_eq!(
            (c.sample_rate, c.channels, f),
            (16_000, 1, SampleFormat::I16)
        );
        // A USB microphone with 48 kHz stereo only.
        let (c, f) = choose_config(
            [range(2, 48_000, 48_000, SampleFormat::I32)].into_iter(),
            &rates,
        )
        .expect("a config");
        assert_eq!(
            (c.sample_rate, c.channels, f),
            (48_000, 2, SampleFormat::I32)
        );
        // Formats we do not convert are never chosen.
        assert!(
            choose_config(
                [range(1, 16_000, 16_000, SampleFormat::DsdU8)].into_iter(),
                &rates
            )
            .is_none()
        );
    }

    #[test]
    fn converter_mixes_to_mono_and_scales() {
        let mut c = Converter {
            channels: 2,
            resampler: None,
            mono: Vec::new(),
            out: Vec::new(),
        };
        assert_eq!(
            c.convert::<i16>(&[1000, 3000, -32768, -32768]),
            vec![2000, -32768]
        );
        assert_eq!(c.convert::<f32>(&[0.5, 0.5, 2.0, 2.0]), vec![16384, 32767]);
    }

    fn capture(capacity: usize, wait_when_full: bool) -> Capture {
        Capture {
            state: Mutex::new(CaptureState {
                chunks: VecDeque::new(),
                queued: 0,
                capacity,
                wait_when_full,
                failed: None,
                closed: false,
            }),
            ready: Condvar::new(),
            space: Condvar::new(),
            dropped: AtomicU64::new(0),
            glitches: AtomicU64::new(0),
            label: "test".into(),
        }
    }

    #[test]
    fn overflow_drops_the_oldest_and_counts() {
        let cap = capture(10, false);
        for i in 0..5 {
            cap.push(vec![i; 4]);
        }
        let st = lock(&cap.state);
        assert_eq!(
            st.chunks.iter().map(|c| c[0]).collect::<Vec<_>>(),
            vec![3, 4]
        );
        assert_eq!(cap.dropped.load(Ordering::Relaxed), 12);
    }

    #[test]
    fn device_loss_reaches_the_consumer_after_the_audio_before_it() {
        let shared = Arc::new(capture(100, false));
        let mic = Microphone {
            shared: Arc::clone(&shared),
            stream: None,
            device_rate_hz: RATE_HZ,
            device_channels: 1,
        };
        shared.push(vec![7; 3]);
        shared.on_error(cpal::Error::new(cpal::ErrorKind::Xrun));
        shared.on_error(cpal::Error::new(cpal::ErrorKind::DeviceNotAvailable));
        let t = Duration::from_millis(1);
        assert_eq!(mic.recv_timeout(t).expect("audio first"), Some(vec![7; 3]));
        for _ in 0..2 {
            let err = mic.recv_timeout(t).expect_err("then the loss");
            let msg = err.to_string();
            assert!(msg.contains("\"test\" was lost"), "{msg}");
            assert!(msg.contains("disconnected"), "{msg}");
        }
        assert_eq!(shared.glitches.load(Ordering::Relaxed), 1);
    }

    #[test]
    fn an_empty_queue_times_out() {
        let mic = Microphone {
            shared: Arc::new(capture(100, false)),
            stream: None,
            device_rate_hz: RATE_HZ,
            device_channels: 1,
        };
        assert_eq!(
            mic.recv_timeout(Duration::from_millis(1)).expect("ok"),
            None
        );
    }

    #[test]
    fn playback_loss_is_reported_by_play() {
        let shared = Arc::new(Output {
            state: Mutex::new(OutputState::default()),
            glitches: AtomicU64::new(0),
            label: "spk".into(),
        });
        let mut out = Playback {
            shared: Arc::clone(&shared),
            stream: None,
            device_rate_hz: RATE_HZ,
            device_channels: 2,
        };
        out.play(&Pcm::new(vec![100; 10], RATE_HZ)).expect("plays");
        let mut data = [0i16; 8];
        shared.fill(&mut data, 2, Some(Duration::from_millis(20)));
        assert_eq!(data, [100; 8]);
        assert_eq!(out.frames_played(), 4);
        assert!(out.is_playing());
        let (started, sounds) = (out.started_at().expect("started"), out.sounds_at());
        assert_eq!(sounds, Some(started + Duration::from_millis(20)));
        shared.on_error(cpal::Error::new(cpal::ErrorKind::DeviceNotAvailable));
        assert!(!out.is_playing());
        let err = out.play(&Pcm::new(vec![1], RATE_HZ)).expect_err("lost");
        assert!(
            err.to_string().contains("loudspeaker \"spk\" was lost"),
            "{err}"
        );
    }
}
