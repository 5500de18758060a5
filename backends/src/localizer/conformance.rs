//! The conformance suite every [`Localizer`] backend must pass (public with the
//! `testing` feature, so that a localizer in another crate runs the same checks).

#![cfg(any(test, feature = "testing"))]

use waymark_maps::pose::{PoseEstimate, heading};

use super::{Localizer, LocalizerError, LocalizerStatus};

/// What [`localizer_conformance`] saw, for backend-specific checks.
#[derive(Clone, Debug, Default)]
pub struct Seen {
    /// Every estimate returned, with the poll time that returned it.
    pub estimates: Vec<(f64, PoseEstimate)>,
    /// The status after every poll.
    pub statuses: Vec<LocalizerStatus>,
}

/// Polls `l` from `start_s` for `duration_s` every `dt_s`, calling `between(t)` before
/// each poll (to move a simulated body, say), and checks the contract of [`Localizer`]:
/// a name; stamps never in the future and strictly increasing; finite poses; quality in
/// `[0, 1]`; the status agreeing with what `poll` returned (an estimate means
/// `Tracking` the estimate's marker); and time going backwards, or not finite, rejected
/// with [`LocalizerError::TimeWentBackwards`] without effect.
///
/// Panics (it is a test) with a message naming what broke the contract.
pub fn localizer_conformance(
    l: &mut dyn Localizer,
    start_s: f64,
    duration_s: f64,
    dt_s: f64,
    mut between: impl FnMut(f64),
) -> Seen {
    assert!(!l.name().is_empty(), "a localizer needs a name");
    let mut seen = Seen::default();
    let mut last_stamp = f64::NEG_INFINITY;
    let n = (duration_s / dt_s).round() as usize;
    for i in 0..=n {
        let now = start_s + i as f64 * dt_s;
        between(now);
        let got = l
            .poll(now)
            .unwrap_or_else(|e| panic!("poll at {now} s failed: {e}"));
        let status = l.status();
        if let Some(e) = got {
            assert!(
                e.stamp_s <= now + 1e-9,
                "stamp {} after now {now}",
                e.stamp_s
            );
            assert!(e.stamp_s > last_stamp, "stamps not increasing at {now} s");
            last_stamp = e.stamp_s;
            assert!((0.0..=1.0).contains(&e.quality), "quality {}", e.quality);
            assert!(
                e.world_from_base
                    .translation
                    .vector
                    .iter()
                    .all(|v| v.is_finite()),
                "a position that is not finite: {e:?}"
            );
            assert!(heading(&e.world_from_base).is_finite(), "heading of {e:?}");
            assert!(
                matches!(status, LocalizerStatus::Tracking { marker_id } if Some(marker_id) == e.marker_id),
                "estimate {e:?} but status {status:?}"
            );
            seen.estimates.push((now, e));
        }
        seen.statuses.push(status);
    }
    let end = start_s + n as f64 * dt_s;
    let before = l.status();
    assert!(
        matches!(
            l.poll(end - 1.0),
            Err(LocalizerError::TimeWentBackwards { .. })
        ),
        "a poll 1 s in the past was not refused"
    );
    assert!(
        matches!(
            l.poll(f64::NAN),
            Err(LocalizerError::TimeWentBackwards { .. })
        ),
        "a poll at NaN was not refused"
    );
    assert_eq!(l.status(), before, "a refused poll changed the status");
    seen
}
