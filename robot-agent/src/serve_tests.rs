//! Tests of the robot's loop ([`crate::serve`]) over an in-memory link: the order of what
//! it sends, and how it ends.

use super::*;
use crate::agent::Commit;
use crate::agent::tests::start_wake_on;
use crate::link::LinkError;
use shared::grid::Cell;
use shared::msg::{WakeHeader, WeightsHeader};
use std::cell::RefCell;
use std::collections::VecDeque;

/// A link that hands out scripted wake-ups, one per wait, and records the commitments.
#[derive(Default)]
struct Scripted {
    wakes: RefCell<VecDeque<(WakeHeader, Vec<u32>)>>,
    commits: RefCell<Vec<Commit>>,
    waits: RefCell<usize>,
}

impl RobotLink for Scripted {
    fn wait_wake<E: From<LinkError>>(
        &self,
        _timeout: Duration,
        mut f: impl FnMut(&WakeHeader, &[u32]) -> Result<(), E>,
    ) -> Result<usize, E> {
        *self.waits.borrow_mut() += 1;
        let next = self.wakes.borrow_mut().pop_front();
        match next {
            Some((h, words)) => f(&h, &words).map(|()| 1),
            None => Ok(0),
        }
    }

    fn send_commit(&self, c: &Commit) -> Result<(), LinkError> {
        self.commits.borrow_mut().push(c.clone());
        Ok(())
    }

    fn drain_inbox(&self, _inbox: &mut Vec<PeerMsg>) -> Result<(), LinkError> {
        Ok(())
    }

    fn send_peers(&self, _out: &[PeerMsg]) -> Result<(), LinkError> {
        Ok(())
    }
}

/// The trainer side of a run without a trainer.
struct NoTrainer;

impl TrainerLink for NoTrainer {
    fn send_traj(&self, _header: &TrajHeader, _data: &[f32]) -> Result<(), LinkError> {
        Err(LinkError::new("sending a trajectory segment", "no trainer"))
    }

    fn receive_weights(&self) -> Result<Option<(WeightsHeader, Vec<f32>)>, LinkError> {
        Ok(None)
    }
}

fn nf_agent() -> Agent {
    let cfg = RunConfig {
        robots: 2,
        ..RunConfig::default()
    };
    Agent::new(
        RobotId::from_index(1),
        cfg,
        classic_policy(shared::config::PolicyKind::Nf).expect("nf"),
    )
}

fn wake(kind: WakeKind, seq: u64, tick: u64) -> (WakeHeader, Vec<u32>) {
    let header = WakeHeader {
        seq,
        tick,
        kind: kind as u32,
        ..WakeHeader::default()
    };
    (header, Vec::new())
}

#[test]
fn the_loop_says_hello_then_answers_each_wake_up_until_shutdown() {
    let pose = Cell::new(3, 3);
    let known: Vec<Cell> = (1..8).map(|x| Cell::new(x, 3)).collect();
    let link = Scripted::default();
    link.wakes.borrow_mut().extend([
        start_wake_on((20, 10), 2, pose, &known, 0),
        wake(WakeKind::Step, 1, 1),
        wake(WakeKind::Shutdown, 2, 2),
        wake(WakeKind::Step, 3, 3),
    ]);
    serve(nf_agent(), &link, None::<&NoTrainer>, None).expect("ends at the shutdown");
    let commits = link.commits.borrow();
    let kinds: Vec<u32> = commits.iter().map(|c| c.header.kind).collect();
    assert_eq!(
        kinds[0],
        IntentKind::Hello as u32,
        "the first message is the hello"
    );
    assert_eq!(commits[0].header.pid, std::process::id());
    assert_eq!(
        commits.len(),
        4,
        "hello, then one answer per wake-up up to the shutdown: {kinds:?}"
    );
    for (c, seq) in commits[1..].iter().zip(0u64..) {
        assert_eq!(
            c.header.seq, seq,
            "each answer carries its wake-up's sequence"
        );
        assert_eq!(c.header.robot, RobotId::from_index(1));
    }
    assert_eq!(
        link.wakes.borrow().len(),
        1,
        "nothing is read after the shutdown"
    );
}

#[test]
fn the_loop_ends_with_an_error_when_the_server_is_gone() {
    let mut gone = std::process::Command::new("true").spawn().expect("spawn");
    let pid = gone.id();
    gone.wait().expect("reap");
    let link = Scripted::default();
    let err = serve(nf_agent(), &link, None::<&NoTrainer>, Some(pid)).expect_err("no server");
    assert!(err.to_string().contains("is gone"), "{err}");
    assert_eq!(
        *link.waits.borrow(),
        1,
        "checked after the first empty wait"
    );
}

#[test]
fn a_wake_up_that_does_not_decode_ends_the_loop_with_its_error() {
    let link = Scripted::default();
    // A start wake-up without its start block.
    link.wakes
        .borrow_mut()
        .push_back(wake(WakeKind::Start, 0, 0));
    let err = serve(nf_agent(), &link, None::<&NoTrainer>, None).expect_err("bad wake-up");
    assert!(format!("{err:#}").contains("decoding a wake-up"), "{err:#}");
    assert_eq!(link.commits.borrow().len(), 1, "only the hello went out");
}

/// A trainer that hands out one weights frame, as bytes from the network.
struct FrameTrainer(RefCell<Option<Vec<u8>>>);

impl TrainerLink for FrameTrainer {
    fn send_traj(&self, _header: &TrajHeader, _data: &[f32]) -> Result<(), LinkError> {
        Ok(())
    }

    fn receive_weights(&self) -> Result<Option<(WeightsHeader, Vec<f32>)>, LinkError> {
        let Some(bytes) = self.0.borrow_mut().take() else {
            return Ok(None);
        };
        shared::wire::decode::<WeightsHeader, f32>(&bytes)
            .map(Some)
            .map_err(|e| LinkError::new("decoding weights", e))
    }
}

mod fuzz {
    use super::*;
    use proptest::prelude::*;

    /// A learned agent with a small actor, its flat weights and their layout hash.
    fn learned_agent() -> (Agent, Vec<f32>, u64) {
        let mut net = actor::NetConfig::new(actor::LearnedKind::DmeDrl);
        net.obs.size = 16;
        net.obs.frames = 2;
        net.hidden = 8;
        let rt = actor::ActorRuntime::new(&net, 3).expect("actor");
        let flat = actor::flat_params(rt.var_map()).expect("flat");
        let hash = rt.layout_hash();
        let cfg = RunConfig {
            robots: 2,
            mode: shared::config::RunMode::Train,
            ..RunConfig::default()
        };
        let policy = Box::new(policy::LearnedPolicy::new(rt));
        (Agent::new(RobotId::from_index(0), cfg, policy), flat, hash)
    }

    thread_local! {
        /// One agent for every case (making its actor costs more than a case).
        static AGENT: RefCell<(Agent, Vec<f32>, u64)> = RefCell::new(learned_agent());
    }

    #[test]
    fn a_valid_weights_frame_loads_and_one_of_another_layout_does_not() {
        let (mut agent, flat, hash) = learned_agent();
        for (layout_hash, loads) in [(hash, true), (hash ^ 1, false)] {
            let header = WeightsHeader {
                version: 1,
                len: flat.len() as u32,
                layout_hash,
                sets: 1,
                reserved: 0,
            };
            let link = FrameTrainer(RefCell::new(Some(shared::wire::encode(&header, &flat))));
            let got = ensure_weights(&mut agent, &link, &mut None, 1, EpisodeMode::Train);
            assert_eq!(got.is_ok(), loads, "{got:?}");
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(shared::testing::fuzz_cases(2000)))]

        /// See: issue 11. Weights from the network, valid then garbled (header fields,
        /// bytes, length): the robot loads them or refuses them with an error, never
        /// panics, and loads only weights of its own layout and size.
        #[test]
        fn fuzz_weights_messages(
            fields in proptest::collection::vec(any::<u32>(), 4),
            use_fields in any::<bool>(),
            sets in 1u32..3,
            flips in proptest::collection::vec((any::<usize>(), any::<u8>()), 0..4),
            cut in proptest::option::of(any::<usize>()),
            mode_eval in any::<bool>(),
        ) {
            let (flat, hash) = AGENT.with_borrow(|(_, f, h)| (f.clone(), *h));
            let mut header = WeightsHeader { version: 1, len: flat.len() as u32, layout_hash: hash, sets, reserved: 0 };
            if use_fields {
                header.version = fields[0];
                header.len = fields[1] % (2 * flat.len() as u32 + 2);
                header.sets = fields[2] % 4;
                header.layout_hash = if fields[3] % 2 == 0 { hash } else { u64::from(fields[3]) };
            }
            let values: Vec<f32> = (0..sets as usize).flat_map(|_| flat.iter().copied()).collect();
            let mut bytes = shared::wire::encode(&header, &values);
            for (at, x) in &flips {
                let i = at % bytes.len();
                bytes[i] ^= x;
            }
            if let Some(c) = cut {
                bytes.truncate(c % (bytes.len() + 1));
            }
            let link = FrameTrainer(RefCell::new(Some(bytes.clone())));
            let want = shared::wire::decode::<WeightsHeader, f32>(&bytes).map_or(1, |(h, _)| h.version);
            let mode = if mode_eval { EpisodeMode::Eval } else { EpisodeMode::Train };
            let mut latest = None;
            // The frame carries the version waited for (so the wait ends at the first
            // frame), or does not decode (then the wait ends with the decoding error).
            let got = AGENT.with_borrow_mut(|(agent, _, _)| {
                ensure_weights(agent, &link, &mut latest, want, mode)
            });
            if got.is_ok() {
                let (h, v) = shared::wire::decode::<WeightsHeader, f32>(&bytes).expect("decoded");
                prop_assert_eq!(h.layout_hash, hash);
                prop_assert_eq!(h.len as usize, flat.len());
                prop_assert!(v.len() >= h.len as usize);
            }
        }
    }
}
