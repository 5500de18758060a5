//! The mapping robot's eyes: the turret camera keeping the operator's reference cuboid
//! in view and recording every face it sees, and the paper's manual "switch marker"
//! (`waymark map --survey`).
//!
//! Each [`SurveyRig::step`] grabs a frame (at the configured frame rate), detects the
//! faces with OpenCV, turns every face of a known cuboid within the tracking range (the
//! paper's, for the marker size: 4.25 m for 20 cm) into a [`FaceObservation`] (the
//! turret's pan and tilt at the frame), and points the turret at the biggest face of the
//! reference cuboid. The first cuboid seen is the reference (and the survey's
//! anchor).
//!
//! A switch ([`SurveyRig::switch_marker`], while the operator holds the robot still):
//!
//! 1. **hold** — keep looking at the reference for [`SWITCH_HOLD_S`] (the robot's pose
//!    under the reference, averaged by the solver);
//! 2. **sweep** — pan from the current direction out to the left limit, then to the
//!    right limit, at [`SWEEP_RATE_DEG_S`], noting every face of *another* cuboid seen
//!    and where; the cuboid whose face looked biggest (the nearest, as a rule) is the
//!    next reference — the paper's rule, a cuboid nearer than the one tracked;
//! 3. **acquire** — turn back to it and, once it is found again (within
//!    [`SWEEP_LIMIT_S`]), look at it for [`SWITCH_HOLD_S`];
//!
//! then the [`Transition`] from the start of the hold to the end of the acquisition is
//! reported and the new cuboid is the reference. A sweep that saw no other cuboid, or a
//! cuboid not found again, gives up and goes back to the reference
//! ([`SurveyEvent::SwitchFailed`]): the operator drives nearer to the next cuboid and
//! tries again.
//!
//! The survey solver (`waymark_maps::survey::solve`) turns the observations and the
//! transitions into the trajectory and the marker database afterwards.

use std::collections::HashMap;

use waymark_maps::survey::{
    CuboidTemplate, FaceObservation, RigGeometry, Transition, base_from_camera,
};

use crate::camera::Camera;
use crate::localizer::LocalizerError;
use crate::localizer::aruco::{
    ArucoConfig, ArucoDevices, FramePacer, aim_at_pixel, onto_run_clock, open_devices,
};
use crate::open::OpenContext;
use crate::sim::camera::SharedPanTilt;
use crate::turret::Turret;
use crate::vision::Dictionary;
use crate::vision::detect::{AMBIGUITY_RATIO, Detector, PoseSolution};

/// How long a switch looks at each of the two cuboids, seconds.
pub const SWITCH_HOLD_S: f64 = 0.8;
/// How fast the turret sweeps for the next cuboid, degrees per second.
pub const SWEEP_RATE_DEG_S: f64 = 90.0;
/// A cuboid chosen by the sweep and not found again within this long is given up,
/// seconds.
pub const SWEEP_LIMIT_S: f64 = 4.0;
/// The sweep's pan limits, degrees either side of forward.
pub const SWEEP_PAN_DEG: f64 = 120.0;

#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    Track,
    /// Looking at the reference; `seen` once it was in a frame of the hold.
    Hold {
        start_s: f64,
        seen: bool,
    },
    /// Out to the left limit (`left`), then to the right; the best other cuboid so far:
    /// (id, face side in pixels, pan and tilt that centre it).
    Sweep {
        start_s: f64,
        left: bool,
        tilt_rad: f64,
        best: Option<(u32, f64, f64, f64)>,
    },
    /// Turning back to `to` (seen at pan, tilt), until it is in view again.
    Return {
        start_s: f64,
        since_s: f64,
        to: u32,
        pan_rad: f64,
        tilt_rad: f64,
    },
    Acquire {
        start_s: f64,
        since_s: f64,
        to: u32,
    },
}

/// What a step found worth telling the operator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum SurveyEvent {
    /// The first cuboid seen: the survey's anchor and first reference.
    Anchored {
        /// Its id.
        cuboid: u32,
    },
    /// A switch ended: from now on the robot is localized from `to_cuboid`.
    Switched(Transition),
    /// The sweep found no other cuboid: still on the old reference.
    SwitchFailed {
        /// The reference kept.
        cuboid: u32,
    },
}

/// One frame's worth of the survey.
#[derive(Clone, Debug, Default)]
pub struct SurveyStep {
    /// The frame's time, seconds on the run's clock.
    pub stamp_s: f64,
    /// Every face of a known cuboid in the frame.
    pub observations: Vec<FaceObservation>,
    /// Whether a face of the reference was in the frame.
    pub reference_seen: bool,
    /// An anchor, a finished switch or a failed one.
    pub event: Option<SurveyEvent>,
}

/// The turret camera of the mapping robot (see the module docs).
pub struct SurveyRig {
    camera: Box<dyn Camera>,
    turret: Box<dyn Turret>,
    detector: Detector,
    pinhole: [f64; 4],
    rig: RigGeometry,
    pan_tilt: Option<SharedPanTilt>,
    cuboid_of_face: HashMap<u32, u32>,
    /// Faces farther than this are not used: the paper's tracking range for the marker
    /// size, beyond which a pose is too noisy (and its planar ambiguity too close) to
    /// place a cuboid or the robot by.
    range_m: f64,
    reference: Option<u32>,
    /// Where the turret last centred the reference (pan, tilt): held while it is out of
    /// view, and returned to after a failed switch.
    reference_aim: Option<(f64, f64)>,
    phase: Phase,
    /// Frames at most at the configured rate, on a clock that never goes back.
    pacer: FramePacer,
}

impl std::fmt::Debug for SurveyRig {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("SurveyRig")
            .field("camera", &self.camera.name())
            .field("turret", &self.turret.name())
            .field("reference", &self.reference)
            .field("phase", &self.phase)
            .finish_non_exhaustive()
    }
}

impl SurveyRig {
    /// Opens the camera, turret and detector of `config` (the rig's `[localizer]`
    /// section) for markers of `dictionary` with sides of `marker_length_m`, recording
    /// the cuboids of `templates`.
    pub fn open(
        config: &ArucoConfig,
        dictionary: Dictionary,
        marker_length_m: f64,
        templates: &[CuboidTemplate],
        ctx: &OpenContext<'_>,
    ) -> Result<Self, LocalizerError> {
        let d = open_devices(config, dictionary, marker_length_m, ctx)?;
        let mut rig = Self::new(d, templates, ctx.rig, config.frame_rate_hz);
        rig.range_m = crate::localizer::sim::tracking_range_m(marker_length_m);
        Ok(rig)
    }

    /// A survey on opened devices mounted as `rig`, grabbing at most `frame_rate_hz`
    /// frames a second.
    pub fn new(
        devices: ArucoDevices,
        templates: &[CuboidTemplate],
        rig: RigGeometry,
        frame_rate_hz: f64,
    ) -> Self {
        let k = devices.intrinsics.camera_matrix;
        let cuboid_of_face = templates
            .iter()
            .flat_map(|t| t.faces.iter().map(move |(id, _)| (*id, t.id)))
            .collect();
        Self {
            camera: devices.camera,
            turret: devices.turret,
            detector: devices.detector,
            pinhole: [k[(0, 0)], k[(1, 1)], k[(0, 2)], k[(1, 2)]],
            rig,
            pan_tilt: devices.pan_tilt,
            cuboid_of_face,
            range_m: f64::INFINITY,
            reference: None,
            reference_aim: None,
            phase: Phase::Track,
            pacer: FramePacer::new(if frame_rate_hz.is_finite() && frame_rate_hz > 0.0 {
                1.0 / frame_rate_hz
            } else {
                0.0
            }),
        }
    }

    /// The cuboid the robot is localized from, once one has been seen.
    pub fn reference(&self) -> Option<u32> {
        self.reference
    }

    /// True while a switch is under way (the robot must stand still).
    pub fn switching(&self) -> bool {
        self.phase != Phase::Track
    }

    /// The operator's "switch marker" at `now_s` (ignored before the first cuboid and
    /// during a switch).
    pub fn switch_marker(&mut self, now_s: f64) {
        if self.reference.is_some() && self.phase == Phase::Track {
            self.phase = Phase::Hold {
                start_s: now_s,
                seen: false,
            };
        }
    }

    /// Points the turret home (the end of the run).
    pub fn park(&mut self) -> Result<(), LocalizerError> {
        self.turret.reset().map_err(Into::into)
    }

    /// One frame at `now_s` (seconds on the run's clock, never decreasing), or `None`
    /// when the next frame is not due yet.
    pub fn step(&mut self, now_s: f64) -> Result<Option<SurveyStep>, LocalizerError> {
        if !self.pacer.due(now_s)? {
            return Ok(None);
        }
        let state = self.turret.state()?;
        if let Some(h) = &self.pan_tilt {
            let mut g = h.lock().unwrap_or_else(std::sync::PoisonError::into_inner);
            *g = (state.pan_rad, state.tilt_rad);
        }
        let mut frame = self.camera.grab()?;
        onto_run_clock(self.camera.as_ref(), &mut frame, now_s);
        let image = frame.image.to_mat()?;
        let detections = self.detector.detect(&image)?;
        let mut step = SurveyStep {
            stamp_s: frame.stamp_s,
            ..SurveyStep::default()
        };
        // The biggest face per cuboid in view, for aiming (a cuboid beyond the range too:
        // the turret keeps it in view until it is near enough to be used).
        let mut biggest: HashMap<u32, (f64, [f64; 2])> = HashMap::new();
        let mut in_range = std::collections::HashSet::new();
        for d in &detections {
            let Some(&cuboid) = self.cuboid_of_face.get(&d.aruco_id) else {
                continue;
            };
            let base_from_cam = base_from_camera(&self.rig, state.pan_rad, state.tilt_rad);
            let Some(chosen) = upright(&d.solutions, &base_from_cam) else {
                continue;
            };
            if chosen.camera_from_face.translation.vector.norm() <= self.range_m {
                in_range.insert(cuboid);
                step.observations.push(FaceObservation {
                    stamp_s: frame.stamp_s,
                    aruco_id: d.aruco_id,
                    camera_from_face: chosen.camera_from_face,
                    pan_rad: state.pan_rad,
                    tilt_rad: state.tilt_rad,
                });
            }
            let centre = d
                .corners
                .iter()
                .fold([0.0, 0.0], |a, c| [a[0] + c[0] / 4.0, a[1] + c[1] / 4.0]);
            let e = biggest.entry(cuboid).or_insert((0.0, centre));
            if d.side_px > e.0 {
                *e = (d.side_px, centre);
            }
        }
        let reference = match self.reference {
            Some(r) => r,
            None => {
                // The first cuboid seen in range (the biggest face) anchors the survey;
                // until then the turret follows the biggest face in view.
                let Some((&first, _)) = biggest
                    .iter()
                    .filter(|(c, _)| in_range.contains(*c))
                    .max_by(|a, b| a.1.0.total_cmp(&b.1.0))
                else {
                    if let Some((_, &(_, centre))) =
                        biggest.iter().max_by(|a, b| a.1.0.total_cmp(&b.1.0))
                    {
                        let (p, tl) =
                            aim_at_pixel(self.pinhole, centre, state.pan_rad, state.tilt_rad);
                        self.turret.command(p, tl)?;
                    }
                    return Ok(Some(step));
                };
                self.reference = Some(first);
                step.event = Some(SurveyEvent::Anchored { cuboid: first });
                first
            }
        };
        step.reference_seen = in_range.contains(&reference);
        let t = frame.stamp_s;
        let aim_at = |c: u32| biggest.get(&c).map(|&(_, centre)| centre);
        let target;
        match self.phase {
            Phase::Track => {
                target = aim_at(reference)
                    .map(Aim::Pixel)
                    .or(self.reference_aim.map(|(p, t)| Aim::Angles(p, t)));
            }
            Phase::Hold { start_s, seen } => {
                target = aim_at(reference)
                    .map(Aim::Pixel)
                    .or(self.reference_aim.map(|(p, t)| Aim::Angles(p, t)));
                let seen = seen || step.reference_seen;
                self.phase = Phase::Hold { start_s, seen };
                if seen && t - start_s >= SWITCH_HOLD_S {
                    // Sweep at the height the reference was seen at: the cuboids hang at
                    // one height, and a level sweep misses a near one above the camera.
                    self.phase = Phase::Sweep {
                        start_s,
                        left: true,
                        tilt_rad: self.reference_aim.map_or(state.tilt_rad, |a| a.1),
                        best: None,
                    };
                } else if !seen && t - start_s >= 2.0 * SWITCH_HOLD_S {
                    // The solver needs the old cuboid seen during the stop.
                    tracing::warn!("the reference cuboid {reference} is not in view: no switch");
                    self.phase = Phase::Track;
                    step.event = Some(SurveyEvent::SwitchFailed { cuboid: reference });
                }
            }
            Phase::Sweep {
                start_s,
                left,
                tilt_rad: sweep_tilt,
                mut best,
            } => {
                for (&c, &(side, centre)) in &biggest {
                    if c != reference && in_range.contains(&c) && best.is_none_or(|b| side > b.1) {
                        let (p, tl) =
                            aim_at_pixel(self.pinhole, centre, state.pan_rad, state.tilt_rad);
                        best = Some((c, side, p, tl));
                    }
                }
                let limit = SWEEP_PAN_DEG.to_radians();
                let dt = self.pacer.period_s.max(1.0 / 30.0);
                let stride = SWEEP_RATE_DEG_S.to_radians() * dt;
                if left {
                    let p = (state.target_pan_rad + stride).min(limit);
                    self.phase = Phase::Sweep {
                        start_s,
                        left: p < limit,
                        tilt_rad: sweep_tilt,
                        best,
                    };
                    target = Some(Aim::Angles(p, sweep_tilt));
                } else if state.target_pan_rad > -limit {
                    let p = (state.target_pan_rad - stride).max(-limit);
                    self.phase = Phase::Sweep {
                        start_s,
                        left: false,
                        tilt_rad: sweep_tilt,
                        best,
                    };
                    target = Some(Aim::Angles(p, sweep_tilt));
                } else if let Some((to, _, pan_rad, tilt_rad)) = best {
                    self.phase = Phase::Return {
                        start_s,
                        since_s: t,
                        to,
                        pan_rad,
                        tilt_rad,
                    };
                    target = Some(Aim::Angles(pan_rad, tilt_rad));
                } else {
                    tracing::warn!("the sweep saw no other cuboid");
                    self.phase = Phase::Track;
                    target = self.reference_aim.map(|(p, t)| Aim::Angles(p, t));
                    step.event = Some(SurveyEvent::SwitchFailed { cuboid: reference });
                }
            }
            Phase::Return {
                start_s,
                since_s,
                to,
                pan_rad,
                tilt_rad,
            } => {
                if let Some(centre) = aim_at(to).filter(|_| in_range.contains(&to)) {
                    self.phase = Phase::Acquire {
                        start_s,
                        since_s: t,
                        to,
                    };
                    target = Some(Aim::Pixel(centre));
                } else if t - since_s > SWEEP_LIMIT_S {
                    tracing::warn!("cuboid {to} not found again after the sweep");
                    self.phase = Phase::Track;
                    target = self.reference_aim.map(|(p, t)| Aim::Angles(p, t));
                    step.event = Some(SurveyEvent::SwitchFailed { cuboid: reference });
                } else {
                    target = Some(Aim::Angles(pan_rad, tilt_rad));
                }
            }
            Phase::Acquire {
                start_s,
                since_s,
                to,
            } => {
                target = aim_at(to).map(Aim::Pixel);
                if t - since_s >= SWITCH_HOLD_S {
                    let tr = Transition {
                        start_s,
                        end_s: t,
                        from_cuboid: reference,
                        to_cuboid: to,
                    };
                    self.reference = Some(to);
                    self.reference_aim = None;
                    self.phase = Phase::Track;
                    step.event = Some(SurveyEvent::Switched(tr));
                }
            }
        }
        let command = match target {
            Some(Aim::Pixel(centre)) => Some(aim_at_pixel(
                self.pinhole,
                centre,
                state.pan_rad,
                state.tilt_rad,
            )),
            Some(Aim::Angles(p, t)) => Some((p, t)),
            None => None,
        };
        if matches!(self.phase, Phase::Track | Phase::Hold { .. })
            && matches!(target, Some(Aim::Pixel(_)))
            && let Some(aim) = command
        {
            self.reference_aim = Some(aim);
        }
        if let Some((pan, tilt)) = command {
            self.turret.command(pan, tilt)?;
        }
        Ok(Some(step))
    }
}

/// The planar ambiguity resolved by what a cuboid is: its faces are vertical. Among the
/// solutions whose reprojection error is within [`AMBIGUITY_RATIO`] of the best, the one
/// whose face normal is nearest the horizontal in the robot's frame (without a marker
/// database, the survey has no expected pose to choose by; a far marker's two solutions
/// fit its corners almost equally well, and the wrong one put the robot metres away).
fn upright<'a>(
    solutions: &'a [PoseSolution],
    base_from_cam: &waymark_maps::pose::Pose3,
) -> Option<&'a PoseSolution> {
    let best = solutions
        .iter()
        .min_by(|a, b| a.reprojection_error_px.total_cmp(&b.reprojection_error_px))?;
    let limit = best.reprojection_error_px * AMBIGUITY_RATIO;
    let tilt_of = |s: &PoseSolution| {
        let n = base_from_cam.rotation * s.camera_from_face.rotation * nalgebra::Vector3::z();
        n.z.abs()
    };
    solutions
        .iter()
        .filter(|s| s.reprojection_error_px <= limit)
        .min_by(|a, b| tilt_of(a).total_cmp(&tilt_of(b)))
        .or(Some(best))
}

#[derive(Clone, Copy, Debug)]
enum Aim {
    Pixel([f64; 2]),
    Angles(f64, f64),
}
