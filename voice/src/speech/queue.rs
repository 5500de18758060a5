//! The prompt queue: which prompt to say next, and when to cut the one playing.
//!
//! Pure and clock-free: the caller passes `now_s` (seconds on any monotonic clock) and
//! whether the output is still playing, and does what [`PromptQueue::poll`] returns.
//!
//! Rules, in order of precedence:
//! - **Safety** (`Stop.`) plays first. It cuts whatever is playing unless that is Safety
//!   too, never waits for the gap, and pushing one drops every queued Guidance prompt (a
//!   stale "turn left" never plays after "Stop."). Safety prompts are never dropped.
//! - **Guidance**: only the newest instruction matters, so a new Guidance prompt replaces
//!   the queued (not yet played) one. It waits for a playing Information prompt to finish
//!   but goes before queued Information.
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
    /// What to say.
    pub text: String,
    /// How urgent.
    pub priority: Priority,
    /// When it was pushed, seconds.
    pub enqueued_s: f64,
}

/// What the caller must do now.
#[derive(Clone, Debug, PartialEq)]
pub enum Playback {
    /// Nothing is playing: start saying this.
    Start(Queued),
    /// Cut off what is playing (`Speaker::stop`), then start saying this.
    CutAndStart(Queued),
}

impl Playback {
    /// The prompt to start.
    pub fn queued(&self) -> &Queued {
        match self {
            Playback::Start(q) | Playback::CutAndStart(q) => q,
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
        }
    }

    /// Queues `text` at `priority`.
    ///
    /// Ignored when the same text is already queued at the same or a higher priority; a
    /// higher priority replaces the queued copy. A Guidance prompt replaces any queued
    /// Guidance; a Safety prompt drops all queued Guidance.
    pub fn push(&mut self, text: String, priority: Priority, now_s: f64) {
        if let Some(i) = self.pending.iter().position(|q| q.text == text) {
            if self.pending[i].priority >= priority {
                tracing::trace!(%text, "already queued");
                return;
            }
            self.pending.remove(i);
        }
        match priority {
            Priority::Safety => self.pending.retain(|q| q.priority != Priority::Guidance),
            Priority::Guidance => self.pending.retain(|q| q.priority != Priority::Guidance),
            Priority::Information => {}
        }
        self.pending.push(Queued {
            text,
            priority,
            enqueued_s: now_s,
        });
    }

    /// Called every tick with whether the output is still playing; returns what to start.
    ///
    /// When `playing` turns false the current prompt is taken as finished. While something
    /// plays, only a Safety prompt is returned (as [`Playback::CutAndStart`]), and only if
    /// what plays is not Safety.
    pub fn poll(&mut self, now_s: f64, playing: bool) -> Option<Playback> {
        if !playing && self.current.take().is_some() {
            self.last_end_s = Some(now_s);
        }
        let max_wait = self.cfg.information_max_wait_s;
        self.pending
            .retain(|q| q.priority != Priority::Information || now_s - q.enqueued_s <= max_wait);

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
            return match safety {
                Some(i) if cut => Some(Playback::CutAndStart(self.start(i, now_s))),
                _ => None,
            };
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
        self.pending.retain(|q| q.priority != Priority::Information);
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

    /// Drops everything waiting and forgets what plays (the caller stops the output).
    pub fn clear(&mut self) {
        self.pending.clear();
        self.current = None;
    }

    fn guidance_flowing(&self, now_s: f64) -> bool {
        self.last_guidance_start_s
            .is_some_and(|s| now_s - s < self.cfg.guidance_flowing_s)
    }

    fn start(&mut self, i: usize, now_s: f64) -> Queued {
        let q = self.pending.remove(i);
        match q.priority {
            // Guidance queued before this prompt was dropped when it was pushed; what is
            // queued now came after it ("Stop." then "Go straight", in one breath) and
            // stays, even with the same time stamp.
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
            Playback::CutAndStart(q) => (true, q.text),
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
        q.push("Turn left.".into(), Guidance, 0.0);
        assert_eq!(text(q.poll(0.0, false)), start("Turn left."));
        q.push("Stop.".into(), Safety, 0.5);
        assert_eq!(text(q.poll(0.5, true)), cut("Stop."));
        q.push("Off route.".into(), Safety, 0.6);
        assert_eq!(q.poll(0.7, true), None, "Safety does not cut Safety");
        assert_eq!(
            text(q.poll(1.0, false)),
            start("Off route."),
            "no gap for Safety"
        );

        let mut q2 = self::q();
        q2.push("Room 104.".into(), Information, 0.0);
        assert_eq!(text(q2.poll(0.0, false)), start("Room 104."));
        q2.push("Stop.".into(), Safety, 0.1);
        assert_eq!(text(q2.poll(0.1, true)), cut("Stop."));
    }

    #[test]
    fn safety_drops_stale_guidance() {
        let mut q = q();
        q.push("Room 104.".into(), Information, 0.0);
        assert_eq!(text(q.poll(0.0, false)), start("Room 104."));
        q.push("Turn left.".into(), Guidance, 0.1);
        q.push("Stop.".into(), Safety, 0.2);
        assert_eq!(text(q.poll(0.2, true)), cut("Stop."));
        assert_eq!(q.poll(1.0, false), None, "the turn before the stop is gone");
        assert!(q.is_empty());
    }

    #[test]
    fn newer_guidance_supersedes_queued_guidance() {
        let mut q = q();
        q.push("Go straight.".into(), Guidance, 0.0);
        assert_eq!(text(q.poll(0.0, false)), start("Go straight."));
        q.push("Turn left.".into(), Guidance, 0.5);
        q.push("Turn right.".into(), Guidance, 0.6);
        assert_eq!(q.poll(0.7, true), None, "guidance does not cut guidance");
        assert_eq!(q.poll(1.0, false), None, "gap");
        assert_eq!(text(q.poll(1.4, false)), start("Turn right."));
        assert_eq!(q.poll(3.0, false), None);
    }

    #[test]
    fn guidance_waits_for_playing_information_but_goes_before_queued_information() {
        let mut q = q();
        q.push("Room 104 is ahead.".into(), Information, 0.0);
        q.push("The lift is left.".into(), Information, 0.0);
        assert_eq!(text(q.poll(0.0, false)), start("Room 104 is ahead."));
        q.push("Turn left.".into(), Guidance, 0.5);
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
        q.push("Stop.".into(), Safety, 0.0);
        q.push("Room 104.".into(), Information, 0.0);
        assert_eq!(text(q.poll(0.0, false)), start("Stop."));
        assert_eq!(q.poll(4.0, true), None);
        assert_eq!(q.poll(5.1, false), None);
        assert!(q.is_empty());
    }

    #[test]
    fn information_is_rate_limited_during_guidance() {
        let mut q = q();
        q.push("Turn left.".into(), Guidance, 0.0);
        assert_eq!(text(q.poll(0.0, false)), start("Turn left."));
        q.push("A.".into(), Information, 0.5);
        q.push("B.".into(), Information, 0.5);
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
            q.push(t.into(), Information, 0.0);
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
        q.push("A.".into(), Information, 0.0);
        q.push("A.".into(), Information, 0.1);
        assert_eq!(q.pending().len(), 1);
        q.push("A.".into(), Safety, 0.2);
        assert_eq!(q.pending().len(), 1);
        assert_eq!(q.pending()[0].priority, Safety);
        q.push("A.".into(), Information, 0.3);
        assert_eq!(q.pending()[0].priority, Safety);
    }

    #[test]
    fn barge_in_cuts_all_but_safety_and_drops_information() {
        let mut q = q();
        q.push("Turn left.".into(), Guidance, 0.0);
        q.push("A.".into(), Information, 0.0);
        assert_eq!(text(q.poll(0.0, false)), start("Turn left."));
        assert!(q.barge_in(0.5));
        assert!(q.current().is_none());
        assert!(q.is_empty());
        assert!(!q.barge_in(0.6), "nothing playing");

        q.push("Stop.".into(), Safety, 1.0);
        q.push("B.".into(), Information, 1.0);
        assert_eq!(text(q.poll(1.0, false)), start("Stop."));
        assert!(!q.barge_in(1.2), "Safety is never cut");
        assert_eq!(q.current().map(|c| c.text.as_str()), Some("Stop."));
        assert!(q.pending().is_empty());
    }

    #[test]
    fn safety_cuts_unknown_playback() {
        let mut q = q();
        q.push("Stop.".into(), Safety, 0.0);
        assert_eq!(text(q.poll(0.0, true)), cut("Stop."));
    }

    #[test]
    fn config_defaults_from_empty_toml() {
        let c: QueueConfig = toml::from_str("min_gap_s = 0.5").unwrap();
        assert_eq!(c.min_gap_s, 0.5);
        assert_eq!(c.information_max_wait_s, 5.0);
    }
}
