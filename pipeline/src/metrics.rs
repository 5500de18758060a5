//! How calm guidance was on one walk: what was said to a moving wearer, measured from
//! the transcript and the walker's true track of a [`Journey`].
//!
//! | metric | from |
//! |---|---|
//! | movement prompts (go straight, keep going, turn, bear, stop) and their number per 10 m walked | the prompts said |
//! | "Stop." per route | the prompts said |
//! | turn warnings ("In 3 metres, turn left.") | the prompts said |
//! | longest silence while moving: the longest stretch in which the walker moved (walked or turned) and nothing was playing | the track and the prompts' start and duration |
//! | time to arrival: when the arrival prompt started | the prompts said |
//! | distance walked, bumps | the track, the walker |
//!
//! `waymark demo` and `waymark guide` print it; the end-to-end tests assert on it.

use waymark_maps::angle;
use waymark_maps::pose::{heading, position};
use waymark_voice::prompt::Prompt;

use crate::drive::{Entry, Journey};

/// A step of the track that moves less than this (metres, radians) is standing still.
const STILL: f64 = 1e-4;

/// The guidance metrics of one walk (see the module docs).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct GuidanceMetrics {
    /// Movement prompts said: go straight, keep going, turn (in place or at a corner),
    /// bear, and "Stop." (which ends a turn).
    pub movement_prompts: usize,
    /// "Stop." said (the end of a turn in place).
    pub stops: usize,
    /// Upcoming-turn warnings said.
    pub turn_warnings: usize,
    /// Bear corrections said.
    pub bears: usize,
    /// The longest time the walker moved with nothing playing, seconds.
    pub longest_silence_moving_s: f64,
    /// When the arrival prompt started, seconds; `None` without arrival.
    pub arrival_s: Option<f64>,
    /// Length of the walked track, metres.
    pub walked_m: f64,
    /// Bumps into walls.
    pub bumps: u32,
}

impl GuidanceMetrics {
    /// The metrics of a finished journey.
    pub fn of(j: &Journey) -> Self {
        let mut m = Self {
            walked_m: j.walked_m(),
            bumps: j.bumps,
            ..Self::default()
        };
        for (t, p, _) in &j.prompts {
            if is_movement_prompt(p) {
                m.movement_prompts += 1;
            }
            match p {
                Prompt::Stop => m.stops += 1,
                Prompt::TurnAhead { .. } => m.turn_warnings += 1,
                Prompt::Bear { .. } => m.bears += 1,
                Prompt::Arrived { .. } if m.arrival_s.is_none() => m.arrival_s = Some(*t),
                _ => {}
            }
        }
        m.longest_silence_moving_s = longest_silence_moving_s(j);
        m
    }

    /// Movement prompts per 10 m walked (0 when nothing was walked).
    pub fn movement_per_10m(&self) -> f64 {
        if self.walked_m > 1e-9 {
            self.movement_prompts as f64 * 10.0 / self.walked_m
        } else {
            0.0
        }
    }
}

impl std::fmt::Display for GuidanceMetrics {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "guidance: {:.1} movement prompts per 10 m ({} over {:.1} m: {} bear, {} stop), {} turn warning{}, longest silence while moving {:.1} s, ",
            self.movement_per_10m(),
            self.movement_prompts,
            self.walked_m,
            self.bears,
            self.stops,
            self.turn_warnings,
            if self.turn_warnings == 1 { "" } else { "s" },
            self.longest_silence_moving_s,
        )?;
        match self.arrival_s {
            Some(t) => write!(f, "arrival at {t:.1} s")?,
            None => write!(f, "no arrival")?,
        }
        write!(
            f,
            ", {} bump{}",
            self.bumps,
            if self.bumps == 1 { "" } else { "s" }
        )
    }
}

/// True for the prompts the metrics count as movement prompts: every prompt that makes
/// the wearer move ([`Prompt::is_movement`]) and "Stop." that ends a turn.
pub fn is_movement_prompt(p: &Prompt) -> bool {
    p.is_movement() || matches!(p, Prompt::Stop)
}

/// The longest stretch of the track in which the walker moved and no prompt was playing.
fn longest_silence_moving_s(j: &Journey) -> f64 {
    // What played, as [start, end) intervals in time order (a prompt cut off ends there).
    let mut speech: Vec<(f64, f64)> = Vec::new();
    for e in &j.entries {
        match e {
            Entry::Said {
                t_s, duration_s, ..
            } => {
                speech.push((*t_s, t_s + duration_s.unwrap_or(0.0)));
            }
            Entry::Cut { t_s, .. } => {
                if let Some(last) = speech.last_mut() {
                    last.1 = last.1.min(*t_s);
                }
            }
            _ => {}
        }
    }
    let n = j.track.len().min(j.track_t_s.len());
    let mut best: f64 = 0.0;
    let mut run: f64 = 0.0;
    let mut k = 0;
    for i in 1..n {
        let (t0, t1) = (j.track_t_s[i - 1], j.track_t_s[i]);
        let (a, b) = (&j.track[i - 1], &j.track[i]);
        let moved = (position(b) - position(a)).norm() > STILL
            || angle::difference(heading(b), heading(a)).abs() > STILL;
        while k < speech.len() && speech[k].1 <= t0 {
            k += 1;
        }
        let playing = speech[k..]
            .iter()
            .take_while(|s| s.0 < t1)
            .any(|s| s.1 > t0);
        if moved && !playing {
            run += t1 - t0;
            best = best.max(run);
        } else {
            run = 0.0;
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use waymark_maps::pose::pose2;
    use waymark_voice::prompt::{Place, Side};

    fn said(t_s: f64, p: Prompt, d: f64) -> (Entry, (f64, Prompt, bool)) {
        (
            Entry::Said {
                t_s,
                text: format!("{p:?}"),
                spoken: String::new(),
                file: None,
                duration_s: Some(d),
            },
            (t_s, p, true),
        )
    }

    /// A scripted walk: 1 s still, then walking east at 1 m/s for 20 s, turning in place
    /// for 2 s at 10 s; prompts at 0 s (go straight, 1 s long), 10 s (turn, 1 s), 12 s
    /// (stop, 0.5 s), 12.5 s (go straight, 1 s), 16 s (bear, 1 s) and arrival at 21 s.
    #[test]
    fn metrics_of_a_scripted_transcript() {
        let place = Place {
            id: "r".into(),
            name: "R".into(),
            pronunciation: None,
        };
        let script = [
            said(0.0, Prompt::GoStraight { distance_m: 10.0 }, 1.0),
            said(
                9.0,
                Prompt::TurnAhead {
                    distance_m: 1.0,
                    angle_rad: 1.5,
                },
                0.5,
            ),
            said(
                10.0,
                Prompt::Turn {
                    side: Side::Left,
                    around: false,
                },
                1.0,
            ),
            said(12.0, Prompt::Stop, 0.5),
            said(12.5, Prompt::GoStraight { distance_m: 8.0 }, 1.0),
            said(
                16.0,
                Prompt::Bear {
                    side: Side::Right,
                    slight: true,
                },
                1.0,
            ),
            said(
                21.0,
                Prompt::Arrived {
                    place,
                    side: None,
                    description: None,
                },
                2.0,
            ),
        ];
        let mut j = Journey::default();
        for (e, p) in script {
            j.entries.push(e);
            j.prompts.push(p);
        }
        // The track, every 0.5 s: still until 1 s, east at 1 m/s, turning 10–12 s.
        let mut x = 0.0;
        let mut h = 0.0;
        for i in 0..=46 {
            let t = f64::from(i) * 0.5;
            if t > 1.0 && t <= 10.0 || t > 12.0 && t <= 21.0 {
                x += 0.5;
            } else if t > 10.0 && t <= 12.0 {
                h += 0.2;
            }
            j.track.push(pose2(x, 0.0, h));
            j.track_t_s.push(t);
        }
        let m = GuidanceMetrics::of(&j);
        // Go straight, turn, stop, go straight, bear; not the warning nor the arrival.
        assert_eq!(m.movement_prompts, 5);
        assert_eq!(m.stops, 1);
        assert_eq!(m.bears, 1);
        assert_eq!(m.turn_warnings, 1);
        assert_eq!(m.arrival_s, Some(21.0));
        assert!((m.walked_m - 18.0).abs() < 1e-9, "{}", m.walked_m);
        assert!((m.movement_per_10m() - 5.0 * 10.0 / 18.0).abs() < 1e-9);
        // Silent and moving: 1–9 s (8 s, the longest), 11–12 s, 13.5–16 s, 17–21 s.
        assert!(
            (m.longest_silence_moving_s - 8.0).abs() < 1e-9,
            "{}",
            m.longest_silence_moving_s
        );
        let text = m.to_string();
        assert!(text.contains("2.8 movement prompts per 10 m"), "{text}");
        assert!(text.contains("arrival at 21.0 s"), "{text}");
    }

    #[test]
    fn standing_still_is_not_silence_while_moving() {
        let mut j = Journey::default();
        for i in 0..100 {
            j.track.push(pose2(1.0, 2.0, 0.3));
            j.track_t_s.push(f64::from(i) * 0.1);
        }
        let m = GuidanceMetrics::of(&j);
        assert_eq!(m.longest_silence_moving_s, 0.0);
        assert_eq!(m.movement_per_10m(), 0.0);
        assert_eq!(m.arrival_s, None);
    }
}
