//! Properties of the prompt queue under random pushes, ticks and barge-ins.

use proptest::prelude::*;
use waymark_voice::Priority;
use waymark_voice::speech::{Playback, PromptQueue, QueueConfig};

#[derive(Clone, Debug)]
enum Op {
    Push(u8, Priority),
    Poll { playing: bool },
    BargeIn,
}

fn priority() -> impl Strategy<Value = Priority> {
    prop_oneof![
        Just(Priority::Safety),
        Just(Priority::Guidance),
        Just(Priority::Information)
    ]
}

fn op() -> impl Strategy<Value = Op> {
    prop_oneof![
        3 => (0u8..6, priority()).prop_map(|(t, p)| Op::Push(t, p)),
        4 => any::<bool>().prop_map(|playing| Op::Poll { playing }),
        1 => Just(Op::BargeIn),
    ]
}

fn text(t: u8, p: Priority) -> String {
    format!("{p:?} {t}")
}

proptest! {
    /// Once a Safety prompt has started, no Guidance prompt pushed before it ever plays;
    /// and every Safety prompt pushed is started at or after its push.
    #[test]
    fn safety_is_never_lost_and_stale_guidance_never_plays(
        ops in proptest::collection::vec((op(), 0.01f64..1.5), 1..80)
    ) {
        let mut q = PromptQueue::new(QueueConfig::default());
        let mut now = 0.0;
        // Safety prompts pushed and not yet started: (text, push time).
        let mut waiting_safety: Vec<(String, f64)> = Vec::new();
        // Push time of the latest Safety prompt that has started.
        let mut last_safety_started_push_s = f64::NEG_INFINITY;
        let check = |p: Option<Playback>, now: f64,
                         waiting: &mut Vec<(String, f64)>, last: &mut f64| {
            if let Some(p) = p {
                let started = p.queued().clone();
                match started.priority {
                    Priority::Safety => {
                        waiting.retain(|(t, _)| *t != started.text);
                        *last = last.max(started.enqueued_s);
                    }
                    Priority::Guidance => prop_assert!(
                        started.enqueued_s > *last,
                        "guidance {started:?} pushed before a Safety prompt that already started ({last})"
                    ),
                    Priority::Information => {}
                }
                prop_assert!(started.enqueued_s <= now);
            }
            Ok(())
        };
        for (op, dt) in ops {
            now += dt;
            match op {
                Op::Push(t, p) => {
                    let s = text(t, p);
                    if p == Priority::Safety && !waiting_safety.iter().any(|(w, _)| *w == s) {
                        waiting_safety.push((s.clone(), now));
                    }
                    q.push(s, p, p == Priority::Guidance, now);
                }
                Op::Poll { playing } => {
                    let p = q.poll(now, playing);
                    check(p, now, &mut waiting_safety, &mut last_safety_started_push_s)?;
                }
                Op::BargeIn => {
                    q.barge_in(now);
                }
            }
        }
        // Drain: the output finishes each prompt in time.
        for _ in 0..200 {
            now += 0.5;
            let p = q.poll(now, false);
            check(p, now, &mut waiting_safety, &mut last_safety_started_push_s)?;
        }
        prop_assert!(waiting_safety.is_empty(), "Safety prompts lost: {waiting_safety:?}");
        prop_assert!(q.is_empty() || q.current().is_some());
    }

    /// Whatever happens, a Safety prompt that is playing is never cut by the queue.
    #[test]
    fn safety_is_never_cut(
        ops in proptest::collection::vec((op(), 0.01f64..1.5), 1..80)
    ) {
        let mut q = PromptQueue::new(QueueConfig::default());
        let mut now = 0.0;
        for (op, dt) in ops {
            now += dt;
            let playing_safety = q.current().is_some_and(|c| c.priority == Priority::Safety);
            match op {
                Op::Push(t, p) => {
                    q.push(text(t, p), p, p == Priority::Guidance, now);
                }
                Op::Poll { playing } => {
                    let p = q.poll(now, playing);
                    if playing && playing_safety {
                        prop_assert!(p.is_none(), "cut a playing Safety prompt: {p:?}");
                    }
                }
                Op::BargeIn => {
                    let cut = q.barge_in(now);
                    prop_assert!(!(cut && playing_safety));
                }
            }
        }
    }

    /// Every prompt pushed is started or reported dropped (with a reason), exactly once.
    #[test]
    fn every_push_is_accounted_for(
        ops in proptest::collection::vec((op(), 0.01f64..1.5), 1..80)
    ) {
        let mut q = PromptQueue::new(QueueConfig::default());
        let mut now = 0.0;
        let mut pushed = std::collections::BTreeSet::new();
        let mut fates: std::collections::BTreeMap<u64, &'static str> = Default::default();
        let mut record = |id: u64, fate: &'static str| -> Result<(), TestCaseError> {
            prop_assert!(fates.insert(id, fate).is_none(), "prompt {id} has two fates");
            Ok(())
        };
        for (op, dt) in ops.into_iter().chain((0..200).map(|_| (Op::Poll { playing: false }, 0.5))) {
            now += dt;
            match op {
                Op::Push(t, p) => {
                    pushed.insert(q.push(text(t, p), p, p == Priority::Guidance, now));
                }
                Op::Poll { playing } => {
                    if let Some(p) = q.poll(now, playing) {
                        record(p.queued().id, "started")?;
                    }
                }
                Op::BargeIn => {
                    q.barge_in(now);
                }
            }
            for d in q.take_dropped() {
                record(d.queued.id, d.reason.words())?;
            }
        }
        let accounted: std::collections::BTreeSet<u64> = fates.keys().copied().collect();
        prop_assert_eq!(accounted, pushed);
    }
}
