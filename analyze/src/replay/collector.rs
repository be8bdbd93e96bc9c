//! What the replay's observers emit, gathered per pair: the counts the
//! report scores with, the windowed statistics of `calibrate`, and the
//! series for drawing.

use std::collections::BTreeMap;

use super::{PairSeries, WindowStats};
use crate::detect::bounds::AlarmBounds;
use crate::fit::OpeningStats;
use crate::observer::{
    NoResidual, Observer, ObserverSink, PairSample, RobotId, Transition, Verdict,
};

/// One pair's counts of its samples.
#[derive(Clone, Default)]
pub(super) struct PairCounts {
    /// Samples monitored.
    pub(super) monitored: u64,
    /// The residuals of its opening: before its first verdict change.
    pub(super) opening: OpeningStats,
    /// The pair's verdict has changed: its opening is over.
    pub(super) changed: bool,
    /// Samples with each alarm rate outside its bounds, indexed
    /// `2 q + (0 for +, 1 for -)` (counted when bounds are in force).
    pub(super) outside: [u64; 8],
    /// The sign of the last nonzero residual per element, in the window.
    pub(super) last_signs: [i8; 4],
}

/// Everything an observer's detectors emit during a replay.
#[derive(Default)]
pub(super) struct Collector {
    pub(super) record_series: bool,
    /// The bounds in force for `A_hat+` and `A_hat-`.
    pub(super) bounds: Option<(AlarmBounds, AlarmBounds)>,
    /// Per pair, what is counted of its samples (one lookup per sample).
    pub(super) pairs: PairTable<PairCounts>,
    pub(super) window: Option<(f64, f64)>,
    /// Samples before a pair's statistics count.
    pub(super) settle: u64,
    pub(super) stats: WindowStats,
    pub(super) transitions: Vec<Transition>,
    pub(super) series: PairTable<PairSeries>,
    /// Per pair, the samples of the piece last taken: the next piece's
    /// columns are allocated that long at once, not grown sample by sample.
    pub(super) piece_len: PairTable<usize>,
    /// Samples in `series` since it was last taken.
    pub(super) buffered: usize,
    pub(super) no_residual: BTreeMap<NoResidual, u64>,
    /// Per subject, the observers holding it outside trusted now.
    pub(super) not_trusted: Vec<u32>,
    /// Residuals formed, over every pair.
    pub(super) residuals: u64,
    /// Residuals of a pair's opening kept (`fit::OPENING`; longer in a
    /// probe, which may replay up to two minutes).
    pub(super) opening_cap: usize,
    /// A probe's: per rule its observers also form residuals under
    /// ([`super::ReplayOptions::also_under`]), each pair's opening under it.
    /// A probe decides nothing, so every residual is of the opening.
    pub(super) beside: Vec<PairTable<OpeningStats>>,
}

/// Values per (observer, subject) pair, found by two indexings where a
/// map would walk its tree on every sample; iterated in the pairs' order,
/// as a `BTreeMap` of them would be.
pub(super) struct PairTable<T> {
    /// Per observer, per subject: the entry's index plus one (0: none).
    slots: Vec<Vec<u32>>,
    entries: Vec<((RobotId, RobotId), T)>,
    /// `entries` is in key order (entries are added in any order).
    sorted: bool,
}

impl<T> Default for PairTable<T> {
    fn default() -> Self {
        PairTable {
            slots: Vec::new(),
            entries: Vec::new(),
            sorted: true,
        }
    }
}

impl<T: Default> PairTable<T> {
    /// The pair's value, a default one added when it has none.
    pub(super) fn entry(&mut self, key: (RobotId, RobotId)) -> &mut T {
        self.entry_with(key, T::default)
    }
}

impl<T> PairTable<T> {
    /// The pair's value, `make`'s added when it has none.
    pub(super) fn entry_with(
        &mut self,
        (i, j): (RobotId, RobotId),
        make: impl FnOnce() -> T,
    ) -> &mut T {
        let (iu, ju) = (i as usize, j as usize);
        if self.slots.len() <= iu {
            self.slots.resize_with(iu + 1, Vec::new);
        }
        let row = &mut self.slots[iu];
        if row.len() <= ju {
            row.resize(ju + 1, 0);
        }
        let slot = match row[ju] {
            0 => {
                if let Some(((li, lj), _)) = self.entries.last() {
                    self.sorted &= (*li, *lj) < (i, j);
                }
                self.entries.push(((i, j), make()));
                row[ju] = self.entries.len() as u32;
                self.entries.len()
            }
            n => n as usize,
        };
        &mut self.entries[slot - 1].1
    }

    /// Asks for the pair's value to be loaded ([`crate::prefetch`]): its
    /// slot when `near` is false, and the value, found by the slot (asked
    /// for some records before), when it is true.
    pub(super) fn prefetch(&self, (i, j): (RobotId, RobotId), near: bool) {
        let Some(slot) = self
            .slots
            .get(i as usize)
            .and_then(|row| row.get(j as usize))
        else {
            return;
        };
        if !near {
            crate::prefetch::first_line_of(slot);
        } else if let Some((_, value)) = (*slot as usize)
            .checked_sub(1)
            .and_then(|k| self.entries.get(k))
        {
            crate::prefetch::lines_of(value);
        }
    }

    /// The pair's value, if it has one.
    pub(super) fn get(&self, (i, j): (RobotId, RobotId)) -> Option<&T> {
        let slot = *self.slots.get(i as usize)?.get(j as usize)?;
        (slot > 0).then(|| &self.entries[slot as usize - 1].1)
    }

    /// The pair's value, if it has one.
    pub(super) fn get_mut(&mut self, (i, j): (RobotId, RobotId)) -> Option<&mut T> {
        let slot = *self.slots.get(i as usize)?.get(j as usize)?;
        (slot > 0).then(|| &mut self.entries[slot as usize - 1].1)
    }

    /// Every pair and its value, in the pairs' order.
    pub(super) fn iter(&self) -> impl Iterator<Item = ((RobotId, RobotId), &T)> + '_ {
        let mut order: Vec<usize> = (0..self.entries.len()).collect();
        if !self.sorted {
            order.sort_unstable_by_key(|&k| self.entries[k].0);
        }
        order.into_iter().map(|k| {
            let (key, value) = &self.entries[k];
            (*key, value)
        })
    }

    /// Every value, in the pairs' order.
    pub(super) fn values(&self) -> impl Iterator<Item = &T> + '_ {
        self.iter().map(|(_, v)| v)
    }

    /// How many pairs have a value.
    pub(super) fn len(&self) -> usize {
        self.entries.len()
    }

    /// Every value, in the pairs' order, the table emptied.
    pub(super) fn into_values(mut self) -> Vec<T> {
        if !self.sorted {
            self.entries.sort_unstable_by_key(|(k, _)| *k);
        }
        self.entries.into_iter().map(|(_, v)| v).collect()
    }
}

impl Collector {
    /// The final verdict of every pair that was monitored or changed, as
    /// `observers` hold them.
    pub(super) fn final_verdicts(
        &self,
        observers: &[Observer],
    ) -> BTreeMap<(RobotId, RobotId), Verdict> {
        let mut verdicts = BTreeMap::new();
        let pairs = self.pairs.iter().map(|(k, _)| k);
        for (i, j) in pairs.chain(self.transitions.iter().map(|t| (t.observer, t.subject))) {
            verdicts.insert((i, j), observers[i as usize].verdict(j));
        }
        verdicts
    }

    /// Residuals per pair.
    pub(super) fn monitored(&self) -> BTreeMap<(RobotId, RobotId), u64> {
        self.pairs.iter().map(|(k, c)| (k, c.monitored)).collect()
    }

    /// Per pair, samples with each alarm rate outside its bounds (none
    /// without bounds).
    pub(super) fn outside_bounds(&self) -> BTreeMap<(RobotId, RobotId), [u64; 8]> {
        match self.bounds {
            Some(_) => self.pairs.iter().map(|(k, c)| (k, c.outside)).collect(),
            None => BTreeMap::new(),
        }
    }
}

impl ObserverSink for Collector {
    fn transition(&mut self, t: &Transition) {
        let j = t.subject as usize;
        if self.not_trusted.len() <= j {
            self.not_trusted.resize(j + 1, 0);
        }
        if let Some(c) = self.pairs.get_mut((t.observer, t.subject)) {
            c.changed = true;
        }
        if t.from == Verdict::Trusted && t.to != Verdict::Trusted {
            self.not_trusted[j] += 1;
        } else if t.from != Verdict::Trusted && t.to == Verdict::Trusted {
            self.not_trusted[j] = self.not_trusted[j].saturating_sub(1);
        }
        self.transitions.push(t.clone());
    }

    fn sample(&mut self, s: &PairSample) {
        self.residuals += 1;
        let counts = self.pairs.entry((s.observer, s.subject));
        counts.monitored += 1;
        if !counts.changed {
            let alarms = std::array::from_fn(|q| s.alarm_plus[q] || s.alarm_minus[q]);
            counts.opening.add(&s.residual, alarms, self.opening_cap);
        }
        let n = counts.monitored;
        if let Some((from, to)) = self.window {
            if s.stamp >= from && s.stamp <= to && n > self.settle {
                let st = &mut self.stats;
                for q in 0..4 {
                    for (k, (a, z)) in [
                        (s.a_plus[q], s.alarm_plus[q]),
                        (s.a_minus[q], s.alarm_minus[q]),
                    ]
                    .into_iter()
                    .enumerate()
                    {
                        let i = 2 * q + k;
                        st.samples[i] += 1;
                        st.alarms[i] += z as u64;
                        st.sum[i] += a;
                        st.sum_sq[i] += a * a;
                    }
                }
                for (q, last) in counts.last_signs.iter_mut().enumerate() {
                    let sign = if s.residual[q] > 0.0 {
                        1
                    } else if s.residual[q] < 0.0 {
                        -1
                    } else {
                        0
                    };
                    if st.abs_residual[q].len() < WindowStats::SPREAD_CAP {
                        st.abs_residual[q].push(s.residual[q].abs());
                    }
                    if sign != 0 {
                        st.sign_samples[q] += 1;
                        st.positive[q] += (sign > 0) as u64;
                        st.sign_switches[q] += (*last == -sign) as u64;
                        *last = sign;
                    }
                }
            }
        }
        if let Some((plus, minus)) = self.bounds {
            let out = &mut counts.outside;
            for q in 0..4 {
                out[2 * q] += !plus.contains(s.a_plus[q]) as u64;
                out[2 * q + 1] += !minus.contains(s.a_minus[q]) as u64;
            }
        }
        if !self.record_series {
            return;
        }
        let piece_len = &self.piece_len;
        let p = self.series.entry_with((s.observer, s.subject), || {
            let n = piece_len.get((s.observer, s.subject)).copied();
            PairSeries::with_capacity(s.observer, s.subject, n.unwrap_or(0))
        });
        p.t_s.push(s.stamp);
        self.buffered += 1;
        for q in 0..4 {
            p.a_plus[q].push(s.a_plus[q]);
            p.a_minus[q].push(s.a_minus[q]);
            p.s_plus[q].push(s.s_plus[q]);
            p.s_minus[q].push(s.s_minus[q]);
            p.residual[q].push(s.residual[q]);
        }
        p.switch_rate.push(s.switch_rate.unwrap_or(f64::NAN));
        p.verdict.push(s.verdict);
    }

    fn no_residual(&mut self, _observer: RobotId, _subject: RobotId, reason: NoResidual) {
        *self.no_residual.entry(reason).or_default() += 1;
    }

    fn sample_beside(
        &mut self,
        k: usize,
        pair: (RobotId, RobotId),
        residual: &[f64; 4],
        alarms: [bool; 4],
    ) {
        if let Some(table) = self.beside.get_mut(k) {
            table.entry(pair).add(residual, alarms, self.opening_cap);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::PairTable;

    #[test]
    fn a_pair_table_finds_each_pair_and_goes_in_the_pairs_order() {
        let mut t: PairTable<u32> = PairTable::default();
        let keys = [(3, 1), (0, 2), (3, 0), (0, 1), (12, 7), (1, 0)];
        for (n, &k) in keys.iter().enumerate() {
            *t.entry(k) += n as u32 + 1;
        }
        *t.entry((0, 2)) += 100;
        assert_eq!(t.get((0, 2)), Some(&102));
        assert_eq!(t.get((2, 0)), None, "an absent pair");
        assert_eq!(t.get((40, 40)), None, "past the table");
        assert!(t.get_mut((7, 12)).is_none());
        let mut sorted = keys.to_vec();
        sorted.sort();
        assert_eq!(t.iter().map(|(k, _)| k).collect::<Vec<_>>(), sorted);
        let values: Vec<u32> = t.values().copied().collect();
        assert_eq!(values, [4, 102, 6, 3, 1, 5]);
        assert_eq!(t.into_values(), values);
    }
}
