//! The `sim` base: a differential drive that moves the simulated body.
//!
//! Each [`Base::odometry`] call integrates the body from the previous call to `now_s`
//! (in steps of at most 10 ms): the speed and the turn rate move towards the command at
//! most at the acceleration limits, the body is not let through walls (it stops at one,
//! as a bumper would stop a robot), and the odometry integrates the same motion with a
//! wheel scale error and a heading drift per metre, so that it drifts from the truth as
//! real odometry does.

use serde::{Deserialize, Serialize};
use waymark_maps::pose::{Pose2, heading, pose2, position};

use super::{Base, BaseError, Odometry, check_command};
use crate::sim::{Body, SimContext};

/// Settings of the sim base: `[base] backend = "sim"`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimBaseConfig {
    /// Top speed, m/s.
    pub max_speed_m_s: f64,
    /// Top turn rate, rad/s.
    pub max_turn_rate_rad_s: f64,
    /// Linear acceleration limit, m/s².
    pub accel_m_s2: f64,
    /// Angular acceleration limit, rad/s².
    pub turn_accel_rad_s2: f64,
    /// Odometry's distance over the true distance (1.02: the wheels read 2 % long).
    pub odometry_scale: f64,
    /// Odometry's heading error per metre driven, radians.
    pub odometry_drift_rad_per_m: f64,
}

impl Default for SimBaseConfig {
    fn default() -> Self {
        Self {
            max_speed_m_s: 1.0,
            max_turn_rate_rad_s: 2.0,
            accel_m_s2: 1.0,
            turn_accel_rad_s2: 4.0,
            odometry_scale: 1.02,
            odometry_drift_rad_per_m: 0.01,
        }
    }
}

/// The simulated differential drive (see the module docs).
pub struct SimBase {
    context: SimContext,
    config: SimBaseConfig,
    command: (f64, f64),
    velocity: (f64, f64),
    odometry: Pose2,
    last_s: f64,
}

impl SimBase {
    /// A base carrying `context`'s body, its odometry at the origin.
    pub fn new(context: SimContext, config: SimBaseConfig) -> Result<Self, BaseError> {
        let positive = [
            config.max_speed_m_s,
            config.max_turn_rate_rad_s,
            config.accel_m_s2,
            config.turn_accel_rad_s2,
            config.odometry_scale,
        ];
        if positive.iter().any(|v| !(v.is_finite() && *v > 0.0))
            || !config.odometry_drift_rad_per_m.is_finite()
        {
            return Err(BaseError::InvalidConfig {
                reason: "the sim base's limits and odometry scale must be positive numbers"
                    .to_owned(),
            });
        }
        let last_s = context.body.get().stamp_s;
        Ok(Self {
            context,
            config,
            command: (0.0, 0.0),
            velocity: (0.0, 0.0),
            odometry: pose2(0.0, 0.0, 0.0),
            last_s,
        })
    }

    /// The speed and turn rate the base moves at now.
    pub fn velocity(&self) -> (f64, f64) {
        self.velocity
    }

    fn advance(&mut self, dt: f64) {
        let c = &self.config;
        let toward = |v: f64, target: f64, step: f64| v + (target - v).clamp(-step, step);
        self.velocity.0 = toward(self.velocity.0, self.command.0, c.accel_m_s2 * dt);
        self.velocity.1 = toward(self.velocity.1, self.command.1, c.turn_accel_rad_s2 * dt);
        let (v, w) = self.velocity;
        let body = self.context.body.get();
        let th = heading(&body.pose) + 0.5 * w * dt;
        let p = position(&body.pose);
        let next = nalgebra::Point2::new(p.x + v * dt * th.cos(), p.y + v * dt * th.sin());
        let blocked = !self.context.world.is_free(next);
        let (moved, next) = if blocked {
            self.velocity.0 = 0.0;
            (0.0, p)
        } else {
            (v * dt, next)
        };
        let heading_now = heading(&body.pose) + w * dt;
        self.context.body.set(Body {
            pose: pose2(next.x, next.y, heading_now),
            stamp_s: body.stamp_s + dt,
        });
        let o = position(&self.odometry);
        let oth = heading(&self.odometry) + w * dt + c.odometry_drift_rad_per_m * moved.abs();
        let d = moved * c.odometry_scale;
        let mid = heading(&self.odometry) + 0.5 * (oth - heading(&self.odometry));
        self.odometry = pose2(o.x + d * mid.cos(), o.y + d * mid.sin(), oth);
    }
}

impl Base for SimBase {
    fn name(&self) -> &str {
        "sim"
    }

    fn command(&mut self, v_m_s: f64, omega_rad_s: f64) -> Result<(), BaseError> {
        check_command(v_m_s, omega_rad_s)?;
        let c = &self.config;
        self.command = (
            v_m_s.clamp(-c.max_speed_m_s, c.max_speed_m_s),
            omega_rad_s.clamp(-c.max_turn_rate_rad_s, c.max_turn_rate_rad_s),
        );
        Ok(())
    }

    fn odometry(&mut self, now_s: f64) -> Result<Odometry, BaseError> {
        while now_s - self.last_s > 1e-9 {
            let dt = (now_s - self.last_s).min(0.01);
            self.advance(dt);
            self.last_s += dt;
        }
        Ok(Odometry {
            pose: self.odometry,
            stamp_s: self.last_s,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn it_accelerates_drives_turns_and_its_odometry_drifts() {
        let sim = SimContext::demo();
        let start = sim.body.true_pose();
        let mut b = SimBase::new(sim.clone(), SimBaseConfig::default()).unwrap();
        b.command(0.5, 0.0).unwrap();
        let o = b.odometry(0.2).unwrap();
        // 0.2 s at 1 m/s² reaches 0.2 m/s, not 0.5.
        assert!((b.velocity().0 - 0.2).abs() < 1e-9, "{:?}", b.velocity());
        assert!(o.pose.translation.vector.x > 0.0);
        let o = b.odometry(4.2).unwrap();
        let truth = (position(&sim.body.true_pose()) - position(&start)).norm();
        let odo = o.pose.translation.vector.norm();
        // The wheels read 2 % long (the drift bends the odometry's path a little).
        assert!((odo / truth - 1.02).abs() < 0.005, "{odo} {truth}");
        assert!((o.stamp_s - 4.2).abs() < 1e-9);
        b.command(0.0, 1.0).unwrap();
        b.odometry(5.2).unwrap();
        let turned =
            waymark_maps::angle::difference(heading(&sim.body.true_pose()), heading(&start));
        assert!(turned > 0.5, "{turned}");
        // Limits clamp.
        b.command(9.0, -9.0).unwrap();
        assert_eq!(b.command, (1.0, -2.0));
    }

    #[test]
    fn a_wall_stops_it() {
        let sim = SimContext::demo();
        let mut b = SimBase::new(sim.clone(), SimBaseConfig::default()).unwrap();
        // Turn west and drive for a long time: the corridor's end wall stops the body.
        sim.body.set(Body {
            pose: pose2(
                position(&sim.body.true_pose()).x,
                position(&sim.body.true_pose()).y,
                std::f64::consts::PI,
            ),
            stamp_s: 0.0,
        });
        b.command(1.0, 0.0).unwrap();
        b.odometry(120.0).unwrap();
        assert!(sim.world.is_free(sim.body.true_position()));
        assert_eq!(b.velocity().0, 0.0);
    }
}
