//! What the page and its PNG files draw of a replay's detector series and
//! tracks, kept as the replay hands them out piece by piece
//! ([`PageSeries`]): every line decimated as its samples arrive, so that
//! what is held is bounded by the number of lines, not by the log's length.
//!
//! A series line keeps, per bucket of consecutive samples, its lowest and
//! its highest point, so that a crossing of a bound is never smoothed
//! away, and where the line breaks (a non-finite value, or samples further
//! apart than `detector.restart_gap`: the pair's broadcasts stopped). When
//! the buckets are more than allowed, pairs of them are merged and a bucket
//! takes twice as many samples. A bucket's content is a function of the
//! samples it covers only, so the kept points are the same whatever pieces
//! the samples came in. A trail of the map keeps every `k`-th point (and
//! its last), `k` doubling likewise.

use std::collections::BTreeMap;

use meshwatch_analyze::{DetectorSetup, PairSeries, RobotId, RobotTracks, Track};

/// Points of a line, in data coordinates; a NaN value breaks it.
pub(super) type Points = Vec<(f64, f64)>;

/// The most points one line of a small picture (an alarm rate, a switch
/// rate) has, about: they are a few hundred pixels wide.
pub(super) const SMALL_POINTS: usize = 300;

/// The most points a trail of the map has (it is some 700 pixels wide).
pub(super) const MAP_POINTS: usize = 600;

/// The detector series and tracks a page draws, decimated as they stream:
/// give it every piece of series ([`PageSeries::add_series`]) and of tracks
/// ([`PageSeries::add_tracks`]) the replay hands out, in order, then what
/// the analysis kept; the page ([`write_html`](crate::write_html)) and its
/// pictures ([`write_pngs`](crate::write_pngs)) are drawn from it.
#[derive(Clone, Debug, Default)]
pub struct PageSeries {
    pairs: BTreeMap<(RobotId, RobotId), PairLines>,
    /// By robot id.
    robots: Vec<RobotLines>,
}

/// A pair's lines the page can draw.
#[derive(Clone, Debug)]
struct PairLines {
    a_plus: [Decimated; 4],
    a_minus: [Decimated; 4],
    switch_rate: Decimated,
}

/// A robot's trails.
#[derive(Clone, Debug, Default)]
struct RobotLines {
    broadcast: Thinned,
    estimate: Thinned,
    truth: Thinned,
}

impl PageSeries {
    /// Takes in the next pieces of detector series (each pair's after its
    /// pieces given before) of a replay under `setup` (a pair's line breaks
    /// where its samples are more than `detector.restart_gap` apart).
    pub fn add_series(&mut self, setup: &DetectorSetup, pieces: &[PairSeries]) {
        let gap_s = setup.mission.detector.restart_gap;
        for s in pieces {
            let lines = self
                .pairs
                .entry((s.observer, s.subject))
                .or_insert_with(|| PairLines {
                    a_plus: std::array::from_fn(|_| Decimated::new(SMALL_POINTS)),
                    a_minus: std::array::from_fn(|_| Decimated::new(SMALL_POINTS)),
                    switch_rate: Decimated::new(SMALL_POINTS),
                });
            for q in 0..4 {
                lines.a_plus[q].extend(&s.t_s, &s.a_plus[q], gap_s);
                lines.a_minus[q].extend(&s.t_s, &s.a_minus[q], gap_s);
            }
            lines.switch_rate.extend(&s.t_s, &s.switch_rate, gap_s);
        }
    }

    /// Takes in the next pieces of the robots' tracks, by robot id (each
    /// track's after its pieces given before).
    pub fn add_tracks(&mut self, tracks: &[RobotTracks]) {
        if self.robots.len() < tracks.len() {
            self.robots.resize_with(tracks.len(), RobotLines::default);
        }
        for (lines, t) in self.robots.iter_mut().zip(tracks) {
            lines.broadcast.extend(&t.broadcast);
            lines.estimate.extend(&t.estimate);
            lines.truth.extend(&t.truth);
        }
    }

    /// `A_hat+` (`plus`) or `A_hat-` of element `q` of a pair, decimated.
    pub(super) fn alarm_rate(
        &self,
        pair: (RobotId, RobotId),
        plus: bool,
        q: usize,
    ) -> Option<Points> {
        let lines = self.pairs.get(&pair)?;
        let line = if plus { &lines.a_plus } else { &lines.a_minus };
        line.get(q).map(Decimated::points)
    }

    /// `H_hat` of a pair, decimated.
    pub(super) fn switch_rate(&self, pair: (RobotId, RobotId)) -> Option<Points> {
        self.pairs.get(&pair).map(|l| l.switch_rate.points())
    }

    /// Robots with tracks, by id.
    pub(super) fn robots(&self) -> usize {
        self.robots.len()
    }

    /// A robot's own path (its broadcasts as received, or without any its
    /// own estimate) and its true path, thinned.
    pub(super) fn trails(&self, robot: RobotId) -> (Points, Points) {
        let Some(r) = self.robots.get(robot as usize) else {
            return (Vec::new(), Vec::new());
        };
        let own = if r.broadcast.is_empty() {
            &r.estimate
        } else {
            &r.broadcast
        };
        (own.points(), r.truth.points())
    }

    /// Whether any robot has a track point.
    pub(super) fn has_tracks(&self) -> bool {
        self.robots
            .iter()
            .any(|r| !(r.broadcast.is_empty() && r.estimate.is_empty() && r.truth.is_empty()))
    }
}

/// The lowest and the highest point of some samples (the first of equals).
#[derive(Clone, Copy, Debug, PartialEq)]
struct Extremes {
    lo: (f64, f64),
    hi: (f64, f64),
}

impl Extremes {
    fn add(e: Option<Extremes>, p: (f64, f64)) -> Option<Extremes> {
        Extremes::merge(e, Some(Extremes { lo: p, hi: p }))
    }

    /// `a`'s and `b`'s together, `a` coming first.
    fn merge(a: Option<Extremes>, b: Option<Extremes>) -> Option<Extremes> {
        match (a, b) {
            (Some(a), Some(b)) => Some(Extremes {
                lo: if b.lo.1 < a.lo.1 { b.lo } else { a.lo },
                hi: if b.hi.1 > a.hi.1 { b.hi } else { a.hi },
            }),
            (a, None) => a,
            (None, b) => b,
        }
    }

    /// Its one or two points, in time order.
    fn push_to(e: Option<Extremes>, out: &mut Points) {
        let Some(e) = e else { return };
        let (a, b) = if e.lo.0 <= e.hi.0 {
            (e.lo, e.hi)
        } else {
            (e.hi, e.lo)
        };
        out.push(a);
        if b != a {
            out.push(b);
        }
    }
}

/// Consecutive samples of a line: the extremes before its first break, and,
/// when it has one, where it broke and the extremes of everything after (a
/// second break inside one bucket is not kept: its extremes are).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
struct Bucket {
    head: Option<Extremes>,
    /// When the line first broke in the bucket, s.
    broke_at: Option<f64>,
    tail: Option<Extremes>,
}

impl Bucket {
    fn push(&mut self, p: (f64, f64)) {
        if self.broke_at.is_some() {
            self.tail = Extremes::add(self.tail, p);
        } else {
            self.head = Extremes::add(self.head, p);
        }
    }

    fn brk(&mut self, t: f64) {
        self.broke_at.get_or_insert(t);
    }

    /// The bucket of `a`'s samples followed by `b`'s: what one bucket fed
    /// both would hold.
    fn merge(a: Bucket, b: Bucket) -> Bucket {
        match a.broke_at {
            Some(_) => Bucket {
                tail: Extremes::merge(Extremes::merge(a.tail, b.head), b.tail),
                ..a
            },
            None => Bucket {
                head: Extremes::merge(a.head, b.head),
                broke_at: b.broke_at,
                tail: b.tail,
            },
        }
    }
}

/// A series line decimated as it streams: at most `max / 2` buckets of
/// `per` consecutive samples, `per` a power of two.
#[derive(Clone, Debug)]
struct Decimated {
    buckets_max: usize,
    per: u64,
    n: u64,
    last_t: Option<f64>,
    buckets: Vec<Bucket>,
}

impl Decimated {
    fn new(max_points: usize) -> Self {
        Decimated {
            buckets_max: (max_points / 2).max(1),
            per: 1,
            n: 0,
            last_t: None,
            buckets: Vec::new(),
        }
    }

    /// Takes in samples `(t_s, v)`; the line breaks where two are more
    /// than `gap_s` apart.
    fn extend(&mut self, t_s: &[f64], v: &[f64], gap_s: f64) {
        for (&t, &v) in t_s.iter().zip(v) {
            self.push(t, v, gap_s);
        }
    }

    fn push(&mut self, t: f64, v: f64, gap_s: f64) {
        let mut k = (self.n / self.per) as usize;
        if k >= self.buckets_max {
            self.per *= 2;
            let merged: Vec<Bucket> = self
                .buckets
                .chunks(2)
                .map(|c| c.iter().copied().reduce(Bucket::merge).unwrap_or_default())
                .collect();
            self.buckets = merged;
            k = (self.n / self.per) as usize;
        }
        if self.buckets.len() <= k {
            self.buckets.push(Bucket::default());
        }
        let bucket = &mut self.buckets[k];
        if let Some(last) = self.last_t {
            if t - last > gap_s {
                bucket.brk(last);
            }
        }
        if v.is_finite() {
            bucket.push((t, v));
        } else {
            bucket.brk(t);
        }
        self.n += 1;
        self.last_t = Some(t);
    }

    /// The kept points in time order, a NaN where the line breaks (never
    /// first, never two in a row).
    fn points(&self) -> Points {
        let mut out = Vec::with_capacity(2 * self.buckets.len() + 8);
        let brk = |out: &mut Points, t: f64| {
            if out.last().is_some_and(|p: &(f64, f64)| p.1.is_finite()) {
                out.push((t, f64::NAN));
            }
        };
        for b in &self.buckets {
            Extremes::push_to(b.head, &mut out);
            if let Some(t) = b.broke_at {
                brk(&mut out, t);
                Extremes::push_to(b.tail, &mut out);
            }
        }
        out
    }
}

/// A trail of the map thinned as it streams: a point is kept when it is
/// further than `tol` from the last one kept (and the last point is kept),
/// so that an hour at rest costs no more points than a metre of travel;
/// when more than [`MAP_POINTS`] are kept, `tol` doubles and the kept ones
/// are thinned again.
#[derive(Clone, Debug, Default)]
struct Thinned {
    /// m; zero until the trail first has too many points.
    tol: f64,
    kept: Points,
    last: Option<(f64, f64)>,
}

impl Thinned {
    fn is_empty(&self) -> bool {
        self.last.is_none()
    }

    fn extend(&mut self, track: &Track) {
        for (&x, &y) in track.x.iter().zip(&track.y) {
            self.push((x, y));
        }
    }

    fn push(&mut self, p: (f64, f64)) {
        if !(p.0.is_finite() && p.1.is_finite()) {
            return;
        }
        self.last = Some(p);
        if self
            .kept
            .last()
            .is_some_and(|&q| distance(p, q) <= self.tol)
        {
            return;
        }
        self.kept.push(p);
        if self.kept.len() > MAP_POINTS {
            if self.tol == 0.0 {
                let (lo, hi) = self.kept.iter().fold(
                    (
                        (f64::INFINITY, f64::INFINITY),
                        (f64::NEG_INFINITY, f64::NEG_INFINITY),
                    ),
                    |(lo, hi), &(x, y)| ((lo.0.min(x), lo.1.min(y)), (hi.0.max(x), hi.1.max(y))),
                );
                self.tol = (distance(lo, hi) / MAP_POINTS as f64).max(f64::MIN_POSITIVE);
            }
            while self.kept.len() > MAP_POINTS * 3 / 4 {
                self.tol *= 2.0;
                let mut thinned: Points = Vec::with_capacity(self.kept.len());
                for &q in &self.kept {
                    if thinned.last().is_none_or(|&k| distance(q, k) > self.tol) {
                        thinned.push(q);
                    }
                }
                self.kept = thinned;
            }
        }
    }

    fn points(&self) -> Points {
        let mut out = self.kept.clone();
        if self.last != out.last().copied() {
            out.extend(self.last);
        }
        out
    }
}

fn distance(a: (f64, f64), b: (f64, f64)) -> f64 {
    (a.0 - b.0).hypot(a.1 - b.1)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn decimated(t: &[f64], v: &[f64], max: usize, pieces: usize) -> Points {
        let mut d = Decimated::new(max);
        let step = t.len().div_ceil(pieces.max(1)).max(1);
        for (tc, vc) in t.chunks(step).zip(v.chunks(step)) {
            d.extend(tc, vc, 1.0);
        }
        d.points()
    }

    #[test]
    fn decimation_keeps_the_extremes_and_bounds_the_points_whatever_the_pieces() {
        let t: Vec<f64> = (0..100_000).map(|k| k as f64 * 0.1).collect();
        let mut v: Vec<f64> = t.iter().map(|x| (x * 0.01).sin()).collect();
        v[54_321] = 5.0;
        v[7] = -3.0;
        let d = decimated(&t, &v, 300, 1);
        assert!(d.len() <= 302, "{}", d.len());
        assert!(d.len() > 150, "{}", d.len());
        assert!(d.iter().any(|&(_, y)| y == 5.0));
        assert!(d.iter().any(|&(_, y)| y == -3.0));
        assert!(d.windows(2).all(|w| w[0].0 <= w[1].0));
        assert!(
            d.iter().all(|p| p.1.is_finite()),
            "no break in a steady line"
        );
        for pieces in [7, 1000, 100_000] {
            assert_eq!(decimated(&t, &v, 300, pieces), d, "{pieces} pieces");
        }
    }

    #[test]
    fn a_non_finite_value_and_a_pause_break_the_line() {
        let t = [0.0, 0.1, 0.2, 0.3, 0.4, 3.0, 3.1];
        let v = [1.0, 2.0, f64::NAN, 3.0, 4.0, 5.0, 6.0];
        let d = decimated(&t, &v, 100, 1);
        let breaks: Vec<usize> = (0..d.len()).filter(|&k| d[k].1.is_nan()).collect();
        assert_eq!(breaks, [2, 5], "{d:?}");
        assert_eq!(d.len(), 8);
        // Decimated hard, the breaks stay (the extremes too).
        let t: Vec<f64> = (0..10_000).map(|k| k as f64 * 0.1).collect();
        let v: Vec<f64> = (0..10_000)
            .map(|k| {
                if (4000..4100).contains(&k) {
                    f64::NAN
                } else {
                    k as f64
                }
            })
            .collect();
        let d = decimated(&t, &v, 40, 3);
        assert!(d.len() <= 45, "{}", d.len());
        assert_eq!(d.iter().filter(|p| p.1.is_nan()).count(), 1, "{d:?}");
        assert!(d.iter().any(|p| p.1 == 3999.0) && d.iter().any(|p| p.1 == 4100.0));
        assert_eq!(d.last().map(|p| p.1), Some(9999.0));
    }

    #[test]
    fn merged_buckets_hold_what_one_bucket_would() {
        let samples = [
            (0.0, 2.0),
            (0.1, f64::NAN),
            (0.2, -1.0),
            (0.3, 7.0),
            (0.4, 0.5),
        ];
        let mut one = Bucket::default();
        for &(t, v) in &samples {
            if v.is_finite() {
                one.push((t, v))
            } else {
                one.brk(t)
            }
        }
        for split in 0..=samples.len() {
            let mut a = Bucket::default();
            let mut b = Bucket::default();
            for (k, &(t, v)) in samples.iter().enumerate() {
                let x = if k < split { &mut a } else { &mut b };
                if v.is_finite() {
                    x.push((t, v))
                } else {
                    x.brk(t)
                }
            }
            assert_eq!(Bucket::merge(a, b), one, "split at {split}");
        }
    }

    #[test]
    fn a_trail_keeps_its_travel_its_last_point_and_at_most_its_share() {
        // 100 m in 1000 points, then an hour at rest with 2 cm of noise.
        let mut th = Thinned::default();
        for k in 0..1000 {
            th.push((k as f64 * 0.1, 0.0));
        }
        for k in 0..72_000u32 {
            let jitter = f64::from(k % 7) * 0.003;
            th.push((100.0 + jitter, jitter));
        }
        th.push((100.0, 0.5));
        let p = th.points();
        assert!(p.len() <= MAP_POINTS + 1, "{}", p.len());
        assert_eq!(p.first(), Some(&(0.0, 0.0)));
        assert_eq!(p.last(), Some(&(100.0, 0.5)));
        let travel: Vec<f64> = p.iter().map(|q| q.0).filter(|&x| x < 99.0).collect();
        assert!(
            travel.len() > 100,
            "the travel kept {} points",
            travel.len()
        );
        assert!(travel.windows(2).all(|w| w[1] - w[0] < 1.0));
    }
}
