//! A constant-velocity Kalman filter on the floor pose `(x, y, θ, vx, vy, ω)`.
//!
//! Process model: white acceleration (continuous spectral densities
//! `accel_psd` for x and y, `angular_accel_psd` for θ), so over `dt` the process noise
//! per axis is `q · [[dt³/3, dt²/2], [dt²/2, dt]]`. Measurement: the pose `(x, y, θ)`
//! from one face observation with a covariance that grows with the observation range
//! ([`NoiseModel`]). Each measurement is gated by its squared Mahalanobis distance
//! `νᵀ S⁻¹ ν` against a χ² bound (3 degrees of freedom; 11.34 is the 99 % point).

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};
use waymark_maps::angle;
use waymark_maps::pose::{Pose2, heading, pose2};

type Vector6 = SVector<f64, 6>;
type Matrix6 = SMatrix<f64, 6, 6>;
type Matrix3x6 = SMatrix<f64, 3, 6>;

/// Measurement noise of a pose from one face, growing linearly with range.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseModel {
    /// Position standard deviation per axis at zero range, metres (default 0.02).
    pub position_sigma_m: f64,
    /// Growth of the position standard deviation per metre of range (default 0.015).
    pub position_sigma_per_m: f64,
    /// Heading standard deviation at zero range, degrees (default 1.0).
    pub heading_sigma_deg: f64,
    /// Growth of the heading standard deviation per metre of range, degrees (default 0.5).
    pub heading_sigma_per_m_deg: f64,
}

impl Default for NoiseModel {
    fn default() -> Self {
        Self {
            position_sigma_m: 0.02,
            position_sigma_per_m: 0.015,
            heading_sigma_deg: 1.0,
            heading_sigma_per_m_deg: 0.5,
        }
    }
}

impl NoiseModel {
    /// The measurement covariance of a pose seen from `range_m`.
    pub fn covariance(&self, range_m: f64) -> Matrix3<f64> {
        let range_m = range_m.max(0.0);
        let sp = self.position_sigma_m + self.position_sigma_per_m * range_m;
        let sh = (self.heading_sigma_deg + self.heading_sigma_per_m_deg * range_m).to_radians();
        Matrix3::from_diagonal(&Vector3::new(sp * sp, sp * sp, sh * sh))
    }
}

/// Settings of the [`PoseFilter`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FilterConfig {
    /// Spectral density of the white acceleration in x and y, (m/s²)²·s (default 0.1).
    pub accel_psd: f64,
    /// Spectral density of the white angular acceleration, (rad/s²)²·s (default 0.2).
    pub angular_accel_psd: f64,
    /// Initial standard deviation of the velocity, m/s (default 0.7).
    pub initial_speed_sigma_mps: f64,
    /// Initial standard deviation of the turn rate, degrees per second (default 60).
    pub initial_turn_rate_sigma_dps: f64,
    /// χ² gate on the squared Mahalanobis distance of a measurement (default 11.34:
    /// 3 degrees of freedom, 99 %).
    pub gate_chi2: f64,
    /// Measurement noise.
    pub noise: NoiseModel,
}

impl Default for FilterConfig {
    fn default() -> Self {
        Self {
            accel_psd: 0.1,
            angular_accel_psd: 0.2,
            initial_speed_sigma_mps: 0.7,
            initial_turn_rate_sigma_dps: 60.0,
            gate_chi2: 11.34,
            noise: NoiseModel::default(),
        }
    }
}

/// What became of one measurement.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Update {
    /// Fused; the squared Mahalanobis distance it had.
    Accepted {
        /// `νᵀ S⁻¹ ν`.
        mahalanobis2: f64,
    },
    /// Outside the gate; the filter is unchanged.
    Rejected {
        /// `νᵀ S⁻¹ ν`.
        mahalanobis2: f64,
    },
}

/// The constant-velocity Kalman filter (see the module docs).
#[derive(Clone, Debug)]
pub struct PoseFilter {
    config: FilterConfig,
    x: Vector6,
    p: Matrix6,
    stamp_s: f64,
}

fn h() -> Matrix3x6 {
    let mut h = Matrix3x6::zeros();
    h[(0, 0)] = 1.0;
    h[(1, 1)] = 1.0;
    h[(2, 2)] = 1.0;
    h
}

impl PoseFilter {
    /// A filter started at a measured pose (zero velocity, uncertain).
    pub fn new(config: FilterConfig, pose: &Pose2, range_m: f64, stamp_s: f64) -> Self {
        let r = config.noise.covariance(range_m);
        let sv = config.initial_speed_sigma_mps;
        let sw = config.initial_turn_rate_sigma_dps.to_radians();
        let mut p = Matrix6::zeros();
        p.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
        p[(3, 3)] = sv * sv;
        p[(4, 4)] = sv * sv;
        p[(5, 5)] = sw * sw;
        let x = Vector6::new(
            pose.translation.x,
            pose.translation.y,
            heading(pose),
            0.0,
            0.0,
            0.0,
        );
        Self {
            config,
            x,
            p,
            stamp_s,
        }
    }

    /// The time of the state, seconds.
    pub fn stamp_s(&self) -> f64 {
        self.stamp_s
    }

    /// The state `(x, y, θ, vx, vy, ω)`.
    pub fn state(&self) -> [f64; 6] {
        [
            self.x[0], self.x[1], self.x[2], self.x[3], self.x[4], self.x[5],
        ]
    }

    /// The pose of the state.
    pub fn pose(&self) -> Pose2 {
        pose2(self.x[0], self.x[1], self.x[2])
    }

    /// The RMS position standard deviation `√((σx² + σy²) / 2)`, metres.
    pub fn position_sigma_m(&self) -> f64 {
        ((self.p[(0, 0)] + self.p[(1, 1)]) / 2.0).max(0.0).sqrt()
    }

    /// The heading standard deviation, radians.
    pub fn heading_sigma_rad(&self) -> f64 {
        self.p[(2, 2)].max(0.0).sqrt()
    }

    fn transition(&self, dt: f64) -> (Matrix6, Matrix6) {
        let mut f = Matrix6::identity();
        let mut q = Matrix6::zeros();
        let (d3, d2) = (dt * dt * dt / 3.0, dt * dt / 2.0);
        for (i, psd) in [
            (0, self.config.accel_psd),
            (1, self.config.accel_psd),
            (2, self.config.angular_accel_psd),
        ] {
            f[(i, i + 3)] = dt;
            q[(i, i)] = psd * d3;
            q[(i, i + 3)] = psd * d2;
            q[(i + 3, i)] = psd * d2;
            q[(i + 3, i + 3)] = psd * dt;
        }
        (f, q)
    }

    /// The pose predicted to `stamp_s` without changing the filter.
    pub fn predicted_pose(&self, stamp_s: f64) -> Pose2 {
        let dt = (stamp_s - self.stamp_s).max(0.0);
        pose2(
            self.x[0] + dt * self.x[3],
            self.x[1] + dt * self.x[4],
            self.x[2] + dt * self.x[5],
        )
    }

    /// The RMS position standard deviation predicted to `stamp_s`, metres.
    pub fn predicted_position_sigma_m(&self, stamp_s: f64) -> f64 {
        let mut f = self.clone();
        f.predict(stamp_s);
        f.position_sigma_m()
    }

    /// Advances the state to `stamp_s` (no-op for earlier stamps).
    pub fn predict(&mut self, stamp_s: f64) {
        let dt = stamp_s - self.stamp_s;
        if dt.is_nan() || dt <= 0.0 {
            return;
        }
        let (f, q) = self.transition(dt);
        self.x = f * self.x;
        self.x[2] = angle::normalize(self.x[2]);
        self.p = f * self.p * f.transpose() + q;
        self.stamp_s = stamp_s;
    }

    /// The innovation and its covariance for a measured pose at the current stamp.
    fn innovation(&self, pose: &Pose2, range_m: f64) -> (Vector3<f64>, Matrix3<f64>) {
        let nu = Vector3::new(
            pose.translation.x - self.x[0],
            pose.translation.y - self.x[1],
            angle::difference(heading(pose), self.x[2]),
        );
        let s = h() * self.p * h().transpose() + self.config.noise.covariance(range_m);
        (nu, s)
    }

    /// The squared Mahalanobis distance of a measured pose taken at `stamp_s` (after
    /// prediction), without changing the filter.
    pub fn mahalanobis2(&self, pose: &Pose2, range_m: f64, stamp_s: f64) -> f64 {
        let mut f = self.clone();
        f.predict(stamp_s);
        let (nu, s) = f.innovation(pose, range_m);
        s.try_inverse()
            .map_or(f64::INFINITY, |si| (nu.transpose() * si * nu)[(0, 0)])
    }

    /// Predicts to `stamp_s` and fuses the measured pose if it passes the gate.
    pub fn update(&mut self, pose: &Pose2, range_m: f64, stamp_s: f64) -> Update {
        self.predict(stamp_s);
        let (nu, s) = self.innovation(pose, range_m);
        let Some(si) = s.try_inverse() else {
            return Update::Rejected {
                mahalanobis2: f64::INFINITY,
            };
        };
        let m2 = (nu.transpose() * si * nu)[(0, 0)];
        if m2.is_nan() || m2 > self.config.gate_chi2 {
            return Update::Rejected { mahalanobis2: m2 };
        }
        let k = self.p * h().transpose() * si;
        self.x += k * nu;
        self.x[2] = angle::normalize(self.x[2]);
        // Joseph form keeps P symmetric and positive.
        let i_kh = Matrix6::identity() - k * h();
        let r = self.config.noise.covariance(range_m);
        self.p = i_kh * self.p * i_kh.transpose() + k * r * k.transpose();
        Update::Accepted { mahalanobis2: m2 }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_still_target_converges_and_a_far_outlier_is_gated() {
        let cfg = FilterConfig::default();
        let mut f = PoseFilter::new(cfg, &pose2(1.0, 2.0, 0.3), 2.0, 0.0);
        for k in 1..60 {
            let u = f.update(&pose2(1.0, 2.0, 0.3), 2.0, f64::from(k) / 15.0);
            assert!(matches!(u, Update::Accepted { .. }));
        }
        assert!(f.position_sigma_m() < 0.035, "{}", f.position_sigma_m());
        let u = f.update(&pose2(2.0, 2.0, 0.3), 2.0, 4.1);
        assert!(matches!(u, Update::Rejected { mahalanobis2 } if mahalanobis2 > 100.0));
        assert!((f.pose().translation.x - 1.0).abs() < 1e-6);
    }

    #[test]
    fn heading_innovation_wraps() {
        let mut f = PoseFilter::new(FilterConfig::default(), &pose2(0.0, 0.0, 3.1), 1.0, 0.0);
        let u = f.update(&pose2(0.0, 0.0, -3.1), 1.0, 0.1);
        assert!(matches!(u, Update::Accepted { .. }), "{u:?}");
        assert!(angle::difference(heading(&f.pose()), std::f64::consts::PI).abs() < 0.05);
    }
}
