//! The simulator's fleet conventions, checked on what it records (no
//! detector involved): the stamps each convention gives, the broadcasts each
//! neighbour set was computed from, a lost broadcast replaced by the one
//! before, and records handed over in log-time order.

use std::collections::BTreeMap;

use meshwatch_analyze::gabriel_neighbors;
use meshwatch_analyze::Vec2;
use meshwatch_analyze::{Packet, RobotId, Transition};
use meshwatch_sim::{simulate, Recorder, Run, SimOptions, VehicleStep};
use meshwatch_sim::{Convention, Phases, Scenario};

/// Everything a run hands to its recorder.
#[derive(Default)]
struct Capture {
    /// (receiver, sender, stamp ns, position, neighbours), in call order.
    received: Vec<(RobotId, RobotId, u64, Vec2, Vec<RobotId>)>,
    /// Per vehicle, its estimated position by stamp ns.
    estimates: BTreeMap<(RobotId, u64), Vec2>,
    /// Stamp of the first detector transition, s.
    first_transition: Option<f64>,
    /// Log times (ns from the start) of the records, in call order, and the
    /// latest `advance`.
    log_times: Vec<u64>,
    advanced: u64,
    /// Records logged before an `advance` that had passed them.
    late: usize,
}

fn stamp_ns(p: &Packet) -> u64 {
    (p.stamp * 1e9).round() as u64
}

impl Capture {
    fn log(&mut self, t: u64) {
        if t < self.advanced {
            self.late += 1;
        }
        self.log_times.push(t);
    }
}

impl Recorder for Capture {
    type Error = std::convert::Infallible;
    fn begin(&mut self, _: &Run) -> Result<(), Self::Error> {
        Ok(())
    }
    fn received(&mut self, run: &Run, _: u64, r: RobotId, p: &Packet) -> Result<(), Self::Error> {
        let s = stamp_ns(p);
        self.log(s + run.timings.receive_ns);
        let pos = Vec2::new(p.state[0], p.state[1]);
        self.received
            .push((r, p.sender, s, pos, p.neighbors.clone()));
        Ok(())
    }
    fn vehicles(&mut self, run: &Run, _: u64, vs: &[VehicleStep<'_>]) -> Result<(), Self::Error> {
        for v in vs {
            self.log(v.stamp_ns);
            self.log(v.stamp_ns + run.timings.status_ns);
            self.estimates
                .insert((v.id, v.stamp_ns), Vec2::new(v.estimate[0], v.estimate[1]));
        }
        Ok(())
    }
    fn transition(&mut self, _: &Run, t: &Transition) {
        self.first_transition.get_or_insert(t.stamp);
    }
    fn advance(&mut self, _: &Run, now_ns: u64) -> Result<(), Self::Error> {
        self.advanced = self.advanced.max(now_ns);
        Ok(())
    }
}

/// paper_sim_n10's first 14 s: before its attacks, nobody isolated.
fn capture(options: SimOptions) -> (Run, Capture) {
    let mut scenario = Scenario::load("paper_sim_n10").unwrap();
    scenario.meta.duration = 14.0;
    let mut c = Capture::default();
    let run = simulate(&scenario, &options, &mut c).unwrap();
    (run, c)
}

/// Which broadcast a control at `t_ns` uses, by the convention: the stamp of
/// the newest that qualifies is at most `hi_ns` (and delivered).
fn check_neighbor_sets(run: &Run, c: &Capture) -> (usize, usize) {
    let fleet = &run.scenario.fleet;
    let dt_ns = run.dt_ns;
    let max_age_ns = (fleet.max_age * 1e9) as u64;
    let quiet_until = c.first_transition.unwrap_or(f64::INFINITY);
    // What each vehicle received, per sender, by stamp.
    let mut got: BTreeMap<(RobotId, RobotId), Vec<(u64, Vec2)>> = BTreeMap::new();
    for (r, s, t, p, _) in &c.received {
        got.entry((*r, *s)).or_default().push((*t, *p));
    }
    // Every honest broadcast (each sender's, once per stamp).
    let mut seen = std::collections::BTreeSet::new();
    let (mut checked, mut stale_used) = (0, 0);
    for (_, sender, t_ns, _, neighbors) in &c.received {
        if !seen.insert((*sender, *t_ns)) || *t_ns as f64 / 1e9 >= quiet_until {
            continue;
        }
        let hi_ns = match fleet.timing {
            Convention::Sync => *t_ns,
            Convention::Latency => t_ns.saturating_sub(fleet.latency_steps as u64 * dt_ns),
            Convention::Async => t_ns.saturating_sub(run.timings.transmit_ns),
        };
        if *t_ns < fleet.latency_steps as u64 * dt_ns {
            continue;
        }
        let mut candidates: Vec<(RobotId, Vec2)> = Vec::new();
        let mut nominal_missing = false;
        for ((r, s), list) in got.range((*sender, 0)..=(*sender, RobotId::MAX)) {
            debug_assert_eq!(*r, *sender);
            if let Some((st, p)) = list.iter().rev().find(|(st, _)| *st <= hi_ns) {
                if *st + max_age_ns >= hi_ns {
                    candidates.push((*s, *p));
                    if fleet.timing != Convention::Async && *st != hi_ns {
                        nominal_missing = true;
                    }
                }
            }
        }
        let me = c.estimates[&(*sender, *t_ns)];
        let expected = gabriel_neighbors(me, &candidates, &candidates);
        assert_eq!(
            &expected,
            neighbors,
            "{}: robot{} at {} ns: neighbour set not from the broadcasts the convention takes",
            fleet.describe(),
            sender + 1,
            t_ns
        );
        checked += 1;
        stale_used += nominal_missing as usize;
    }
    (checked, stale_used)
}

fn options(timing: Convention) -> SimOptions {
    SimOptions {
        timing: Some(timing),
        ..SimOptions::default()
    }
}

#[test]
fn sync_stamps_coincide_and_a_control_uses_the_same_step() {
    let (run, c) = capture(SimOptions::default());
    assert_eq!(run.scenario.fleet.timing, Convention::Sync, "the default");
    assert!(c.received.iter().all(|(_, _, t, _, _)| t % run.dt_ns == 0));
    let (checked, _) = check_neighbor_sets(&run, &c);
    assert!(checked > 1000, "{checked}");
    assert_eq!(c.late, 0);
}

#[test]
fn latency_uses_the_broadcasts_of_l_steps_before() {
    for l in 1..=3 {
        let (run, c) = capture(SimOptions {
            latency_steps: Some(l),
            ..options(Convention::Latency)
        });
        assert!(c.received.iter().all(|(_, _, t, _, _)| t % run.dt_ns == 0));
        let (checked, _) = check_neighbor_sets(&run, &c);
        assert!(checked > 1000, "{checked}");
        assert_eq!(c.late, 0);
    }
}

#[test]
fn async_ticks_at_phases_and_a_control_uses_the_latest_broadcast_before() {
    for (phases, jitter) in [
        (Phases::Spread, 0.0),
        (Phases::Random, 0.0),
        (Phases::Random, 10.0),
    ] {
        let (run, c) = capture(SimOptions {
            phases: Some(phases),
            jitter_ms: Some(jitter),
            ..options(Convention::Async)
        });
        let n = run.names.len() as u64;
        let grid = run.timings.grid_ns;
        if phases == Phases::Spread {
            for i in 0..n {
                assert_eq!(
                    run.phases_ns[i as usize],
                    (i * run.dt_ns / n + grid / 2) / grid * grid
                );
            }
        }
        assert_eq!(
            run.phases_ns.iter().min(),
            Some(&0),
            "the first tick opens the log"
        );
        // Every tick within the jitter of its nominal time, on the grid.
        let jitter_ns = (jitter * 1e6) as i64 + grid as i64;
        for &(id, t) in c.estimates.keys() {
            assert_eq!(t % grid, 0);
            let phase = run.phases_ns[id as usize] as i64;
            let k = ((t as i64 - phase) as f64 / run.dt_ns as f64).round() as i64;
            let off = t as i64 - phase - k * run.dt_ns as i64;
            assert!(off.abs() <= jitter_ns, "{off}");
        }
        let (checked, _) = check_neighbor_sets(&run, &c);
        assert!(checked > 1000, "{checked}");
        assert_eq!(c.late, 0, "a record handed over after its time had passed");
    }
}

#[test]
fn a_lost_broadcast_is_replaced_by_the_one_before_not_dropped() {
    for timing in [Convention::Sync, Convention::Latency, Convention::Async] {
        let (run, c) = capture(SimOptions {
            packet_loss: Some(0.05),
            ..options(timing)
        });
        let (checked, stale_used) = check_neighbor_sets(&run, &c);
        assert!(checked > 1000, "{checked}");
        if timing != Convention::Async {
            assert!(
                stale_used > 50,
                "{timing:?}: only {stale_used} of {checked} controls used an older broadcast"
            );
        }
    }
}

#[test]
fn fleet_keys_parse_and_bad_ones_are_refused() {
    let base = include_str!("../../../turtlebot_exp_n5.toml");
    let with = |fleet: &str| Scenario::parse(&format!("{base}\n[fleet]\n{fleet}\n"), "test");
    let s =
        with("timing = \"async\"\nphases = \"random\"\njitter_ms = 5.0\nmax_age = 0.3").unwrap();
    assert_eq!(s.fleet.timing, Convention::Async);
    assert_eq!(s.fleet.phases, Phases::Random);
    assert_eq!(s.fleet.jitter_ms, 5.0);
    assert_eq!(s.fleet.max_age, 0.3);
    let s = with("timing = \"latency\"\nlatency_steps = 2").unwrap();
    assert_eq!(s.fleet.rule().as_str(), "two_steps_late");
    assert_eq!(
        Scenario::parse(base, "t").unwrap().fleet.rule().as_str(),
        "same_step"
    );
    for bad in [
        "timing = \"later\"",
        "timing = \"latency\"\nlatency_steps = 4",
        "jitter_ms = 5.0",
        "timing = \"async\"\njitter_ms = 30.0",
        "max_age = 0.0",
        "phase = \"spread\"",
    ] {
        assert!(with(bad).is_err(), "{bad} accepted");
    }
    // The options are checked the same way.
    let s = Scenario::parse(base, "t").unwrap();
    let o = SimOptions {
        jitter_ms: Some(2.0),
        ..SimOptions::default()
    };
    assert!(o.apply(&s).is_err());
}

#[test]
fn the_bundled_scenarios_load() {
    for (name, _) in meshwatch_sim::BUNDLED {
        let s = Scenario::load(name).unwrap();
        assert_eq!(s.fleet.timing, Convention::Sync, "{name}");
    }
}

#[test]
fn settled_attack_n6_is_at_rest_before_its_attack() {
    // Its vehicles settle at the goal: from 60 s to the attack at 90 s their
    // estimated speeds are below the speed floor of a hidden signature (four
    // standard deviations of the velocity estimate's error), and the true
    // ones at the level the process noise keeps them.
    struct Speeds(BTreeMap<RobotId, Vec<(f64, f64, f64)>>);
    impl Recorder for Speeds {
        type Error = std::convert::Infallible;
        fn begin(&mut self, _: &Run) -> Result<(), Self::Error> {
            Ok(())
        }
        fn received(&mut self, _: &Run, _: u64, _: RobotId, _: &Packet) -> Result<(), Self::Error> {
            Ok(())
        }
        fn vehicles(&mut self, _: &Run, _: u64, vs: &[VehicleStep<'_>]) -> Result<(), Self::Error> {
            for v in vs {
                self.0.entry(v.id).or_default().push((
                    v.stamp_ns as f64 / 1e9,
                    v.estimate[2].hypot(v.estimate[3]),
                    v.truth[2].hypot(v.truth[3]),
                ));
            }
            Ok(())
        }
    }
    let scenario = Scenario::load("settled_attack_n6").unwrap();
    assert_eq!(scenario.attacks.len(), 1);
    assert_eq!(scenario.attacks[0].start, 90.0);
    assert!(scenario.mission.map.obstacles.is_empty());
    let mut speeds = Speeds(BTreeMap::new());
    let run = simulate(&scenario, &SimOptions::default(), &mut speeds).unwrap();
    let setup = meshwatch_analyze::DetectorSetup::new(&run.mission);
    let floor = setup.signature_speed_floor;
    for (id, s) in &speeds.0 {
        let rest: Vec<_> = s
            .iter()
            .filter(|(t, _, _)| (60.0..90.0).contains(t))
            .collect();
        let mean = |f: &dyn Fn(&(f64, f64, f64)) -> f64| {
            rest.iter().map(|x| f(x)).sum::<f64>() / rest.len() as f64
        };
        let (est, truth) = (mean(&|x| x.1), mean(&|x| x.2));
        let start = s
            .iter()
            .filter(|(t, _, _)| *t < 10.0)
            .map(|x| x.1)
            .fold(0.0, f64::max);
        eprintln!("robot{}: mean speed 60-90 s {est:.4} m/s estimated, {truth:.4} true; top speed before 10 s {start:.3}; floor {floor:.4}", id + 1);
        assert!(est < floor, "robot{} moves at {est} m/s", id + 1);
        assert!(
            start > 5.0 * floor,
            "robot{} hardly moved to the goal",
            id + 1
        );
    }
}
