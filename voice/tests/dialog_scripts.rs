//! Dialog scripts: the dialog driven by text, poses and a mock clock (explicit ticks,
//! never sleeping), asserting the exact sequence of what is said and done.
//!
//! Each script prints its trace as strings: spoken prompts as the phraser words them,
//! other actions in brackets (`[plan room-104]`, `[sweep]`, `[track]`, `[finished]`).

use nalgebra::Point2;
use waymark_maps::destination::{Category, Destination};
use waymark_maps::pose::{Pose2, PoseEstimate, heading, pose2, position};
use waymark_maps::route::{PlanError, Route};
use waymark_voice::{
    Action, Device, Dialog, DialogConfig, Event, Motion, PlannedRoute, Prompt, State,
    TurretRequest, Units, Verbosity,
};

fn dest(
    id: &str,
    name: &str,
    category: Category,
    position: (f64, f64),
    approach: (f64, f64),
) -> Destination {
    Destination {
        id: id.into(),
        name: name.into(),
        aliases: Vec::new(),
        category,
        position: Point2::new(position.0, position.1),
        approach: Some(Point2::new(approach.0, approach.1)),
        pronunciation: None,
        description: None,
        nearest_marker: None,
    }
}

/// A corridor along +x at y = 0. Room 10n's door is at x = 3n: odd rooms on the left
/// (y = +1.5), even rooms on the right (y = −1.5). Two restrooms, a water fountain, a
/// fire extinguisher and an exit at the end of a side corridor.
fn building() -> Vec<Destination> {
    let mut d: Vec<Destination> = (1..=10)
        .map(|n| {
            let x = 3.0 * f64::from(n);
            let y = if n % 2 == 1 { 1.5 } else { -1.5 };
            dest(
                &format!("room-{}", 100 + n),
                &format!("Room {}", 100 + n),
                Category::Room,
                (x, y),
                (x, 0.0),
            )
        })
        .collect();
    let mut east = dest(
        "restroom-east",
        "East restroom",
        Category::Restroom,
        (33.0, 1.5),
        (33.0, 0.0),
    );
    east.aliases = vec!["toilet".into()];
    d.push(east);
    d.push(dest(
        "restroom-west",
        "West restroom",
        Category::Restroom,
        (-4.0, 1.5),
        (-4.0, 0.0),
    ));
    let mut fountain = dest(
        "fountain",
        "Water fountain",
        Category::WaterFountain,
        (16.5, -1.5),
        (16.5, 0.0),
    );
    fountain.description = Some("It is mounted low on the wall".into());
    d.push(fountain);
    d.push(dest(
        "extinguisher",
        "Fire extinguisher",
        Category::FireExtinguisher,
        (25.5, 1.2),
        (25.5, 0.0),
    ));
    d.push(dest(
        "exit",
        "Main exit",
        Category::Exit,
        (36.0, 6.0),
        (36.0, 5.0),
    ));
    d
}

fn expert() -> DialogConfig {
    DialogConfig {
        verbosity: Verbosity::Expert,
        ..DialogConfig::default()
    }
}

/// A dialog guiding to room 104 along (3, 0) → (13, 0) → (13, 8), the wearer at the start
/// facing east; `calm` switches calm guidance on. Returns the script and what the route
/// made it say.
fn guiding_to_room_104(calm: bool) -> (Script, Vec<String>) {
    let mut cfg = expert();
    cfg.guidance.calm = calm;
    let mut sc = Script::new(cfg);
    sc.ev(Event::Start);
    sc.pose(3.0, 0.0, 0.0, 0.0);
    sc.hear("take me to room one oh four");
    sc.hear("yes");
    let first = sc.route("room-104", &[(3.0, 0.0), (13.0, 0.0), (13.0, 8.0)]);
    (sc, first)
}

/// A dialog plus a trace of everything it did, in words.
struct Script {
    dialog: Dialog,
    trace: Vec<String>,
    /// Every action, unphrased.
    actions: Vec<Action>,
}

impl Script {
    fn new(config: DialogConfig) -> Self {
        Self {
            dialog: Dialog::new(building(), config),
            trace: Vec::new(),
            actions: Vec::new(),
        }
    }

    /// Handles an event; returns (and records) what it produced, in words.
    fn ev(&mut self, e: Event) -> Vec<String> {
        let actions = self.dialog.handle(e);
        let words: Vec<String> = actions.iter().map(|a| self.word(a)).collect();
        self.trace.extend(words.iter().cloned());
        self.actions.extend(actions);
        words
    }

    fn word(&self, a: &Action) -> String {
        match a {
            Action::Say(p) => self.dialog.phraser().say(p),
            Action::Plan { goals, .. } => format!("[plan {}]", goals.join(",")),
            Action::PointTurret(TurretRequest::Sweep) => "[sweep]".into(),
            Action::PointTurret(TurretRequest::Track { .. }) => "[track]".into(),
            Action::Finished => "[finished]".into(),
        }
    }

    fn hear(&mut self, text: &str) -> Vec<String> {
        self.ev(Event::Heard {
            text: text.into(),
            confidence: 0.9,
        })
    }

    /// A pose measured at `t`, handed over at `t`.
    fn pose(&mut self, x: f64, y: f64, theta: f64, t: f64) -> Vec<String> {
        self.ev(Event::Pose {
            estimate: estimate(pose2(x, y, theta), t),
            now_s: t,
        })
    }

    fn tick(&mut self, t: f64) -> Vec<String> {
        self.ev(Event::Tick(t))
    }

    fn route(&mut self, id: &str, points: &[(f64, f64)]) -> Vec<String> {
        let route = Route::through(points.iter().map(|&(x, y)| Point2::new(x, y)).collect());
        self.ev(Event::Route(Ok(PlannedRoute {
            destination_id: id.into(),
            route,
        })))
    }

    /// The `from` of the last plan action.
    fn last_plan_from(&self) -> Option<Pose2> {
        self.actions.iter().rev().find_map(|a| match a {
            Action::Plan { from, .. } => Some(*from),
            _ => None,
        })
    }
}

fn estimate(world_from_base: Pose2, stamp_s: f64) -> PoseEstimate {
    PoseEstimate {
        world_from_base,
        stamp_s,
        quality: 1.0,
        marker_id: Some(7),
    }
}

fn s(items: &[&str]) -> Vec<String> {
    items.iter().map(|s| s.to_string()).collect()
}

const NORTH: f64 = std::f64::consts::FRAC_PI_2;

/// Confirms room 104 from (3, 0) facing north and feeds the route; returns the script
/// with guidance started (already told to turn right).
fn guiding_to_104(config: DialogConfig) -> Script {
    let mut sc = Script::new(config);
    sc.ev(Event::Start);
    sc.pose(3.0, 0.0, NORTH, 0.0);
    sc.hear("take me to room one oh four");
    sc.hear("yes");
    sc.route("room-104", &[(3.0, 0.0), (12.0, 0.0)]);
    sc
}

#[test]
fn happy_path_to_arrival_with_side() {
    let mut sc = Script::new(expert());
    assert_eq!(sc.ev(Event::Start), s(&["Where would you like to go?"]));
    assert_eq!(sc.pose(3.0, 0.0, NORTH, 0.0), s(&[]));
    assert_eq!(
        sc.hear("Take me to room one oh four, please."),
        s(&["Room 104. Shall I take you there?"])
    );
    assert_eq!(
        sc.dialog.state(),
        &State::Confirming {
            destination_id: "room-104".into()
        }
    );
    assert_eq!(sc.hear("yes"), s(&["[plan room-104]"]));
    let from = sc.last_plan_from().map(|p| position(&p));
    assert_eq!(from, Some(Point2::new(3.0, 0.0)));
    assert_eq!(
        sc.route("room-104", &[(3.0, 0.0), (12.0, 0.0)]),
        s(&["Room 104 is about 9 metres away.", "Turn slowly right."])
    );
    // Still turning: not re-announced.
    assert_eq!(sc.pose(3.0, 0.0, 0.8, 0.2), s(&[]));
    assert_eq!(
        sc.pose(3.0, 0.0, 0.05, 0.4),
        s(&["Stop.", "Go straight, about 9 metres."])
    );
    let mut t = 0.4;
    let mut x = 3.0;
    while x < 11.0 {
        x += 0.5;
        t += 0.25;
        assert_eq!(sc.pose(x, 0.0, 0.0, t), s(&[]), "at x = {x}");
    }
    assert_eq!(
        sc.pose(11.5, 0.0, 0.0, t + 0.25),
        s(&[
            "You have arrived at room 104. It is on your right.",
            "[finished]"
        ])
    );
    assert_eq!(sc.dialog.state(), &State::Ready);
    // Nothing more is said after arrival.
    assert_eq!(sc.pose(11.6, 0.0, 0.0, t + 0.5), s(&[]));
}

/// A walker that obeys the prompts' motions, walked in a loop until guidance ends.
#[test]
fn simulated_walker_follows_prompts_to_the_exit() {
    let mut sc = Script::new(DialogConfig::default());
    sc.ev(Event::Start);
    let mut pose = pose2(20.0, 0.0, NORTH);
    let mut t = 0.0;
    sc.pose(20.0, 0.0, NORTH, t);
    sc.hear("take me to the main exit");
    assert_eq!(sc.hear("yes"), s(&["[plan exit]"]));
    let mut actions = sc.dialog.handle(Event::Route(Ok(PlannedRoute {
        destination_id: "exit".into(),
        route: Route::through(vec![
            Point2::new(20.0, 0.0),
            Point2::new(36.0, 0.0),
            Point2::new(36.0, 5.0),
        ]),
    })));
    // Like a person, the walker obeys a prompt a moment after hearing it (two steps,
    // 0.4 s), so it keeps turning briefly after "Stop." — which the guide anticipates.
    let mut motion = Motion::Halt;
    let mut heard: std::collections::VecDeque<(usize, Motion)> = Default::default();
    let mut finished = false;
    let mut said = Vec::new();
    for step in 0..2000 {
        for a in &actions {
            match a {
                Action::Say(p) => {
                    said.push(sc.dialog.phraser().say(p));
                    if let Some(m) = p.motion() {
                        heard.push_back((step + 2, m));
                    }
                }
                Action::Finished => finished = true,
                _ => {}
            }
        }
        if finished {
            break;
        }
        while heard.front().is_some_and(|(due, _)| *due <= step) {
            if let Some((_, m)) = heard.pop_front() {
                match m {
                    // Taken at once, going on as before.
                    Motion::Veer { angle_rad } | Motion::TurnBy { angle_rad } => {
                        let p = position(&pose);
                        pose = pose2(p.x, p.y, heading(&pose) + angle_rad);
                    }
                    m => motion = m,
                }
            }
        }
        let th = heading(&pose);
        let p = position(&pose);
        pose = match motion {
            Motion::TurnLeft => pose2(p.x, p.y, th + 0.15),
            Motion::TurnRight => pose2(p.x, p.y, th - 0.15),
            Motion::Walk => pose2(p.x + 0.3 * th.cos(), p.y + 0.3 * th.sin(), th),
            Motion::Halt | Motion::Veer { .. } | Motion::TurnBy { .. } => pose,
        };
        t += 0.2;
        actions = sc.dialog.handle(Event::Pose {
            estimate: estimate(pose, t),
            now_s: t,
        });
    }
    assert!(finished, "never arrived: {said:#?}");
    assert!((position(&pose) - Point2::new(36.0, 5.0)).norm() < 0.7);
    assert_eq!(
        said.first().map(String::as_str),
        Some("The main exit is about 20 metres away.")
    );
    assert_eq!(
        said.last().map(String::as_str),
        Some("You have arrived at the main exit. It is straight ahead.")
    );
    assert!(
        said.contains(&"Turn slowly right.".to_string()),
        "{said:#?}"
    );
    assert!(said.contains(&"Turn slowly left.".to_string()), "{said:#?}");
    // Novice: the fire extinguisher passed on the left. (Reassurance on long legs is
    // covered by `novice_reassurance_landmarks_and_description`: here the walker's small
    // heading corrections split the leg.)
    assert!(
        said.contains(&"The fire extinguisher is on your left.".to_string()),
        "{said:#?}"
    );
}

#[test]
fn novice_reassurance_landmarks_and_description() {
    let mut sc = Script::new(DialogConfig::default());
    sc.ev(Event::Start);
    sc.pose(0.0, 0.0, 0.0, 0.0);
    assert_eq!(
        sc.hear("go to room one ten"),
        s(&["Room 110. Shall I take you there? Say yes or no."])
    );
    sc.hear("yes please");
    assert_eq!(
        sc.route("room-110", &[(0.0, 0.0), (30.0, 0.0)]),
        s(&[
            "Room 110 is about 30 metres away.",
            "Go straight, about 30 metres."
        ])
    );
    let mut heard = Vec::new();
    let mut t = 0.0;
    for i in 1..=59 {
        t += 0.25;
        heard.extend(sc.pose(f64::from(i) * 0.5, 0.0, 0.0, t));
    }
    assert_eq!(
        heard,
        s(&[
            "Keep going, about 20 metres.",
            "The water fountain is on your right.",
            "Keep going, about 10 metres.",
            "The fire extinguisher is on your left.",
            "You have arrived at room 110. It is on your right.",
            "[finished]",
        ])
    );
    // Expert: the same walk says only the arrival.
    let mut sc = Script::new(expert());
    sc.pose(0.0, 0.0, 0.0, 0.0);
    sc.hear("go to room one ten");
    sc.hear("yes");
    sc.route("room-110", &[(0.0, 0.0), (30.0, 0.0)]);
    let mut heard = Vec::new();
    let mut t = 0.0;
    for i in 1..=59 {
        t += 0.25;
        heard.extend(sc.pose(f64::from(i) * 0.5, 0.0, 0.0, t));
    }
    assert_eq!(
        heard,
        s(&[
            "You have arrived at room 110. It is on your right.",
            "[finished]"
        ])
    );
}

#[test]
fn arrival_description_for_novices() {
    let mut sc = Script::new(DialogConfig::default());
    sc.pose(14.0, 0.0, 0.0, 0.0);
    // "The water fountain" is a category: the planner is asked for the nearest one.
    assert_eq!(
        sc.hear("take me to the water fountain"),
        s(&["[plan fountain]"])
    );
    assert_eq!(
        sc.route("fountain", &[(14.0, 0.0), (16.5, 0.0)]),
        s(&["The nearest water fountain is about 3 metres away. Shall I take you there?"])
    );
    assert_eq!(sc.hear("yes"), s(&["[plan fountain]"]));
    assert_eq!(
        sc.route("fountain", &[(14.0, 0.0), (16.5, 0.0)]),
        s(&[
            "The water fountain is about 3 metres away.",
            "Go straight, about 3 metres."
        ])
    );
    assert_eq!(
        sc.pose(16.2, 0.0, 0.0, 0.5),
        s(&[
            "You have arrived at the water fountain. It is on your right. It is mounted low on the wall.",
            "[finished]"
        ])
    );
}

#[test]
fn invalid_destination_offers_similar_names() {
    let mut sc = Script::new(expert());
    sc.ev(Event::Start);
    assert_eq!(
        sc.hear("take me to room one hundred and eleven"),
        s(&["I don't know room 111. Places with similar names: room 110, room 101."])
    );
    assert_eq!(sc.dialog.state(), &State::Ready);
    assert_eq!(
        sc.hear("take me to the cafeteria"),
        s(&["I don't know cafeteria."])
    );
    // Still ready: a valid request goes through.
    assert_eq!(
        sc.hear("room 103"),
        s(&["Room 103. Shall I take you there?"])
    );
}

#[test]
fn two_close_matches_and_the_answer() {
    let mut sc = Script::new(expert());
    sc.ev(Event::Start);
    assert_eq!(
        sc.hear("take me to room ten"),
        s(&["Did you mean room 110, room 101 or room 102?"])
    );
    assert_eq!(
        sc.hear("the first one"),
        s(&["Room 110. Shall I take you there?"])
    );
    // Answer by number instead.
    sc.hear("no");
    sc.hear("take me to room ten");
    assert_eq!(
        sc.hear("one oh one"),
        s(&["Room 101. Shall I take you there?"])
    );
    // Answer by name, and "the last one".
    sc.hear("no");
    sc.hear("take me to room ten");
    assert_eq!(
        sc.hear("room one ten"),
        s(&["Room 110. Shall I take you there?"])
    );
    sc.hear("no");
    sc.hear("take me to room ten");
    assert_eq!(
        sc.hear("the last one"),
        s(&["Room 102. Shall I take you there?"])
    );
    // Gibberish while choosing: say so and ask again.
    sc.hear("no");
    sc.hear("room ten");
    assert_eq!(
        sc.hear("banana"),
        s(&[
            "Sorry, I didn't catch that.",
            "Did you mean room 110, room 101 or room 102?"
        ])
    );
}

#[test]
fn nearest_restroom_plans_all_then_confirms() {
    let mut sc = Script::new(expert());
    sc.ev(Event::Start);
    sc.pose(6.0, 0.0, 0.0, 0.0);
    let out = sc.dialog.handle(Event::Heard {
        text: "Where is the nearest restroom?".into(),
        confidence: 0.8,
    });
    assert_eq!(out.len(), 1);
    match &out[0] {
        Action::Plan { from, goals } => {
            assert_eq!(goals, &s(&["restroom-east", "restroom-west"]));
            assert_eq!(position(from), Point2::new(6.0, 0.0));
        }
        other => panic!("expected a plan, got {other:?}"),
    }
    assert_eq!(
        sc.dialog.state(),
        &State::FindingNearest {
            category: Category::Restroom
        }
    );
    // The planner picks the west one by walking distance.
    assert_eq!(
        sc.route("restroom-west", &[(6.0, 0.0), (-4.0, 0.0)]),
        s(
            &[
                "The nearest restroom is the west restroom, about 10 metres. Shall I take you there?"
            ]
        )
    );
    sc.pose(6.0, 0.0, 0.0, 0.3);
    assert_eq!(sc.hear("yeah"), s(&["[plan restroom-west]"]));
    assert_eq!(
        sc.route("restroom-west", &[(6.0, 0.0), (-4.0, 0.0)]),
        s(&[
            "The west restroom is about 10 metres away.",
            "Turn around slowly, to your left."
        ])
    );
    // Synonyms and no such category.
    let mut sc = Script::new(expert());
    sc.pose(6.0, 0.0, 0.0, 0.0);
    assert_eq!(
        sc.hear("take me to the nearest toilet"),
        s(&["[plan restroom-east,restroom-west]"])
    );
    assert_eq!(
        sc.hear("nearest elevator"),
        s(&["I don't know of any elevator here."])
    );
}

#[test]
fn nearest_without_pose_asks_to_stop_then_plans() {
    let mut sc = Script::new(expert());
    sc.ev(Event::Start);
    assert_eq!(
        sc.hear("nearest water fountain"),
        s(&["Please stop, I am looking for a marker.", "[sweep]"])
    );
    assert_eq!(sc.tick(2.0), s(&[]));
    assert_eq!(
        sc.pose(1.0, 0.0, 0.0, 2.1),
        s(&["Marker found.", "[track]", "[plan fountain]"])
    );
}

#[test]
fn cancel_mid_route() {
    let mut sc = guiding_to_104(expert());
    sc.pose(3.0, 0.0, 0.0, 0.2);
    sc.pose(5.0, 0.0, 0.0, 0.8);
    // "Stop" halts at once and keeps the route: no movement prompt until "resume".
    assert_eq!(
        sc.hear("stop"),
        s(&[
            "Stopped. Please stand still. Say resume guidance to go on, or cancel to end the route."
        ])
    );
    assert!(sc.dialog.paused());
    assert!(matches!(sc.dialog.state(), State::Guiding { .. }));
    assert_eq!(sc.pose(5.5, 0.0, 0.0, 0.9), s(&[]));
    assert_eq!(sc.hear("cancel"), s(&["Guidance cancelled.", "[finished]"]));
    assert_eq!(sc.dialog.state(), &State::Ready);
    assert!(sc.dialog.guide().is_none());
    assert_eq!(sc.pose(6.0, 0.0, 0.0, 1.0), s(&[]));
    assert_eq!(sc.tick(5.0), s(&[]));
    assert_eq!(
        sc.hear("take me to room 105"),
        s(&["Room 105. Shall I take you there?"])
    );
    assert_eq!(sc.hear("cancel"), s(&["Guidance cancelled."]));
}

#[test]
fn repeat_says_the_current_instruction() {
    let mut sc = guiding_to_104(expert());
    assert_eq!(sc.hear("repeat"), s(&["Turn slowly right."]));
    assert_eq!(
        sc.pose(3.0, 0.0, 0.0, 0.2),
        s(&["Stop.", "Go straight, about 9 metres."])
    );
    sc.pose(6.0, 0.0, 0.0, 1.0);
    // The current distance, immediately, and again at once when asked again.
    assert_eq!(
        sc.hear("say that again"),
        s(&["Go straight, about 6 metres."])
    );
    assert_eq!(
        sc.hear("what did you say"),
        s(&["Go straight, about 6 metres."])
    );
    // Outside guidance: the last prompt.
    let mut sc = Script::new(expert());
    sc.ev(Event::Start);
    assert_eq!(sc.hear("repeat"), s(&["Where would you like to go?"]));
    sc.hear("room 107");
    assert_eq!(
        sc.hear("pardon?"),
        s(&["Room 107. Shall I take you there?"])
    );
}

#[test]
fn where_am_i() {
    let mut sc = Script::new(expert());
    sc.ev(Event::Start);
    assert_eq!(
        sc.hear("where am I"),
        s(&["I don't know where you are yet. I am looking for a marker."])
    );
    sc.pose(7.8, 0.0, 0.0, 1.0);
    assert_eq!(
        sc.hear("Where am I?"),
        s(&["You are near room 103. It is ahead on your left, about 2 metres."])
    );
    // Facing the other way, room 103 is behind on the right.
    sc.pose(7.8, 0.0, std::f64::consts::PI, 1.2);
    assert_eq!(
        sc.hear("where are we"),
        s(&["You are near room 103. It is behind you on your right, about 2 metres."])
    );
    // Stale pose: unknown again.
    sc.tick(3.0);
    assert_eq!(
        sc.hear("where am I"),
        s(&["I don't know where you are yet. I am looking for a marker."])
    );
}

/// The review's defect: the dialog took `now = max(now, stamp)`, so a pose stamped in
/// the future was fresh and guided on (it even moved the clock on). It must not count.
#[test]
fn a_pose_stamped_in_the_future_is_never_fresh() {
    let mut sc = guiding_to_104(expert());
    sc.pose(3.0, 0.0, 0.0, 0.2);
    assert_eq!(
        sc.tick(2.0),
        s(&["Please stop, I am looking for a marker.", "[sweep]"])
    );
    // Stale now; a pose claiming to be from 2.4 s arrives at 2.0 s.
    let said = sc.ev(Event::Pose {
        estimate: estimate(pose2(3.5, 0.0, 0.0), 2.4),
        now_s: 2.0,
    });
    assert_eq!(said, s(&[]), "guided on a future pose");
    assert!(!sc.dialog.pose_is_fresh());
    // When the clock passes the bogus stamp, the pose is not "fresh" either: it was
    // never kept.
    assert_eq!(sc.tick(2.5), s(&[]));
    assert!(!sc.dialog.pose_is_fresh());
    // A pose stamped now resumes guidance.
    assert_eq!(
        sc.pose(3.6, 0.0, 0.0, 2.6),
        s(&["Marker found.", "[track]", "Go straight, about 8 metres."])
    );
}

#[test]
fn pose_lost_mid_route_stops_then_resumes() {
    let mut sc = guiding_to_104(expert());
    sc.pose(3.0, 0.0, 0.0, 0.2);
    sc.pose(5.0, 0.0, 0.0, 0.8);
    assert_eq!(
        sc.ev(Event::PoseLost),
        s(&["Please stop, I am looking for a marker.", "[sweep]"])
    );
    // Said once; ticks and a repeat request give no movement prompt.
    assert_eq!(sc.tick(1.5), s(&[]));
    assert_eq!(sc.tick(4.0), s(&[]));
    assert_eq!(
        sc.hear("repeat"),
        s(&["Please stop, I am looking for a marker."])
    );
    assert_eq!(sc.ev(Event::PoseLost), s(&[]));
    assert_eq!(
        sc.pose(5.2, 0.0, 0.0, 4.2),
        s(&["Marker found.", "[track]", "Go straight, about 7 metres."])
    );
    // Guidance carries on to arrival.
    assert_eq!(
        sc.pose(11.6, 0.0, 0.0, 6.0),
        s(&[
            "You have arrived at room 104. It is on your right.",
            "[finished]"
        ])
    );
}

#[test]
fn a_device_fault_is_said_once_no_pose_is_guided_on_and_guidance_resumes_when_it_is_back() {
    let mut sc = guiding_to_104(expert());
    sc.pose(3.0, 0.0, 0.0, 0.2);
    sc.pose(5.0, 0.0, 0.0, 0.8);
    let camera = |working| Event::Device {
        device: Device::Camera,
        working,
    };
    assert_eq!(
        sc.ev(camera(false)),
        s(&["The camera has stopped. Please stand still."])
    );
    assert_eq!(sc.dialog.device_faults(), &[Device::Camera]);
    // Said once: the same fault again, ticks, a lost marker and a long wait say nothing
    // (no marker search, no "turn to find a marker").
    assert_eq!(sc.ev(camera(false)), s(&[]));
    assert_eq!(sc.tick(1.5), s(&[]));
    assert_eq!(sc.ev(Event::PoseLost), s(&[]));
    assert_eq!(sc.tick(60.0), s(&[]));
    // A pose that still arrives (the turret fails, the camera does not) is not guided on.
    assert_eq!(sc.pose(6.0, 0.0, NORTH, 60.1), s(&[]));
    assert!(!sc.dialog.pose_is_fresh());
    // Back: said once, a quiet search, then the current instruction from a fresh pose.
    assert_eq!(
        sc.ev(camera(true)),
        s(&["Camera working again.", "[sweep]"])
    );
    assert_eq!(sc.ev(camera(true)), s(&[]));
    assert_eq!(
        sc.pose(6.0, 0.0, 0.0, 61.0),
        s(&["Marker found.", "[track]", "Go straight, about 6 metres."])
    );
    // The turret's own words.
    let turret = |working| Event::Device {
        device: Device::Turret,
        working,
    };
    assert_eq!(
        sc.ev(turret(false)),
        s(&["The camera turret has stopped. Please stand still."])
    );
    // Not guiding: a fault and its recovery are said, and the next pose says nothing.
    let mut sc = Script::new(expert());
    sc.ev(Event::Start);
    sc.pose(3.0, 0.0, NORTH, 0.1);
    assert_eq!(
        sc.ev(turret(false)),
        s(&["The camera turret has stopped. Please stand still."])
    );
    assert_eq!(sc.ev(turret(true)), s(&["Camera turret working again."]));
    assert_eq!(sc.pose(3.0, 0.0, NORTH, 0.5), s(&[]));
}

#[test]
fn stale_pose_via_tick_stops_then_resumes() {
    let mut sc = guiding_to_104(expert());
    sc.pose(3.0, 0.0, 0.0, 0.2);
    sc.pose(5.0, 0.0, 0.0, 1.0);
    assert_eq!(sc.tick(1.3), s(&[]));
    assert_eq!(
        sc.tick(1.6),
        s(&["Please stop, I am looking for a marker.", "[sweep]"])
    );
    assert_eq!(sc.tick(2.0), s(&[]));
    // A late pose (stamped before now − 0.5 s) does not count, nor an out-of-order one.
    assert_eq!(sc.pose(5.5, 0.0, 0.0, 1.2), s(&[]));
    assert_eq!(sc.pose(5.5, 0.0, 0.0, 0.9), s(&[]));
    // Turned while lost: the current instruction is a turn.
    assert_eq!(
        sc.pose(5.5, 0.0, 1.2, 2.1),
        s(&["Marker found.", "[track]", "Turn slowly right."])
    );
}

#[test]
fn route_arriving_without_fresh_pose_asks_to_stop() {
    let mut sc = Script::new(expert());
    sc.pose(3.0, 0.0, 0.0, 0.0);
    sc.hear("take me to room 104");
    sc.hear("yes");
    sc.tick(2.0);
    assert_eq!(
        sc.route("room-104", &[(3.0, 0.0), (12.0, 0.0)]),
        s(&[
            "Room 104 is about 9 metres away.",
            "Please stop, I am looking for a marker.",
            "[sweep]"
        ])
    );
    assert_eq!(
        sc.pose(3.0, 0.0, 0.0, 2.2),
        s(&["Marker found.", "[track]", "Go straight, about 9 metres."])
    );
}

#[test]
fn confirm_without_pose_waits_for_marker() {
    let mut sc = Script::new(expert());
    sc.ev(Event::Start);
    sc.hear("take me to room 104");
    assert_eq!(
        sc.hear("yes"),
        s(&["Please stop, I am looking for a marker.", "[sweep]"])
    );
    assert_eq!(
        sc.dialog.state(),
        &State::Planning {
            destination_id: "room-104".into()
        }
    );
    assert_eq!(
        sc.pose(3.0, 0.0, 0.0, 1.0),
        s(&["Marker found.", "[track]", "[plan room-104]"])
    );
}

#[test]
fn off_route_replans_without_a_second_summary() {
    let mut sc = guiding_to_104(expert());
    sc.pose(3.0, 0.0, 0.0, 0.2);
    sc.pose(5.0, 0.0, 0.0, 1.0);
    // Drifts 1.5 m to the side, heading still roughly at the goal.
    let mut heard = Vec::new();
    for (i, t) in [1.2, 2.0, 3.0, 4.0].iter().enumerate() {
        heard.extend(sc.pose(5.5 + 0.2 * i as f64, 1.5, -0.2, *t));
    }
    // Within 3 s off the route: no re-plan yet, only the turn back towards the route
    // line (guidance aims at a point 1.5 m ahead on the route).
    assert_eq!(
        heard,
        s(&["Turn slowly right."]),
        "within 3 s off the route: no re-plan yet"
    );
    assert_eq!(
        sc.pose(6.3, 1.5, -0.2, 4.3),
        s(&[
            "You are off the route. Finding a new way.",
            "[plan room-104]"
        ])
    );
    let from = sc.last_plan_from().map(|p| position(&p));
    assert_eq!(from, Some(Point2::new(6.3, 1.5)));
    // While waiting for the new route nothing else is said.
    assert_eq!(sc.pose(6.3, 1.5, -0.2, 4.5), s(&[]));
    assert_eq!(
        sc.route("room-104", &[(6.3, 1.5), (7.0, 0.0), (12.0, 0.0)]),
        s(&["Turn slowly right."])
    );
    assert_eq!(
        sc.dialog.state(),
        &State::Guiding {
            destination_id: "room-104".into()
        }
    );
}

#[test]
fn plan_error_is_spoken_and_back_to_where_to() {
    let mut sc = Script::new(expert());
    sc.pose(3.0, 0.0, 0.0, 0.0);
    sc.hear("take me to room 104");
    sc.hear("yes");
    assert_eq!(
        sc.ev(Event::Route(Err(PlanError::Unreachable))),
        s(&[
            "I cannot find a way to room 104 from here.",
            "Where would you like to go?"
        ])
    );
    assert_eq!(sc.dialog.state(), &State::Ready);
}

#[test]
fn low_confidence_is_rejected() {
    let mut sc = Script::new(expert());
    sc.ev(Event::Start);
    let out = sc.ev(Event::Heard {
        text: "take me to room 104".into(),
        confidence: 0.2,
    });
    assert_eq!(out, s(&["Sorry, I didn't catch that."]));
    assert_eq!(sc.dialog.state(), &State::Ready);
    // During guidance, re-asks at most once per few seconds.
    let mut sc = guiding_to_104(expert());
    sc.pose(3.0, 0.0, 0.0, 0.2);
    sc.pose(4.0, 0.0, 0.0, 1.0);
    let low = |sc: &mut Script| {
        sc.ev(Event::Heard {
            text: "mumble".into(),
            confidence: 0.2,
        })
    };
    assert_eq!(low(&mut sc), s(&["Sorry, I didn't catch that."]));
    sc.pose(4.5, 0.0, 0.0, 3.0);
    assert_eq!(low(&mut sc), s(&[]));
    sc.pose(5.0, 0.0, 0.0, 6.5);
    assert_eq!(low(&mut sc), s(&["Sorry, I didn't catch that."]));
}

/// A plausible request heard without certainty is asked about, not refused; "yes" plans
/// it, "no" asks again where to. Acting words never get this lenience.
#[test]
fn a_doubtful_request_is_asked_about() {
    let mut sc = Script::new(expert());
    sc.ev(Event::Start);
    sc.pose(3.0, 0.0, NORTH, 0.0);
    let doubtful = |sc: &mut Script, text: &str| {
        sc.ev(Event::Heard {
            text: text.into(),
            confidence: 0.3,
        })
    };
    assert_eq!(
        doubtful(&mut sc, "take me to room one oh three"),
        s(&["Did you say room 103?"])
    );
    assert_eq!(sc.hear("yes"), s(&["[plan room-103]"]));
    let mut sc = Script::new(expert());
    sc.ev(Event::Start);
    doubtful(&mut sc, "room one oh three");
    assert_eq!(sc.hear("no"), s(&["Where would you like to go?"]));
    // A doubtful "yes" or "cancel" is not asked about: it is refused.
    let mut sc = Script::new(expert());
    sc.ev(Event::Start);
    sc.hear("room one oh three");
    assert_eq!(
        doubtful(&mut sc, "yes"),
        s(&["Sorry, I didn't catch that."])
    );
    assert!(matches!(sc.dialog.state(), State::Confirming { .. }));
}

/// Misses in a row never loop on the same refusal: the second offers what can be said
/// in this building, the third and later point to help; an understood request resets it.
#[test]
fn misses_in_a_row_lead_to_a_way_out() {
    let mut sc = Script::new(expert());
    sc.ev(Event::Start);
    assert_eq!(
        sc.hear("what a lovely day"),
        s(&["Sorry, I didn't catch that."])
    );
    assert_eq!(
        sc.hear("open the window"),
        s(&[
            "Sorry, I still didn't catch that. You can say a room, like room 101, or ask for the nearest restroom, water fountain or exit."
        ])
    );
    let help = s(&["Sorry, I didn't catch that. Say help for what you can say."]);
    assert_eq!(sc.hear("call my daughter"), help);
    assert_eq!(sc.hear("mumble"), help);
    assert_eq!(
        sc.hear("help"),
        s(&[
            "You can say: take me to, and a place; nearest restroom; where am I; what is around me; speak faster or slower; louder or quieter; more or less detail; or repeat."
        ])
    );
    assert_eq!(sc.hear("mumble"), s(&["Sorry, I didn't catch that."]));
}

#[test]
fn voice_controls_change_how_waymark_speaks() {
    let mut sc = Script::new(DialogConfig::default());
    sc.ev(Event::Start);
    assert_eq!(sc.hear("speak faster"), s(&["Speaking faster."]));
    assert!((sc.dialog.voice().rate - 1.15).abs() < 1e-6);
    sc.hear("speak faster");
    sc.hear("faster");
    assert_eq!(
        sc.hear("speak faster"),
        s(&["That is as fast as I can speak."])
    );
    assert_eq!(sc.hear("speak slower"), s(&["Speaking slower."]));
    assert_eq!(sc.hear("louder"), s(&["Louder."]));
    assert_eq!(sc.hear("louder"), s(&["Louder."]));
    assert_eq!(sc.hear("louder"), s(&["That is as loud as I can speak."]));
    assert!((sc.dialog.voice().volume - 1.5625).abs() < 1e-5);
    assert_eq!(sc.hear("quieter"), s(&["Quieter."]));
    assert_eq!(
        sc.hear("less detail"),
        s(&["Less detail: turns and arrival only."])
    );
    assert_eq!(sc.dialog.config().verbosity, Verbosity::Expert);
    // Expert phrasing from now on: no "Say yes or no." hint.
    assert_eq!(
        sc.hear("take me to room 104"),
        s(&["Room 104. Shall I take you there?"])
    );
    sc.hear("no");
    assert_eq!(
        sc.hear("more detail"),
        s(&["More detail: I will tell you about places you pass."])
    );
    assert_eq!(sc.dialog.config().verbosity, Verbosity::Novice);
}

#[test]
fn what_is_around_me_names_the_places_within_5_metres_by_clock() {
    let mut sc = Script::new(expert());
    sc.ev(Event::Start);
    assert_eq!(
        sc.hear("what is around me"),
        s(&["I don't know where you are yet. I am looking for a marker."])
    );
    // At x = 7.8 facing east: room 103 (9, 1.5) ahead left, room 102 (6, −1.5) behind
    // right, room 104 (12, −1.5) ahead right; room 101 (3, 1.5) is 5.03 m away, out.
    sc.pose(7.8, 0.0, 0.0, 1.0);
    assert_eq!(
        sc.hear("what is around me"),
        s(&[
            "Around you: room 103 at 10 o'clock, 2 metres; room 102 at 5 o'clock, 2 metres; room 104 at 1 o'clock, 4 metres."
        ])
    );
    sc.pose(40.0, 20.0, 0.0, 1.2);
    assert_eq!(
        sc.hear("what is near me"),
        s(&["There is no place within 5 metres of you."])
    );
}

#[test]
fn pause_stops_movement_prompts_until_resume() {
    let mut sc = guiding_to_104(expert());
    sc.pose(3.0, 0.0, 0.0, 0.2);
    assert_eq!(
        sc.hear("pause guidance"),
        s(&["Guidance paused. Please stand still. Say resume when you are ready."])
    );
    assert!(sc.dialog.paused());
    // Turned away while paused: nothing is said about it.
    assert_eq!(sc.pose(3.0, 0.0, NORTH, 1.0), s(&[]));
    assert_eq!(sc.pose(3.0, 0.0, NORTH, 2.0), s(&[]));
    assert_eq!(
        sc.hear("resume guidance"),
        s(&["Resuming guidance.", "Turn slowly right."])
    );
    assert!(!sc.dialog.paused());
    // Not guiding: pause says so.
    let mut sc = Script::new(expert());
    sc.ev(Event::Start);
    assert_eq!(
        sc.hear("pause guidance"),
        s(&["You are not being guided. Where would you like to go?"])
    );
}

#[test]
fn distances_in_feet_and_steps() {
    let feet = DialogConfig {
        units: Units::Feet,
        ..expert()
    };
    let mut sc = guiding_to_104(feet);
    // 9 m = 29.53 ft → 30 feet.
    assert_eq!(
        sc.trace[sc.trace.len() - 2],
        "Room 104 is about 30 feet away."
    );
    assert_eq!(
        sc.pose(3.0, 0.0, 0.0, 0.2),
        s(&["Stop.", "Go straight, about 30 feet."])
    );
    let steps = DialogConfig {
        units: Units::Steps {
            step_length_m: 0.75,
        },
        ..expert()
    };
    let mut sc = guiding_to_104(steps);
    assert_eq!(
        sc.trace[sc.trace.len() - 2],
        "Room 104 is about 10 steps away."
    );
    sc.pose(3.0, 0.0, 0.0, 0.2);
    sc.pose(11.0, 0.0, 0.0, 0.4);
    assert_eq!(sc.hear("repeat"), s(&["Go straight, about 1 step."]));
    assert_eq!(sc.hear("how far"), s(&["Room 104 is about 1 step away."]));
}

#[test]
fn spoken_numbers_reach_the_right_room_104_not_105() {
    for said in [
        "take me to room one oh four",
        "go to room one hundred and four",
        "navigate to room one hundred four",
        "I want to go to room one zero four",
        "take me to room a hundred and four",
        "take me to room 104",
    ] {
        let mut sc = Script::new(expert());
        assert_eq!(
            sc.hear(said),
            s(&["Room 104. Shall I take you there?"]),
            "{said}"
        );
    }
    let mut sc = Script::new(expert());
    assert_eq!(
        sc.hear("room one oh five"),
        s(&["Room 105. Shall I take you there?"])
    );
    assert_eq!(
        sc.hear("take me to room ten"),
        s(&["Did you mean room 110, room 101 or room 102?"])
    );
}

#[test]
fn busy_help_and_how_far_during_guidance() {
    let mut sc = guiding_to_104(expert());
    sc.pose(3.0, 0.0, 0.0, 0.2);
    sc.pose(6.0, 0.0, 0.0, 1.0);
    assert_eq!(
        sc.hear("take me to room 108"),
        s(&["You are being guided to room 104. Say cancel first."])
    );
    assert_eq!(sc.hear("how far"), s(&["Room 104 is about 6 metres away."]));
    assert_eq!(
        sc.hear("help"),
        s(&[
            "You can say: stop, repeat, how far, where am I, what is around me, pause guidance, speak faster or slower, louder or quieter, or cancel."
        ])
    );
    assert_eq!(sc.hear("yes"), s(&[]));
}

#[test]
fn config_reads_from_toml() {
    let config: DialogConfig = toml::from_str(
        r#"
        stale_after_s = 0.4
        verbosity = "expert"
        [units.steps]
        step_length_m = 0.7
        "#,
    )
    .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(config.stale_after_s, 0.4);
    assert_eq!(config.verbosity, Verbosity::Expert);
    assert_eq!(config.units, Units::Steps { step_length_m: 0.7 });
    // The guidance tolerances (radians inside) come from the app's `[guidance]` section
    // in degrees; here they are refused, not silently overwritten later.
    let err = toml::from_str::<DialogConfig>("[guidance]\noff_route_m = 1.5\n").unwrap_err();
    assert!(
        err.to_string().contains("unknown field `guidance`"),
        "{err}"
    );
    let err = toml::from_str::<DialogConfig>("stale_after = 0.2").unwrap_err();
    assert!(
        err.to_string()
            .contains("unknown field `stale_after`, expected one of `stale_after_s`"),
        "{err}"
    );
    assert_eq!(config.off_route_s, 3.0);
    assert_eq!(config.repeat_min_s, 4.0);
    assert_eq!(config.min_confidence, 0.5);
    let empty: DialogConfig = toml::from_str("").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(empty, DialogConfig::default());
    let metres: DialogConfig =
        toml::from_str("units = \"meters\"").unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(metres.units, Units::Metres);
}

#[test]
fn prompts_carry_priority_and_motion() {
    use waymark_voice::Priority;
    let mut sc = guiding_to_104(expert());
    let turns: Vec<&Prompt> = sc
        .actions
        .iter()
        .filter_map(|a| match a {
            Action::Say(p) => Some(p),
            _ => None,
        })
        .filter(|p| p.motion() == Some(Motion::TurnRight))
        .collect();
    assert_eq!(turns.len(), 1);
    assert_eq!(turns[0].priority(), Priority::Guidance);
    sc.ev(Event::PoseLost);
    let last = sc.actions.iter().rev().find_map(|a| match a {
        Action::Say(p) => Some(p.clone()),
        _ => None,
    });
    assert_eq!(last, Some(Prompt::LookingForMarker));
    assert_eq!(Prompt::LookingForMarker.priority(), Priority::Safety);
    assert_eq!(Prompt::LookingForMarker.motion(), Some(Motion::Halt));
}

mod safety {
    //! Random event sequences: a movement prompt is never said from a stale pose.
    use super::*;
    use proptest::prelude::*;

    #[derive(Clone, Debug)]
    enum Step {
        Pose {
            dx: f64,
            dy: f64,
            dth: f64,
            /// -1: a second late, 0: stamped now, 1: stamped in the future.
            when: i8,
        },
        Lost,
        Tick(f64),
        Hear(usize),
        Route,
    }

    const SAID: &[&str] = &[
        "take me to room 104",
        "yes",
        "no",
        "repeat",
        "where am I",
        "cancel",
        "what is next",
        "nearest restroom",
        "how far",
        "mumble",
    ];

    fn step() -> impl Strategy<Value = Step> {
        prop_oneof![
            4 => (-0.6f64..0.6, -0.6f64..0.6, -0.8f64..0.8, prop_oneof![1 => Just(-1i8), 6 => Just(0i8), 1 => Just(1i8)])
                .prop_map(|(dx, dy, dth, when)| Step::Pose { dx, dy, dth, when }),
            1 => Just(Step::Lost),
            2 => (0.0f64..1.5).prop_map(Step::Tick),
            2 => (0..SAID.len()).prop_map(Step::Hear),
            1 => Just(Step::Route),
        ]
    }

    proptest! {
        #[test]
        fn no_movement_prompt_from_a_stale_pose(steps in proptest::collection::vec(step(), 1..80)) {
            let config = DialogConfig::default();
            let stale = config.stale_after_s;
            let mut d = Dialog::new(building(), config);
            d.handle(Event::Start);
            let (mut x, mut y, mut th) = (3.0, 0.0, 0.0);
            let mut now: f64 = 0.0;
            let mut newest: Option<f64> = None;
            let mut lost = false;
            let mut pending_goals: Option<Vec<String>> = None;
            for st in steps {
                let event = match st {
                    Step::Pose { dx, dy, dth, when } => {
                        x += dx; y += dy; th += dth;
                        let stamp = now + f64::from(when) * if when < 0 { 1.0 } else { 0.3 };
                        Event::Pose { estimate: estimate(pose2(x, y, th), stamp), now_s: now }
                    }
                    Step::Lost => Event::PoseLost,
                    Step::Tick(dt) => Event::Tick(now + dt),
                    Step::Hear(i) => Event::Heard { text: SAID[i].into(), confidence: 0.9 },
                    Step::Route => match pending_goals.take() {
                        Some(goals) => Event::Route(Ok(PlannedRoute {
                            destination_id: goals[0].clone(),
                            route: Route::through(vec![Point2::new(x, y), Point2::new(12.0, 0.0)]),
                        })),
                        None => Event::Tick(now),
                    },
                };
                // The test's own model of freshness.
                match &event {
                    // A pose stamped after now is never fresh (and ignored).
                    Event::Pose { estimate: p, .. } if newest.is_none_or(|n| p.stamp_s >= n) && p.stamp_s <= now => {
                        newest = Some(p.stamp_s);
                        lost = false;
                    }
                    Event::PoseLost => lost = true,
                    Event::Tick(t) => now = now.max(*t),
                    _ => {}
                }
                let fresh = !lost && newest.is_some_and(|n| now - n <= stale);
                for a in d.handle(event) {
                    match a {
                        Action::Say(p) => prop_assert!(
                            fresh || !p.is_movement(),
                            "movement prompt {p:?} from a stale pose"
                        ),
                        Action::Plan { goals, .. } => pending_goals = Some(goals),
                        _ => {}
                    }
                }
            }
        }
    }
}

/// Calm guidance (`[guidance] calm = true`): a drift while walking is corrected walking
/// ("Bear right."), with no "Stop." and no turn in place; the corner is announced ahead
/// and said once, as a turn taken walking.
#[test]
fn calm_guidance_bears_walking_and_announces_the_corner() {
    let (mut sc, first) = guiding_to_room_104(true);
    assert!(
        first.contains(&"Go straight, about 10 metres.".to_string()),
        "{first:#?}"
    );
    // Walk east at 1 m/s, drifting 20° left from the second metre; obey every bear.
    let (mut x, mut y, mut h, mut t) = (3.0, 0.0, 0.0f64, 0.0);
    let mut said: Vec<String> = Vec::new();
    while x < 13.4 && t < 30.0 {
        t += 0.2;
        x += 0.2 * h.cos();
        y += 0.2 * h.sin();
        if (x - 4.0).abs() < 0.1 {
            h = 0.35;
        }
        for w in sc.pose(x, y, h, t) {
            if w.starts_with("Bear right") {
                h -= if w.contains("a little") { 0.175 } else { 0.349 };
            } else if w.starts_with("Bear left") {
                h += if w.contains("a little") { 0.175 } else { 0.349 };
            }
            said.push(w);
        }
    }
    assert!(
        said.iter().any(|w| w.starts_with("Bear right")),
        "{said:#?}"
    );
    assert!(
        said.iter()
            .all(|w| w != "Stop." && !w.starts_with("Turn slowly")),
        "{said:#?}"
    );
    assert!(y.abs() < 1.0, "drifted {y:.2} m off the route: {said:#?}");
    assert!(
        said.iter()
            .any(|w| w.starts_with("In ") && w.ends_with("turn left.")),
        "{said:#?}"
    );
    let turns: Vec<&String> = said
        .iter()
        .filter(|w| w.starts_with("Turn left, about"))
        .collect();
    assert_eq!(turns.len(), 1, "{said:#?}");
}

/// Calm guidance: a wearer told to walk who stays put is told afresh once; still at the
/// same place after that, something is in the way — they are told so, asked to stand
/// still, and the route is planned again from where they stand (no "Go straight" into
/// the obstacle over and over).
#[test]
fn calm_guidance_plans_around_what_blocks_a_wearer_who_does_not_move() {
    let (mut sc, first) = guiding_to_room_104(true);
    assert!(
        first.contains(&"Go straight, about 10 metres.".to_string()),
        "{first:#?}"
    );
    // Walks one metre, then stands still facing along the route (a pillar ahead).
    let mut said: Vec<String> = Vec::new();
    let mut t = 0.0;
    while t < 1.0 {
        t += 0.2;
        said.extend(sc.pose(3.0 + t, 0.0, 0.0, t));
    }
    let before_plans = sc
        .actions
        .iter()
        .filter(|a| matches!(a, Action::Plan { .. }))
        .count();
    while t < 16.0 {
        t += 0.2;
        said.extend(sc.pose(4.0, 0.0, 0.0, t));
    }
    let blocked = "Something is in the way. Please stand still, I am finding a way around it.";
    let told_again = said
        .iter()
        .position(|w| w.starts_with("Go straight"))
        .expect("told afresh once first");
    let at = said
        .iter()
        .position(|w| w == blocked)
        .unwrap_or_else(|| panic!("{said:#?}"));
    assert!(told_again < at, "{said:#?}");
    assert_eq!(
        said.iter().filter(|w| *w == blocked).count(),
        1,
        "{said:#?}"
    );
    let plans = sc
        .actions
        .iter()
        .filter(|a| matches!(a, Action::Plan { .. }))
        .count();
    assert_eq!(plans, before_plans + 1, "a new route is planned");
    // Until the new route comes, no movement prompt.
    let after: Vec<&String> = said[at + 1..].iter().collect();
    assert!(
        after.iter().all(|w| !w.starts_with("Go straight")),
        "{after:#?}"
    );
}

/// A long search while guiding: after `search_turn_after_s` without a marker the wearer
/// is asked to turn on the spot (allowed without a pose: it moves them nowhere; no
/// movement prompt is said); when a marker is found they are stopped first; a search
/// that turning does not end gives a way out instead of silence.
#[test]
fn a_long_search_asks_to_turn_on_the_spot_then_gives_a_way_out() {
    let turn = "I still cannot see a marker. Please turn slowly to your left, on the spot, until I say stop.";
    let lost = "I cannot find where you are. Please stand still and ask someone nearby for help, or say cancel to end the route.";
    // Found while turning: "Stop." before anything else.
    let (mut sc, _) = guiding_to_room_104(false);
    let mut said = sc.ev(Event::PoseLost);
    assert!(said.contains(&"Please stop, I am looking for a marker.".to_string()));
    let mut t = 0.0;
    while t < 9.0 {
        t += 0.5;
        said.extend(sc.tick(t));
    }
    assert_eq!(said.iter().filter(|w| *w == turn).count(), 1, "{said:#?}");
    assert!(
        !said.iter().any(|w| w.starts_with("Go straight")),
        "{said:#?}"
    );
    let found = sc.pose(3.0, 0.0, 0.0, t);
    assert_eq!(
        found.first().map(String::as_str),
        Some("Stop."),
        "{found:#?}"
    );
    assert!(found.contains(&"Marker found.".to_string()), "{found:#?}");
    // Never found: the way out, once.
    let (mut sc, _) = guiding_to_room_104(false);
    let mut said = sc.ev(Event::PoseLost);
    let mut t = 0.0;
    while t < 40.0 {
        t += 0.5;
        said.extend(sc.tick(t));
    }
    let at_turn = said.iter().position(|w| w == turn).expect("asked to turn");
    let at_lost = said
        .iter()
        .position(|w| w == lost)
        .unwrap_or_else(|| panic!("{said:#?}"));
    assert!(at_turn < at_lost);
    assert_eq!(said.iter().filter(|w| *w == lost).count(), 1, "{said:#?}");
}

/// Calm guidance: blocked again after two new routes, guidance pauses and says what the
/// wearer can do, instead of planning the same way over and over.
#[test]
fn calm_guidance_stops_retrying_a_blocked_way_and_says_what_to_do() {
    let (mut sc, _) = guiding_to_room_104(true);
    let blocked = "Something is in the way. Please stand still, I am finding a way around it.";
    let gave_up = "I cannot find a way around it. Please stand still and ask someone nearby for help. Say resume guidance to try again, or cancel to end the route.";
    let mut said: Vec<String> = Vec::new();
    let mut t = 0.0;
    while t < 1.0 {
        t += 0.2;
        said.extend(sc.pose(3.0 + t, 0.0, 0.0, t));
    }
    // Stands still; every new route leads the same way.
    while t < 60.0 {
        t += 0.2;
        let words = sc.pose(4.0, 0.0, 0.0, t);
        if words.iter().any(|w| w == blocked) {
            sc.route("room-104", &[(4.0, 0.0), (13.0, 0.0), (13.0, 8.0)]);
        }
        said.extend(words);
    }
    assert_eq!(
        said.iter().filter(|w| *w == blocked).count(),
        2,
        "{said:#?}"
    );
    let at = said
        .iter()
        .position(|w| w == gave_up)
        .unwrap_or_else(|| panic!("{said:#?}"));
    assert!(
        said[at + 1..].iter().all(|w| !w.starts_with("Go straight")),
        "paused: {said:#?}"
    );
    // "Resume guidance" tries again.
    let resumed = sc.hear("resume guidance");
    assert!(!resumed.is_empty(), "{resumed:#?}");
}
