//! The prompt queue: which prompt to say next, and when to cut the one playing.
//!
//! Pure and clock-free: the caller passes `now_s` (seconds on any monotonic clock) and
//! whether the output is still playing, and does what [`PromptQueue::poll`] returns.
//!
//! Rules, in order of precedence:
//! - **Safety** (`Stop.`) plays first. It cuts whatever is playing unless that is Safety
//!   too, never waits for the gap, and pushing one drops every queued Guidance prompt (a
//!   stale "turn left" never plays after "Stop."). Safety prompts are never dropped.
//! - **Guidance** comes in two kinds. An *instruction* (turn, go straight, keep going) is
//!   **replaceable**: only the newest matters, so a new instruction replaces the queued
//!   (not yet played) one, and a Safety prompt drops it. An *announcement* ("Marker
//!   found.", the route summary, arrival) is never replaced: announcements and
//!   instructions are said in the order they were pushed, so "Marker found." and the
//!   route summary are heard before the instruction the dialog gives with them. Guidance
//!   waits for a playing Information prompt to finish but goes before queued
//!   Information. A newer instruction does not wait for an instruction that is still
//!   playing: it cuts it off ([`Playback::Supersede`]), because the wearer already acts
//!   on the old one ("Go straight, about 6 metres" while they drift towards a wall).
//! - **Information** is FIFO, dropped once older than
//!   [`QueueConfig::information_max_wait_s`], and, while guidance is flowing (a Guidance
//!   prompt started less than [`QueueConfig::guidance_flowing_s`] ago), starts only after
//!   [`QueueConfig::information_min_interval_s`] of quiet and at most once per that interval.
//! - Between two prompts (other than a Safety prompt) there is at least
//!   [`QueueConfig::min_gap_s`] of silence, so prompts do not run into each other.
//! - The same text is never queued twice (a second push is ignored, or raises the queued
//!   one's priority).
//! - [`PromptQueue::barge_in`]: the wearer spoke; the current prompt is cut unless it is
//!   Safety, and queued Information is dropped.
//!
//! Nothing disappears silently: every prompt that is pushed is either started (returned
//! by [`PromptQueue::poll`]) or recorded as [`Dropped`] with its [`DropReason`], which
//! the caller collects with [`PromptQueue::take_dropped`] and logs.

use crate::prompt::Priority;

/// Timing rules of the [`PromptQueue`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct QueueConfig {
    /// Queued Information older than this is dropped (default 5 s).
    pub information_max_wait_s: f64,
    /// Silence between the end of one prompt and the start of the next, whatever their
    /// priorities; a Safety prompt does not wait for it (default 0.3 s).
    pub min_gap_s: f64,
    /// While guidance is flowing, Information starts only after this much quiet and at
    /// most once per this interval (default 2 s).
    pub information_min_interval_s: f64,
    /// Guidance counts as flowing for this long after a Guidance prompt started
    /// (default 10 s).
    pub guidance_flowing_s: f64,
}

impl Default for QueueConfig {
    fn default() -> Self {
        Self {
            information_max_wait_s: 5.0,
            min_gap_s: 0.3,
            information_min_interval_s: 2.0,
            guidance_flowing_s: 10.0,
        }
    }
}

/// A prompt waiting or playing.
#[derive(Clone, Debug, PartialEq)]
pub struct Queued {
    /// The number [`PromptQueue::push`] returned for it (unique per queue).
    pub id: u64,
    /// What to say.
    pub text: String,
    /// How urgent.
    pub priority: Priority,
    /// A newer instruction replaces it and a Safety prompt drops it (turn, go straight);
    /// `false` for announcements, questions and answers.
    pub replaceable: bool,
    /// When it was pushed, seconds.
    pub enqueued_s: f64,
}

/// Why a pushed prompt will never be said.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum DropReason {
    /// A newer instruction replaced it before it started.
    Superseded,
    /// A Safety prompt ("Stop.") came first; the instruction no longer holds.
    SafetyFirst,
    /// The same words were already waiting (they are said once).
    Duplicate,
    /// Information that waited longer than [`QueueConfig::information_max_wait_s`].
    WaitedTooLong,
    /// The wearer spoke over it (barge-in drops queued Information).
    BargeIn,
    /// The caller refused to start it (e.g. a movement prompt whose pose went stale
    /// while it waited), see [`PromptQueue::refuse`].
    StalePose,
    /// [`PromptQueue::clear`] emptied the queue.
    Cleared,
}

impl DropReason {
    /// The reason in words, for transcripts and logs.
    pub fn words(self) -> &'static str {
        match self {
            DropReason::Superseded => "a newer instruction replaced it",
            DropReason::SafetyFirst => "a safety prompt came first",
            DropReason::Duplicate => "the same words were already waiting",
            DropReason::WaitedTooLong => "it waited too long",
            DropReason::BargeIn => "the wearer spoke",
            DropReason::StalePose => "the pose went stale while it waited",
            DropReason::Cleared => "the queue was cleared",
        }
    }
}

/// A prompt that was pushed and will never be said, and why.
#[derive(Clone, Debug, PartialEq)]
pub struct Dropped {
    /// The prompt.
    pub queued: Queued,
    /// Why.
    pub reason: DropReason,
    /// When it was dropped, seconds.
    pub at_s: f64,
}

/// What the caller must do now.
#[derive(Clone, Debug, PartialEq)]
pub enum Playback {
    /// Nothing is playing: start saying this.
    Start(Queued),
    /// Cut off what is playing (`Speaker::stop`), then start saying this Safety prompt.
    CutAndStart(Queued),
    /// Cut off the instruction that is playing, then start saying this newer one.
    Supersede(Queued),
}

impl Playback {
    /// The prompt to start.
    pub fn queued(&self) -> &Queued {
        match self {
            Playback::Start(q) | Playback::CutAndStart(q) | Playback::Supersede(q) => q,
        }
    }
}

/// Prompts by priority, with rate limits and barge-in. See the [module docs](self).
#[derive(Clone, Debug)]
pub struct PromptQueue {
    cfg: QueueConfig,
    /// Waiting prompts in push order.
    pending: Vec<Queued>,
    current: Option<Queued>,
    /// When the last prompt ended (or was cut), seconds.
    last_end_s: Option<f64>,
    last_guidance_start_s: Option<f64>,
    last_information_start_s: Option<f64>,
    next_id: u64,
    dropped: Vec<Dropped>,
}

impl PromptQueue {
    /// An empty queue.
    pub fn new(cfg: QueueConfig) -> Self {
        Self {
            cfg,
            pending: Vec::new(),
            current: None,
            last_end_s: None,
            last_guidance_start_s: None,
            last_information_start_s: None,
            next_id: 0,
            dropped: Vec::new(),
        }
    }

    /// Queues `text` at `priority` and returns its id. `replaceable`: an instruction
    /// that a newer instruction replaces and a Safety prompt drops (see the module docs).
    ///
    /// When the same text is already queued at the same or a higher priority, the new
    /// push is dropped as [`DropReason::Duplicate`]; at a lower priority, the queued copy
    /// is (and the new one queued). A replaceable Guidance prompt replaces any queued
    /// replaceable Guidance ([`DropReason::Superseded`]); a Safety prompt drops all queued
    /// replaceable Guidance ([`DropReason::SafetyFirst`]).
    pub fn push(&mut self, text: String, priority: Priority, replaceable: bool, now_s: f64) -> u64 {
        let id = self.next_id;
        self.next_id += 1;
        let item = Queued {
            id,
            text,
            priority,
            replaceable: replaceable && priority == Priority::Guidance,
            enqueued_s: now_s,
        };
        if let Some(i) = self.pending.iter().position(|q| q.text == item.text) {
            if self.pending[i].priority >= priority {
                tracing::trace!(text = %item.text, "already queued");
                self.drop_one(item, DropReason::Duplicate, now_s);
                return id;
            }
            let old = self.pending.remove(i);
            self.drop_one(old, DropReason::Duplicate, now_s);
        }
        let reason = match priority {
            Priority::Safety => Some(DropReason::SafetyFirst),
            Priority::Guidance if item.replaceable => Some(DropReason::Superseded),
            _ => None,
        };
        if let Some(reason) = reason {
            self.drop_where(|q| q.replaceable, reason, now_s);
        }
        self.pending.push(item);
        id
    }

    /// The prompt playing now gives way to the next Safety prompt, as if it were not one
    /// (a device fault's words cut the marker search's: they say why the wearer stops).
    pub fn yield_current(&mut self) {
        if let Some(c) = self.current.as_mut() {
            c.priority = Priority::Guidance;
            c.replaceable = false;
        }
    }

    /// Drops the queued prompts whose text is `text`.
    pub fn drop_text(&mut self, text: &str, reason: DropReason, now_s: f64) {
        self.drop_where(|q| q.text == text, reason, now_s);
    }

    /// The prompts dropped since the last call, oldest first.
    pub fn take_dropped(&mut self) -> Vec<Dropped> {
        std::mem::take(&mut self.dropped)
    }

    /// The caller will not start `queued` (returned by [`Self::poll`] a moment ago):
    /// it counts as dropped for `reason` and nothing plays.
    pub fn refuse(&mut self, queued: Queued, reason: DropReason, now_s: f64) {
        if self.current.as_ref().is_some_and(|c| c.id == queued.id) {
            self.current = None;
        }
        self.drop_one(queued, reason, now_s);
    }

    fn drop_one(&mut self, queued: Queued, reason: DropReason, at_s: f64) {
        tracing::debug!(text = %queued.text, ?reason, "prompt dropped");
        self.dropped.push(Dropped {
            queued,
            reason,
            at_s,
        });
    }

    fn drop_where(&mut self, pred: impl Fn(&Queued) -> bool, reason: DropReason, at_s: f64) {
        let (gone, kept): (Vec<Queued>, Vec<Queued>) = std::mem::take(&mut self.pending)
            .into_iter()
            .partition(pred);
        self.pending = kept;
        for q in gone {
            self.drop_one(q, reason, at_s);
        }
    }

    /// Called every tick with whether the output is still playing; returns what to start.
    ///
    /// When `playing` turns false the current prompt is taken as finished. While something
    /// plays, only a Safety prompt is returned (as [`Playback::CutAndStart`]), and only if
    /// what plays is not Safety; or, while an instruction plays, a newer instruction (as
    /// [`Playback::Supersede`]).
    pub fn poll(&mut self, now_s: f64, playing: bool) -> Option<Playback> {
        if !playing && self.current.take().is_some() {
            self.last_end_s = Some(now_s);
        }
        let max_wait = self.cfg.information_max_wait_s;
        self.drop_where(
            |q| q.priority == Priority::Information && now_s - q.enqueued_s > max_wait,
            DropReason::WaitedTooLong,
            now_s,
        );

        let safety = self
            .pending
            .iter()
            .position(|q| q.priority == Priority::Safety);
        if playing {
            let cut = match &self.current {
                Some(c) => c.priority != Priority::Safety,
                // Something we did not start (or already cut) still plays.
                None => true,
            };
            if let Some(i) = safety {
                return cut.then(|| Playback::CutAndStart(self.start(i, now_s)));
            }
            let newer = self
                .current
                .as_ref()
                .filter(|c| c.replaceable)
                .and_then(|_| self.pending.iter().position(|q| q.replaceable));
            return newer.map(|i| Playback::Supersede(self.start(i, now_s)));
        }
        if let Some(i) = safety {
            return Some(Playback::Start(self.start(i, now_s)));
        }
        if self
            .last_end_s
            .is_some_and(|end| now_s - end < self.cfg.min_gap_s)
        {
            return None;
        }
        if let Some(i) = self
            .pending
            .iter()
            .position(|q| q.priority == Priority::Guidance)
        {
            return Some(Playback::Start(self.start(i, now_s)));
        }
        let i = self
            .pending
            .iter()
            .position(|q| q.priority == Priority::Information)?;
        if self.guidance_flowing(now_s) {
            let interval = self.cfg.information_min_interval_s;
            let quiet = self.last_end_s.is_none_or(|end| now_s - end >= interval);
            let spaced = self
                .last_information_start_s
                .is_none_or(|s| now_s - s >= interval);
            if !(quiet && spaced) {
                return None;
            }
        }
        Some(Playback::Start(self.start(i, now_s)))
    }

    /// The wearer spoke an accepted command while a prompt played: returns true when the
    /// current prompt must be cut (never a Safety prompt); queued Information is dropped.
    pub fn barge_in(&mut self, now_s: f64) -> bool {
        self.drop_where(
            |q| q.priority == Priority::Information,
            DropReason::BargeIn,
            now_s,
        );
        match &self.current {
            Some(c) if c.priority != Priority::Safety => {
                self.current = None;
                self.last_end_s = Some(now_s);
                true
            }
            _ => false,
        }
    }

    /// The prompt playing, if any.
    pub fn current(&self) -> Option<&Queued> {
        self.current.as_ref()
    }

    /// The prompts waiting, in push order.
    pub fn pending(&self) -> &[Queued] {
        &self.pending
    }

    /// True when nothing is playing or waiting.
    pub fn is_empty(&self) -> bool {
        self.current.is_none() && self.pending.is_empty()
    }

    /// Drops everything waiting ([`DropReason::Cleared`]) and forgets what plays (the
    /// caller stops the output).
    pub fn clear(&mut self, now_s: f64) {
        self.drop_where(|_| true, DropReason::Cleared, now_s);
        self.current = None;
    }

    fn guidance_flowing(&self, now_s: f64) -> bool {
        self.last_guidance_start_s
            .is_some_and(|s| now_s - s < self.cfg.guidance_flowing_s)
    }

    fn start(&mut self, i: usize, now_s: f64) -> Queued {
        let q = self.pending.remove(i);
        match q.priority {
            // Instructions queued before this prompt were dropped when it was pushed;
            // what is queued now came after it ("Stop." then "Go straight", in one
            // breath) and stays, even with the same time stamp.
            Priority::Safety => {}
            Priority::Guidance => self.last_guidance_start_s = Some(now_s),
            Priority::Information => self.last_information_start_s = Some(now_s),
        }
        tracing::debug!(text = %q.text, priority = ?q.priority, "prompt starts");
        self.current = Some(q.clone());
        q
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use Priority::*;

    fn q() -> PromptQueue {
        PromptQueue::new(QueueConfig::default())
    }

    fn text(p: Option<Playback>) -> Option<(bool, String)> {
        p.map(|p| match p {
            Playback::Start(q) => (false, q.text),
            Playback::CutAndStart(q) | Playback::Supersede(q) => (true, q.text),
        })
    }

    fn start(s: &str) -> Option<(bool, String)> {
        Some((false, s.to_owned()))
    }

    fn cut(s: &str) -> Option<(bool, String)> {
        Some((true, s.to_owned()))
    }

    #[test]
    fn empty_queue_starts_nothing() {
        let mut q = q();
        assert!(q.is_empty());
        assert_eq!(q.poll(0.0, false), None);
    }

    #[test]
    fn safety_cuts_guidance_and_information_but_not_safety() {
        let mut q = q();
        q.push("Turn left.".into(), Guidance, true, 0.0);
        assert_eq!(text(q.poll(0.0, false)), start("Turn left."));
        q.push("Stop.".into(), Safety, false, 0.5);
        assert_eq!(text(q.poll(0.5, true)), cut("Stop."));
        q.push("Off route.".into(), Safety, false, 0.6);
        assert_eq!(q.poll(0.7, true), None, "Safety does not cut Safety");
        assert_eq!(
            text(q.poll(1.0, false)),
            start("Off route."),
            "no gap for Safety"
        );

        let mut q2 = self::q();
        q2.push("Room 104.".into(), Information, false, 0.0);
        assert_eq!(text(q2.poll(0.0, false)), start("Room 104."));
        q2.push("Stop.".into(), Safety, false, 0.1);
        assert_eq!(text(q2.poll(0.1, true)), cut("Stop."));
    }

    #[test]
    fn safety_drops_stale_guidance() {
        let mut q = q();
        q.push("Room 104.".into(), Information, false, 0.0);
        assert_eq!(text(q.poll(0.0, false)), start("Room 104."));
        q.push("Turn left.".into(), Guidance, true, 0.1);
        q.push("Stop.".into(), Safety, false, 0.2);
        assert_eq!(text(q.poll(0.2, true)), cut("Stop."));
        assert_eq!(q.poll(1.0, false), None, "the turn before the stop is gone");
        assert!(q.is_empty());
    }

    #[test]
    fn newer_guidance_supersedes_queued_guidance() {
        let mut q = q();
        q.push("Go straight.".into(), Guidance, true, 0.0);
        assert_eq!(text(q.poll(0.0, false)), start("Go straight."));
        q.push("Turn left.".into(), Guidance, true, 0.5);
        q.push("Turn right.".into(), Guidance, true, 0.6);
        // Only the newest is said, and it cuts off the instruction that plays.
        assert_eq!(text(q.poll(0.7, true)), cut("Turn right."));
        assert_eq!(q.take_dropped()[0].queued.text, "Turn left.");
        assert_eq!(q.poll(3.0, false), None);
        // An announcement that plays is not cut by an instruction.
        q.push("Marker found.".into(), Guidance, false, 4.0);
        assert_eq!(text(q.poll(4.0, false)), start("Marker found."));
        q.push("Go straight.".into(), Guidance, true, 4.1);
        assert_eq!(q.poll(4.2, true), None);
        assert_eq!(q.poll(4.6, false), None, "gap");
        assert_eq!(text(q.poll(4.91, false)), start("Go straight."));
    }

    #[test]
    fn guidance_waits_for_playing_information_but_goes_before_queued_information() {
        let mut q = q();
        q.push("Room 104 is ahead.".into(), Information, false, 0.0);
        q.push("The lift is left.".into(), Information, false, 0.0);
        assert_eq!(text(q.poll(0.0, false)), start("Room 104 is ahead."));
        q.push("Turn left.".into(), Guidance, true, 0.5);
        assert_eq!(q.poll(0.6, true), None);
        assert_eq!(text(q.poll(2.0, false)), None, "gap after the end");
        assert_eq!(text(q.poll(2.4, false)), start("Turn left."));
        // Guidance is flowing: Information waits for 2 s of quiet.
        assert_eq!(q.poll(3.0, false), None);
        assert_eq!(q.poll(4.9, false), None);
        assert_eq!(text(q.poll(5.0, false)), start("The lift is left."));
    }

    #[test]
    fn old_information_is_dropped() {
        let mut q = q();
        q.push("Stop.".into(), Safety, false, 0.0);
        q.push("Room 104.".into(), Information, false, 0.0);
        assert_eq!(text(q.poll(0.0, false)), start("Stop."));
        assert_eq!(q.poll(4.0, true), None);
        assert_eq!(q.poll(5.1, false), None);
        assert!(q.is_empty());
    }

    #[test]
    fn information_is_rate_limited_during_guidance() {
        let mut q = q();
        q.push("Turn left.".into(), Guidance, true, 0.0);
        assert_eq!(text(q.poll(0.0, false)), start("Turn left."));
        q.push("A.".into(), Information, false, 0.5);
        q.push("B.".into(), Information, false, 0.5);
        assert_eq!(q.poll(1.0, false), None); // ended at 1.0
        assert_eq!(q.poll(2.9, false), None);
        assert_eq!(text(q.poll(3.0, false)), start("A."));
        assert_eq!(q.poll(3.5, false), None); // A ended at 3.5
        assert_eq!(q.poll(5.4, false), None);
        assert_eq!(q.poll(5.6, false), None, "B waited more than 5 s: dropped");
        assert!(q.is_empty());
    }

    #[test]
    fn information_flows_freely_without_guidance_fifo() {
        let mut q = q();
        for t in ["A.", "B.", "C."] {
            q.push(t.into(), Information, false, 0.0);
        }
        assert_eq!(text(q.poll(0.0, false)), start("A."));
        assert_eq!(q.poll(0.5, false), None);
        assert_eq!(text(q.poll(0.9, false)), start("B."));
        assert_eq!(q.poll(1.0, false), None);
        assert_eq!(text(q.poll(1.4, false)), start("C."));
    }

    #[test]
    fn same_text_is_not_queued_twice() {
        let mut q = q();
        q.push("A.".into(), Information, false, 0.0);
        q.push("A.".into(), Information, false, 0.1);
        assert_eq!(q.pending().len(), 1);
        q.push("A.".into(), Safety, false, 0.2);
        assert_eq!(q.pending().len(), 1);
        assert_eq!(q.pending()[0].priority, Safety);
        q.push("A.".into(), Information, false, 0.3);
        assert_eq!(q.pending()[0].priority, Safety);
    }

    #[test]
    fn barge_in_cuts_all_but_safety_and_drops_information() {
        let mut q = q();
        q.push("Turn left.".into(), Guidance, true, 0.0);
        q.push("A.".into(), Information, false, 0.0);
        assert_eq!(text(q.poll(0.0, false)), start("Turn left."));
        assert!(q.barge_in(0.5));
        assert!(q.current().is_none());
        assert!(q.is_empty());
        let dropped = q.take_dropped();
        assert_eq!(dropped.len(), 1);
        assert_eq!(
            (dropped[0].queued.text.as_str(), dropped[0].reason),
            ("A.", DropReason::BargeIn)
        );
        assert!(!q.barge_in(0.6), "nothing playing");

        q.push("Stop.".into(), Safety, false, 1.0);
        q.push("B.".into(), Information, false, 1.0);
        assert_eq!(text(q.poll(1.0, false)), start("Stop."));
        assert!(!q.barge_in(1.2), "Safety is never cut");
        assert_eq!(q.current().map(|c| c.text.as_str()), Some("Stop."));
        assert!(q.pending().is_empty());
    }

    /// The review's defect: the dialog says "Marker found." (or the route summary) and
    /// the instruction in one breath; before announcements existed, the instruction
    /// replaced them and they were never heard, nor reported as dropped.
    #[test]
    fn announcements_said_with_an_instruction_are_heard_before_it() {
        let mut q = q();
        q.push("Marker found.".into(), Guidance, false, 0.0);
        q.push("Room 104, 20 metres.".into(), Guidance, false, 0.0);
        q.push("Go straight.".into(), Guidance, true, 0.0);
        assert_eq!(text(q.poll(0.0, false)), start("Marker found."));
        assert_eq!(text(q.poll(1.0, false)), None, "gap");
        assert_eq!(text(q.poll(1.31, false)), start("Room 104, 20 metres."));
        assert_eq!(text(q.poll(3.0, false)), None, "gap");
        assert_eq!(text(q.poll(3.31, false)), start("Go straight."));
        assert!(q.take_dropped().is_empty());
    }

    #[test]
    fn every_push_is_started_or_dropped_with_a_reason() {
        let mut q = q();
        let a = q.push("Turn left.".into(), Guidance, true, 0.0);
        let b = q.push("Turn right.".into(), Guidance, true, 0.1);
        let c = q.push("Turn right.".into(), Guidance, true, 0.2);
        let d = q.push("Go straight.".into(), Guidance, true, 0.3);
        let e = q.push("Stop.".into(), Safety, false, 0.4);
        let f = q.push("Old news.".into(), Information, false, 0.4);
        let dropped = q.take_dropped();
        let why = |id: u64| dropped.iter().find(|x| x.queued.id == id).map(|x| x.reason);
        assert_eq!(why(a), Some(DropReason::Superseded));
        assert_eq!(why(c), Some(DropReason::Duplicate));
        assert_eq!(why(b), Some(DropReason::Superseded));
        assert_eq!(why(d), Some(DropReason::SafetyFirst));
        assert_eq!(text(q.poll(0.5, false)), start("Stop."));
        assert_eq!(q.poll(6.0, false), None);
        let later = q.take_dropped();
        assert_eq!(later.len(), 1);
        assert_eq!(later[0].queued.id, f);
        assert_eq!(later[0].reason, DropReason::WaitedTooLong);
        let _ = e;
        // A prompt the caller refuses to start is dropped, not said.
        let g = q.push("Go straight.".into(), Guidance, true, 7.0);
        let Some(Playback::Start(started)) = q.poll(7.0, false) else {
            panic!("nothing started")
        };
        assert_eq!(started.id, g);
        q.refuse(started, DropReason::StalePose, 7.0);
        assert!(q.current().is_none());
        assert_eq!(q.take_dropped()[0].reason, DropReason::StalePose);
    }

    #[test]
    fn safety_cuts_unknown_playback() {
        let mut q = q();
        q.push("Stop.".into(), Safety, false, 0.0);
        assert_eq!(text(q.poll(0.0, true)), cut("Stop."));
    }

    #[test]
    fn config_defaults_from_empty_toml() {
        let c: QueueConfig = toml::from_str("min_gap_s = 0.5").unwrap();
        assert_eq!(c.min_gap_s, 0.5);
        assert_eq!(c.information_max_wait_s, 5.0);
    }
}
