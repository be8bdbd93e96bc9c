//! A man-in-the-middle on some links only (`[[attack]] receivers`): each
//! receiver's copy of a broadcast is the one its link carried, in what it
//! records, in what its detectors are fed and in what its control uses;
//! the other receivers get the sender's honest broadcast. The ground truth
//! names the receivers, and the scenario checks them.

use std::collections::BTreeMap;

use meshwatch_analyze::{Packet, RobotId, State};
use meshwatch_sim::{simulate, Recorder, Run, SimOptions, VehicleStep};
use meshwatch_sim::{Convention, Scenario, ScenarioError};

/// Every copy received and every estimate, of a whole run.
#[derive(Default)]
struct Copies {
    /// (sender, stamp ns, receiver) -> the copy it received.
    received: BTreeMap<(RobotId, u64, RobotId), Packet>,
    /// (vehicle, stamp ns) -> its estimate (what it broadcast, honest).
    estimates: BTreeMap<(RobotId, u64), State>,
}

fn stamp_ns(p: &Packet) -> u64 {
    (p.stamp * 1e9).round() as u64
}

impl Recorder for Copies {
    type Error = std::convert::Infallible;
    fn begin(&mut self, _: &Run) -> Result<(), Self::Error> {
        Ok(())
    }
    fn received(&mut self, _: &Run, _: u64, r: RobotId, p: &Packet) -> Result<(), Self::Error> {
        let old = self.received.insert((p.sender, stamp_ns(p), r), p.clone());
        assert!(old.is_none(), "robot{} received a broadcast twice", r + 1);
        Ok(())
    }
    fn vehicles(&mut self, _: &Run, _: u64, vs: &[VehicleStep<'_>]) -> Result<(), Self::Error> {
        for v in vs {
            self.estimates.insert((v.id, v.stamp_ns), *v.estimate);
        }
        Ok(())
    }
}

fn run(scenario: &Scenario, options: &SimOptions) -> (Run, Copies) {
    let mut c = Copies::default();
    let run = simulate(scenario, options, &mut c).unwrap();
    (run, c)
}

fn link_attack() -> Scenario {
    Scenario::load("link_attack_n6").unwrap()
}

const ROBOT1: RobotId = 0;
const ROBOT2: RobotId = 1;
const ROBOT3: RobotId = 2;

/// The bundled scenario's story, under each convention: robot3's copies to
/// robot1 and robot2 are falsified from 30 s on, and only those.
fn check_copies(timing: Convention) {
    let scenario = link_attack();
    let attack = &scenario.attacks[0];
    assert_eq!(attack.robot, "robot3");
    assert_eq!(attack.receivers, ["robot1", "robot2"]);
    let start_ns = (attack.start * 1e9).round() as u64;
    let options = SimOptions {
        timing: Some(timing),
        duration: Some(40.0),
        ..SimOptions::default()
    };
    let (run, c) = run(&scenario, &options);
    let named = [ROBOT1, ROBOT2];
    let mut by_broadcast: BTreeMap<(RobotId, u64), Vec<(RobotId, &Packet)>> = BTreeMap::new();
    for ((s, t, r), p) in &c.received {
        by_broadcast.entry((*s, *t)).or_default().push((*r, p));
    }
    let (mut before, mut after) = (0, 0);
    for ((sender, t), copies) in &by_broadcast {
        let honest = c.estimates[&(*sender, *t)];
        let (falsified, others): (Vec<_>, Vec<_>) = copies
            .iter()
            .partition(|(r, _)| *sender == ROBOT3 && named.contains(r));
        // Whoever else received it got the sender's honest broadcast, all
        // the same copy.
        for (r, p) in &others {
            assert_eq!(
                p.state,
                honest,
                "{timing:?}: robot{} got a falsified copy of robot{} at {t} ns",
                r + 1,
                sender + 1
            );
            assert_eq!(
                *p, others[0].1,
                "{timing:?}: copies of one broadcast differ"
            );
        }
        if *sender != ROBOT3 || others.is_empty() || falsified.is_empty() {
            continue;
        }
        for (r, p) in &falsified {
            let reference = others[0].1;
            if *t < start_ns {
                assert_eq!(
                    *p,
                    reference,
                    "{timing:?}: robot{} before the attack",
                    r + 1
                );
                before += 1;
            } else {
                assert_ne!(
                    p.state,
                    reference.state,
                    "{timing:?}: robot{}'s copy at {t} ns not falsified",
                    r + 1
                );
                // The drift: a ramp matched by a velocity offset.
                let elapsed = *t as f64 / 1e9 - attack.start;
                let d = p.state - reference.state;
                assert!((d[0] - attack.rate[0] * elapsed).abs() < 1e-9, "{d}");
                assert!((d[1] - attack.rate[1] * elapsed).abs() < 1e-9, "{d}");
                assert!((d[2] - attack.rate[0]).abs() < 1e-12, "{d}");
                assert!((d[3] - attack.rate[1]).abs() < 1e-12, "{d}");
                assert_eq!(p.obstacles, reference.obstacles);
                assert_eq!(p.neighbors, reference.neighbors);
                after += 1;
            }
        }
    }
    let steps = (10.0 / run.mission.model.dt) as usize;
    assert!(
        before > 2 * steps * 2,
        "{timing:?}: {before} copies before the attack"
    );
    assert!(after > 2 * steps - 10, "{timing:?}: {after} copies after");
}

#[test]
fn only_the_named_receivers_get_falsified_copies_sync() {
    check_copies(Convention::Sync);
}

#[test]
fn only_the_named_receivers_get_falsified_copies_async() {
    check_copies(Convention::Async);
}

#[test]
fn only_the_named_receivers_get_falsified_copies_latency() {
    check_copies(Convention::Latency);
}

/// Each vehicle controls on the copy its link carried. The noise draws are
/// the same with and without the attack, so a vehicle's estimate can only
/// move off the attack-free run's through its own control: two steps after
/// the drift's first position offset, robot1's or robot2's (whose copies of
/// robot3 moved) have, and the others' have not. Falsified on every link,
/// some other vehicle's estimate moves too.
#[test]
fn each_vehicle_controls_on_its_own_copy() {
    let base = link_attack();
    let options = SimOptions {
        duration: Some(31.0),
        ..SimOptions::default()
    };
    let mut clean = base.clone();
    clean.attacks.clear();
    let mut everyone = base.clone();
    everyone.attacks[0].receivers.clear();
    let (r, honest) = run(&clean, &options);
    let (_, links) = run(&base, &options);
    let (_, all) = run(&everyone, &options);
    let dt_ns = r.dt_ns;
    let start = (base.attacks[0].start * 1e9).round() as u64;
    let moved =
        |c: &Copies, id: RobotId, t: u64| c.estimates[&(id, t)] != honest.estimates[&(id, t)];
    // Up to the step after the first offset nothing has moved anywhere.
    for t in (0..=start + dt_ns).step_by(dt_ns as usize) {
        for id in 0..6 {
            assert!(
                !moved(&links, id, t) && !moved(&all, id, t),
                "robot{} at {t}",
                id + 1
            );
        }
    }
    let t = start + 2 * dt_ns;
    assert!(
        moved(&links, ROBOT1, t) || moved(&links, ROBOT2, t),
        "neither robot1 nor robot2 followed its falsified copy of robot3"
    );
    for id in 2..6 {
        assert!(
            !moved(&links, id, t),
            "robot{} controlled on a copy it did not get",
            id + 1
        );
    }
    assert!(
        (3..6).any(|id| moved(&all, id, t)),
        "on every link, no other teammate of robot3 followed it: the test shows nothing"
    );
}

#[test]
fn the_ground_truth_names_the_receivers() {
    let (r, _) = run(
        &link_attack(),
        &SimOptions {
            duration: Some(1.0),
            ..SimOptions::default()
        },
    );
    assert_eq!(r.truth.attacks.len(), 1);
    assert_eq!(r.truth.attacks[0].robot, "robot3");
    assert_eq!(r.truth.attacks[0].receivers, ["robot1", "robot2"]);
    assert!(r
        .truth
        .to_json()
        .contains(r#""receivers":["robot1","robot2"]"#));
    // An attack on every link leaves them out, as before they existed.
    let (r, _) = run(
        &Scenario::load("settled_attack_n6").unwrap(),
        &SimOptions {
            duration: Some(1.0),
            ..SimOptions::default()
        },
    );
    assert!(r.truth.attacks[0].receivers.is_empty());
    assert!(!r.truth.to_json().contains("receivers"));
}

fn with_receivers(receivers: &str) -> Result<Scenario, ScenarioError> {
    let text = include_str!("../../../link_attack_n6.toml").replace(
        r#"receivers = ["robot1", "robot2"]"#,
        &format!("receivers = {receivers}"),
    );
    Scenario::parse(&text, "test")
}

#[test]
fn receivers_are_checked() {
    assert_eq!(
        with_receivers("[]").unwrap().attacks[0].receivers,
        Vec::<String>::new()
    );
    assert_eq!(
        with_receivers(r#"["robot6"]"#).unwrap().attacks[0].receivers,
        ["robot6"]
    );
    let message = |r: &str| with_receivers(r).unwrap_err().to_string();
    let unknown = message(r#"["robot1", "robot9"]"#);
    assert!(
        unknown.contains("attack on robot3")
            && unknown.contains("attack.receivers")
            && unknown.contains("robot9"),
        "{unknown}"
    );
    let itself = message(r#"["robot3"]"#);
    assert!(
        itself.contains("attack on robot3")
            && itself.contains("attack.receivers")
            && itself.contains("itself"),
        "{itself}"
    );
    assert!(
        with_receivers(r#""robot1""#).is_err(),
        "a string, not a list"
    );
}

#[test]
fn fewer_robots_keep_the_receivers_that_remain() {
    let resized = |n| {
        SimOptions {
            robots: Some(n),
            ..SimOptions::default()
        }
        .apply(&link_attack())
        .unwrap()
    };
    assert_eq!(resized(4).attacks[0].receivers, ["robot1", "robot2"]);
    let mut scenario = link_attack();
    scenario.attacks[0].receivers = vec!["robot1".into(), "robot5".into()];
    let mut s = scenario.clone();
    s.resize(4);
    assert_eq!(s.attacks[0].receivers, ["robot1"]);
    // Every receiver dropped: the attack goes, it does not become one on
    // every link.
    scenario.attacks[0].receivers = vec!["robot5".into()];
    scenario.resize(4);
    assert!(scenario.attacks.is_empty());
}
