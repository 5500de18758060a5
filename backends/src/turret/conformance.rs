//! The conformance suite every [`Turret`] backend must pass (public with the `testing`
//! feature, so that a turret in another crate runs the same checks).

#![cfg(any(test, feature = "testing"))]

use super::{Turret, TurretError, TurretState};

const DEG: f64 = std::f64::consts::PI / 180.0;
/// 1° and a hair: `settled` compares firmware degrees, these compare radians.
const TOL: f64 = 1.001 * DEG;

/// Polls `t` (letting `pass(dt_s)` time go by between polls) until `done` holds or
/// `limit_s` of the backend's time has passed; returns the states seen. Checks on
/// every state: the angles are within the limits and stamps never decrease.
pub fn poll_until(
    t: &mut dyn Turret,
    pass: &mut dyn FnMut(f64),
    limit_s: f64,
    done: &mut dyn FnMut(&TurretState) -> bool,
) -> Vec<TurretState> {
    let mut seen: Vec<TurretState> = Vec::new();
    let first = ok(t.state(), "state");
    let start = first.stamp_s;
    seen.push(first);
    loop {
        let Some(&s) = seen.last() else {
            unreachable!("seen starts with a state")
        };
        assert!(s.pan_rad.abs() <= 170.0 * DEG + 1e-9, "pan {s:?}");
        assert!(
            (-70.0 * DEG - 1e-9..=90.0 * DEG + 1e-9).contains(&s.tilt_rad),
            "tilt {s:?}"
        );
        if done(&s) || s.stamp_s - start > limit_s {
            return seen;
        }
        pass(0.01);
        let next = ok(t.state(), "state");
        assert!(next.stamp_s >= s.stamp_s, "stamps went backwards");
        seen.push(next);
    }
}

/// Checks the contract of [`Turret`]: a name; good commands settle within 1° in
/// 2 s; targets go through the limits (tilt clamped, pan beyond 170° the long way);
/// jump and reset; non-finite angles refused. `pass(dt_s)` lets `dt_s` seconds of
/// the backend's time go by (sleeps for a real device, advances a sim clock).
pub fn turret_conformance(t: &mut dyn Turret, pass: &mut dyn FnMut(f64)) {
    assert!(!t.name().is_empty(), "a turret needs a name");
    let settle = |t: &mut dyn Turret, pass: &mut dyn FnMut(f64)| {
        let seen = poll_until(t, pass, 2.0, &mut |s| s.settled);
        seen[seen.len() - 1]
    };

    ok(t.command(30.0 * DEG, 20.0 * DEG), "command");
    let s = settle(t, pass);
    assert!(s.settled, "did not settle: {s:?}");
    assert!((s.pan_rad - 30.0 * DEG).abs() <= TOL, "{s:?}");
    assert!((s.tilt_rad - 20.0 * DEG).abs() <= TOL, "{s:?}");

    // Tilt beyond its limit is clamped; pan behind the wearer on the left (+175°)
    // goes to the nearer limit, +170°.
    ok(t.command(175.0 * DEG, 120.0 * DEG), "command");
    let s = settle(t, pass);
    assert!((s.target_tilt_rad - 90.0 * DEG).abs() < 1e-9, "{s:?}");
    assert!((s.target_pan_rad - 170.0 * DEG).abs() < 1e-9, "{s:?}");
    assert!(s.settled, "{s:?}");

    // Jump keeps the tilt target.
    ok(t.jump_pan(-45.0 * DEG), "jump");
    let s = settle(t, pass);
    assert!((s.target_pan_rad + 45.0 * DEG).abs() < 1e-9, "{s:?}");
    assert!((s.target_tilt_rad - 90.0 * DEG).abs() < 1e-9, "{s:?}");
    assert!((s.pan_rad + 45.0 * DEG).abs() <= TOL && s.settled, "{s:?}");

    ok(t.reset(), "reset");
    let s = settle(t, pass);
    assert!(s.target_pan_rad.abs() < 1e-9 && s.target_tilt_rad.abs() < 1e-9);
    assert!(s.settled && s.pan_rad.abs() <= TOL, "{s:?}");

    for bad in [f64::NAN, f64::INFINITY] {
        let Err(err) = t.command(bad, 0.0) else {
            panic!("accepted a non-finite pan {bad}")
        };
        assert!(matches!(err, TurretError::InvalidCommand { .. }), "{err:?}");
        let Err(err) = t.jump_pan(bad) else {
            panic!("accepted a non-finite jump {bad}")
        };
        assert!(matches!(err, TurretError::InvalidCommand { .. }), "{err:?}");
    }
    // A refused command changed nothing.
    let s = ok(t.state(), "state");
    assert!(s.target_pan_rad.abs() < 1e-9, "{s:?}");
}

/// The value of a call the suite needs to succeed, or a panic naming the call.
fn ok<T>(r: Result<T, TurretError>, what: &str) -> T {
    r.unwrap_or_else(|e| panic!("{what} failed: {e}"))
}
