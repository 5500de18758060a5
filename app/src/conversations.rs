//! `waymark listen --manifest M --conversations`: conversation success over an evaluation
//! set — whether a wearer gets where they asked to go, not whether one recording is
//! heard.
//!
//! Each voice of the manifest (family and voice) is one wearer, heard by one recognizer
//! (which adapts to them from utterance to utterance, as on the rig). For every
//! destination request that voice has a recording of, a fresh [`Dialog`] greets, and:
//!
//! 1. **Request.** The wearer says the request — first at normal speed, then, if the
//!    dialog does not ask about that place, again slower, then faster (a person repeats
//!    a sentence; these are the set's three speeds of it). The turn succeeds when the
//!    dialog asks "…. Shall I take you there?" (or "Did you say …?") about the place
//!    asked for. Asking about another place ends the conversation as *wrong place
//!    offered*.
//! 2. **Confirmation.** The wearer answers with their own "yes" recordings, up to three
//!    ("yeah" and "correct", at normal speed, then slower). The turn succeeds when the
//!    dialog starts planning to the place asked for.
//! 3. **Arrival.** The simulated walk to that place (the `demo` walk, scripted, no
//!    blackout) must arrive; it is run once per destination.
//!
//! Every utterance goes through the endpointer, the recognizer and [`Dialog::handle`], so
//! the dialog's own rules (the confidence thresholds, "Did you say …?", the escalating
//! help after misses) decide, exactly as in `guide`.

use std::collections::BTreeMap;

use anyhow::Context as _;
use waymark_pipeline::listen;
use waymark_voice::dialog::{Dialog, Event, State};
use waymark_voice::intent::Intent;

use crate::config::Config;
use crate::demo::{self, DemoArgs};
use crate::listen_cmd::{Item, ListenArgs, Player};
use crate::site::SiteArgs;

/// The order a wearer repeats a sentence in.
const SPEEDS: [&str; 3] = ["normal", "slow", "fast"];
/// Attempts per turn.
const ATTEMPTS: usize = 3;

/// How a conversation ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord)]
pub enum Ending {
    /// Confirmed and arrived.
    Arrived,
    /// The dialog never asked about the place within three attempts.
    RequestFailed,
    /// The dialog asked about another place.
    WrongPlaceOffered,
    /// Three "yes" were not taken (or one was heard as "no" or "cancel").
    ConfirmFailed,
    /// Guidance started towards another place.
    WrongPlace,
    /// Confirmed, but the simulated walk did not arrive.
    NotArrived,
}

/// One conversation.
#[derive(Clone, Debug, PartialEq)]
pub struct Conversation {
    /// The wearer (`family voice`).
    pub voice: String,
    /// What they asked for.
    pub request: String,
    /// How it ended.
    pub ending: Ending,
    /// Attempts used in the request and confirmation turns.
    pub attempts: (usize, usize),
}

/// One voice's recordings: its requests (text → the recordings of it) and its "yes".
#[derive(Default)]
struct Wearer<'a> {
    requests: BTreeMap<&'a str, Vec<&'a Item>>,
    yeses: Vec<&'a Item>,
}

/// The place a sentence asks for, when it asks to go somewhere.
fn target(dialog: &Dialog, text: &str) -> Option<String> {
    let i = dialog.interpret(text, 1.0);
    match i.intent {
        Intent::GoTo { .. } => i.destination,
        _ => None,
    }
}

fn speed_rank(speed: &str) -> usize {
    SPEEDS
        .iter()
        .position(|s| *s == speed)
        .unwrap_or(SPEEDS.len())
}

/// Runs every conversation the items allow (in-grammar requests and "yes" recordings per
/// voice).
pub fn run_all(
    cfg: &Config,
    args: &ListenArgs,
    items: &[Item],
) -> anyhow::Result<Vec<Conversation>> {
    let site_args = args.site();
    let site = site_args.load(cfg)?;
    let destinations = site.bundle.destinations.clone();
    let reader = Dialog::new(destinations.clone(), cfg.dialog.clone());
    let player = Player::new(args)?;
    let mut voices: BTreeMap<&str, Wearer> = BTreeMap::new();
    for item in items {
        let Some(truth) = item.truth.as_ref().filter(|t| t.in_grammar) else {
            continue;
        };
        let v = voices.entry(item.voice.as_str()).or_default();
        if target(&reader, &truth.text).is_some() {
            v.requests
                .entry(truth.text.as_str())
                .or_default()
                .push(item);
        } else if reader.interpret(&truth.text, 1.0).intent == Intent::Yes {
            v.yeses.push(item);
        }
    }
    let mut arrivals: BTreeMap<String, bool> = BTreeMap::new();
    let mut out = Vec::new();
    for (
        voice,
        Wearer {
            requests,
            mut yeses,
        },
    ) in voices
    {
        if requests.is_empty() || yeses.is_empty() {
            continue;
        }
        yeses.sort_by_key(|i| {
            (
                speed_rank(&i.speed),
                i.truth.as_ref().map(|t| t.text.clone()),
            )
        });
        let mut recognizer = crate::guide::open_recognizer(cfg, &destinations)?;
        for (text, mut attempts) in requests {
            attempts.sort_by_key(|i| speed_rank(&i.speed));
            let Some(goal) = target(&reader, text) else {
                continue;
            };
            let mut dialog = Dialog::new(destinations.clone(), cfg.dialog.clone());
            dialog.handle(Event::Start);
            let mut hear = |dialog: &mut Dialog, item: &Item| -> anyhow::Result<()> {
                let pcm = player.pcm(&item.path)?;
                let heard = listen::listen(&pcm, &cfg.voice.vad, recognizer.as_mut(), dialog)
                    .with_context(|| format!("the recognizer failed on {}", item.path.display()))?;
                for u in heard {
                    dialog.handle(Event::Heard {
                        text: u.heard,
                        confidence: u.confidence,
                    });
                }
                Ok(())
            };
            let asked_about = |d: &Dialog| match d.state() {
                State::Confirming { destination_id }
                | State::ConfirmingNearest { destination_id, .. } => Some(destination_id.clone()),
                _ => None,
            };
            let mut ending = None;
            let mut used = (0, 0);
            for item in attempts.iter().take(ATTEMPTS) {
                used.0 += 1;
                hear(&mut dialog, item)?;
                if let Some(id) = asked_about(&dialog) {
                    if id != goal {
                        ending = Some(Ending::WrongPlaceOffered);
                    }
                    break;
                }
            }
            if ending.is_none() && asked_about(&dialog).is_none() {
                ending = Some(Ending::RequestFailed);
            }
            if ending.is_none() {
                for item in yeses.iter().take(ATTEMPTS) {
                    used.1 += 1;
                    hear(&mut dialog, item)?;
                    match dialog.state() {
                        State::Planning { destination_id } | State::Guiding { destination_id } => {
                            if *destination_id != goal {
                                ending = Some(Ending::WrongPlace);
                            }
                            break;
                        }
                        State::Confirming { .. } | State::ConfirmingNearest { .. } => {}
                        _ => {
                            ending = Some(Ending::ConfirmFailed);
                            break;
                        }
                    }
                }
                let planning = matches!(
                    dialog.state(),
                    State::Planning { .. } | State::Guiding { .. }
                );
                if ending.is_none() && !planning {
                    ending = Some(Ending::ConfirmFailed);
                }
            }
            let ending = match ending {
                Some(e) => e,
                None => {
                    let arrived = match arrivals.get(&goal) {
                        Some(a) => *a,
                        None => {
                            let a = arrives(cfg, &site_args, &reader, &goal)?;
                            arrivals.insert(goal.clone(), a);
                            a
                        }
                    };
                    if arrived {
                        Ending::Arrived
                    } else {
                        Ending::NotArrived
                    }
                }
            };
            out.push(Conversation {
                voice: voice.to_owned(),
                request: text.to_owned(),
                ending,
                attempts: used,
            });
        }
    }
    anyhow::ensure!(
        !out.is_empty(),
        "the manifest has no voice with both a request for a destination and a \"yes\""
    );
    Ok(out)
}

/// Whether the scripted simulated walk to `goal` arrives there.
fn arrives(cfg: &Config, site: &SiteArgs, reader: &Dialog, goal: &str) -> anyhow::Result<bool> {
    let name = reader
        .destinations()
        .iter()
        .find(|d| d.id == goal)
        .map(|d| d.name.clone())
        .with_context(|| format!("no destination {goal}"))?;
    let walk = demo::simulate(
        cfg,
        &DemoArgs {
            say: vec![format!("take me to {name}"), "yes".to_owned()],
            blackout: "none".to_owned(),
            site: site.clone(),
            ..DemoArgs::default()
        },
    )?;
    Ok(walk.journey.arrived && walk.journey.destination_id.as_deref() == Some(goal))
}

/// The table: per family and in all, conversations and how they ended.
pub fn markdown(runs: &[Conversation]) -> String {
    let mut rows: BTreeMap<String, BTreeMap<Ending, usize>> = BTreeMap::new();
    for r in runs {
        let family = r.voice.split(' ').next().unwrap_or("").to_owned();
        for g in [family, "all".to_owned()] {
            *rows.entry(g).or_default().entry(r.ending).or_default() += 1;
        }
    }
    let mut s = String::from(
        "| group | conversations | arrived | request not taken | wrong place offered | yes not taken | wrong place | walk did not arrive |\n|---|---:|---:|---:|---:|---:|---:|---:|\n",
    );
    let mut groups: Vec<&String> = rows.keys().filter(|g| *g != "all").collect();
    let all = "all".to_owned();
    groups.push(&all);
    for g in groups {
        let Some(r) = rows.get(g) else { continue };
        let n: usize = r.values().sum();
        let get = |e| r.get(&e).copied().unwrap_or(0);
        let a = get(Ending::Arrived);
        s.push_str(&format!(
            "| {g} | {n} | {a} ({:.0} %) | {} | {} | {} | {} | {} |\n",
            100.0 * a as f64 / n.max(1) as f64,
            get(Ending::RequestFailed),
            get(Ending::WrongPlaceOffered),
            get(Ending::ConfirmFailed),
            get(Ending::WrongPlace),
            get(Ending::NotArrived),
        ));
    }
    let tries: Vec<&Conversation> = runs
        .iter()
        .filter(|r| r.ending == Ending::Arrived)
        .collect();
    if !tries.is_empty() {
        let mean = |f: fn(&Conversation) -> usize| {
            tries.iter().map(|r| f(r) as f64).sum::<f64>() / tries.len() as f64
        };
        s.push_str(&format!(
            "\nattempts in the conversations that arrived: request {:.2}, confirmation {:.2} (at most {ATTEMPTS} each)\n",
            mean(|r| r.attempts.0),
            mean(|r| r.attempts.1)
        ));
    }
    s
}
