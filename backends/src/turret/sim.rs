//! The simulated turret: the [`FirmwareModel`] (limits and P-controller) run in the
//! simulated time of the run.
//!
//! Like the other sim backends it reads the clock from the simulated body
//! ([`SharedBody`](crate::sim::SharedBody)'s `stamp_s`, which the walker advances): at
//! every call it first runs the control ticks that fell due since the last call (every
//! `1 / control_rate_hz` seconds of simulated time, counted from when it was made), then
//! handles the call. A state's stamp is the time of its last tick. If the clock jumps by
//! more than [`MAX_CATCH_UP_TICKS`] ticks, only that many are run (every motion has long
//! ended by then). The turret starts at home (pan ahead, tilt level).

use serde::{Deserialize, Serialize};

use super::{
    Dynamics, FirmwareModel, Turret, TurretError, TurretState, firmware_pan_deg, firmware_tilt_deg,
};
use crate::sim::SimContext;

/// The most control ticks one call runs to catch up with the clock (20 s at 50 Hz).
pub const MAX_CATCH_UP_TICKS: u64 = 1000;

/// Settings of the simulated turret (all have defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimTurretConfig {
    /// The firmware's controller (default: the paper's `Kp = 0.7` at 50 Hz).
    pub dynamics: Dynamics,
    /// An axis within this many degrees of its target counts as settled (default 1°).
    pub settle_tolerance_deg: f64,
}

impl Default for SimTurretConfig {
    fn default() -> Self {
        Self {
            dynamics: Dynamics::default(),
            settle_tolerance_deg: 1.0,
        }
    }
}

/// The simulated turret (see the module docs).
#[derive(Debug)]
pub struct SimTurret {
    sim: SimContext,
    config: SimTurretConfig,
    model: FirmwareModel,
    ticked_s: f64,
}

impl SimTurret {
    /// A simulated turret on the clock of `sim.body`, at home.
    pub fn new(sim: SimContext, config: SimTurretConfig) -> Result<Self, TurretError> {
        config.dynamics.validate()?;
        if !(config.settle_tolerance_deg.is_finite() && config.settle_tolerance_deg >= 0.0) {
            return Err(TurretError::InvalidConfig {
                reason: "settle_tolerance_deg must be zero or more".to_owned(),
            });
        }
        let ticked_s = sim.body.get().stamp_s;
        Ok(Self {
            model: FirmwareModel::new(config.dynamics),
            sim,
            config,
            ticked_s,
        })
    }

    /// The settings.
    pub fn config(&self) -> &SimTurretConfig {
        &self.config
    }

    /// The firmware model as of the last tick (firmware degrees).
    pub fn model(&self) -> &FirmwareModel {
        &self.model
    }

    /// Runs the control ticks due up to the body's clock.
    fn advance(&mut self) {
        let now_s = self.sim.body.get().stamp_s;
        let tick_s = self.config.dynamics.tick_s();
        if !now_s.is_finite() || now_s < self.ticked_s + tick_s {
            return;
        }
        // Small slack so that a clock stepped in exact multiples of the tick does not
        // lose ticks to rounding.
        let due = ((now_s - self.ticked_s) / tick_s + 1e-9).floor();
        let n = if due >= MAX_CATCH_UP_TICKS as f64 {
            MAX_CATCH_UP_TICKS
        } else {
            due as u64
        };
        for _ in 0..n {
            self.model.tick();
        }
        self.ticked_s = if n == MAX_CATCH_UP_TICKS {
            now_s
        } else {
            self.ticked_s + n as f64 * tick_s
        };
    }
}

fn finite(what: &str, v: f64) -> Result<(), TurretError> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(TurretError::InvalidCommand {
            reason: format!("{what} is {v}"),
        })
    }
}

impl Turret for SimTurret {
    fn name(&self) -> &str {
        "sim"
    }

    fn command(&mut self, pan_rad: f64, tilt_rad: f64) -> Result<(), TurretError> {
        finite("pan", pan_rad)?;
        finite("tilt", tilt_rad)?;
        self.advance();
        self.model
            .command(firmware_pan_deg(pan_rad), firmware_tilt_deg(tilt_rad));
        Ok(())
    }

    fn jump_pan(&mut self, pan_rad: f64) -> Result<(), TurretError> {
        finite("pan", pan_rad)?;
        self.advance();
        self.model.jump_pan(firmware_pan_deg(pan_rad));
        Ok(())
    }

    fn reset(&mut self) -> Result<(), TurretError> {
        self.advance();
        self.model.reset();
        Ok(())
    }

    fn state(&mut self) -> Result<TurretState, TurretError> {
        self.advance();
        let m = &self.model;
        Ok(TurretState::from_firmware(
            m.pan_deg,
            m.tilt_deg,
            (m.target_pan_deg, m.target_tilt_deg),
            self.ticked_s,
            self.config.settle_tolerance_deg,
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sim::Body;
    use crate::turret::conformance::{poll_until, turret_conformance};

    fn rig() -> (SimContext, SimTurret) {
        let sim = SimContext::demo();
        let t = SimTurret::new(sim.clone(), SimTurretConfig::default()).unwrap();
        (sim, t)
    }

    fn passer(sim: &SimContext) -> impl FnMut(f64) + '_ {
        move |dt| {
            let b = sim.body.get();
            sim.body.set(Body {
                stamp_s: b.stamp_s + dt,
                ..b
            });
        }
    }

    #[test]
    fn sim_conformance() {
        let (sim, mut t) = rig();
        turret_conformance(&mut t, &mut passer(&sim));
    }

    #[test]
    fn sim_through_the_config() {
        let sim = SimContext::demo();
        let mut t = crate::turret::TurretConfig::default()
            .open(&crate::OpenContext::sim(&sim))
            .unwrap();
        assert_eq!(t.name(), "sim");
        turret_conformance(t.as_mut(), &mut passer(&sim));
    }

    #[test]
    fn sim_a_90_degree_step_takes_a_third_of_a_second_of_sim_time() {
        let (sim, mut t) = rig();
        t.command(90f64.to_radians(), 0.0).unwrap();
        let seen = poll_until(&mut t, &mut passer(&sim), 2.0, &mut |s| {
            (s.pan_rad - 90f64.to_radians()).abs() <= 1.001f64.to_radians()
        });
        let took = seen.last().unwrap().stamp_s - seen[0].stamp_s;
        assert!((0.3..=0.36).contains(&took), "{took} s");
    }

    #[test]
    fn sim_the_long_way_round() {
        let (sim, mut t) = rig();
        let mut pass = passer(&sim);
        t.command(170f64.to_radians(), 0.0).unwrap();
        poll_until(&mut t, &mut pass, 3.0, &mut |s| s.settled);
        // Firmware 370° (= pan 190°, behind on the left) becomes 10°: −170°.
        t.command(190f64.to_radians(), 0.0).unwrap();
        let seen = poll_until(&mut t, &mut pass, 3.0, &mut |s| s.settled);
        let last = seen.last().unwrap();
        assert!((last.pan_rad + 170f64.to_radians()).abs() <= 1.001f64.to_radians());
        assert!(
            seen.windows(2)
                .all(|w| w[1].pan_rad <= w[0].pan_rad + 1e-12)
        );
        assert!(seen.iter().any(|s| s.pan_rad.abs() <= 3f64.to_radians()));
        let took = last.stamp_s - seen[0].stamp_s;
        assert!((1.1..=1.3).contains(&took), "{took} s");
    }

    #[test]
    fn sim_time_that_stands_still_moves_nothing_and_a_long_gap_is_capped() {
        let (sim, mut t) = rig();
        t.command(1.0, 0.5).unwrap();
        let a = t.state().unwrap();
        let b = t.state().unwrap();
        assert_eq!(a, b);
        assert_eq!(a.pan_rad, 0.0);
        let body = sim.body.get();
        sim.body.set(Body {
            stamp_s: body.stamp_s + 3600.0,
            ..body
        });
        let s = t.state().unwrap();
        assert!(s.settled);
        assert_eq!(s.stamp_s, body.stamp_s + 3600.0);
    }
}
