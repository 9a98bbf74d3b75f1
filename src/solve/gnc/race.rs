//! `--robust auto`'s race between its two starts: what they share (work, ends, parking), the marks each
//! leaves per iteration, and the verdicts that give one up, all in work rather than seconds so that the
//! answer does not depend on the machine.

use super::RACE_WORK_LIMIT;

/// Where a racing start stood after an iteration: what [`verdict`] reads.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Mark {
    /// Iterations done.
    pub iterations: usize,
    /// Work done ([`Race`]).
    pub work: f64,
    /// The TLS objective at the estimate ([`super::tls_objective`]).
    pub objective: f64,
    /// The factors within their threshold there, hashed.
    pub(super) inliers: u64,
    /// Whether it was in the TLS schedule (μ growing).
    pub(super) scheduling: bool,
}

/// Why a start of `--robust auto` was given up.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum GiveUp {
    /// The other had finished with less than half its work and a lower TLS objective ([`Race`]).
    Lost,
    /// The other had ended first over the inliers this one had then: it was heading to the same answer.
    SameInliers,
    /// The other had ended first, lower, and this one's TLS schedule was closing the gap too slowly to
    /// close it in [`STALL_STEPS`] more steps.
    Stalled,
    /// Its factors within threshold were the other's at two marks in a row ([`agreement`]): both were
    /// in one basin, and the other went on alone.
    Agreed,
}

/// How many more steps of its TLS schedule a start behind the other's final objective is allowed, at
/// the mean rate of its last three, to catch up ([`GiveUp::Stalled`]). Measured: where a start caught up
/// in its schedule (Victoria Park's second chance, 20 372 → 17 472 against the other's 17 813), the
/// first three steps fell by more than the whole gap; where it did not (city10000 50 % seed 2, 110 528
/// against 87 437), they fell by 0.2 % of it each, for thirteen steps.
pub const STALL_STEPS: f64 = 20.0;

/// The first of a start's `marks` at or past the work `other` ended with (its TLS objective, work and
/// final inliers, hashed) at which it is given up: its inliers are those `other` ended with
/// ([`GiveUp::SameInliers`]), or its TLS schedule has stalled above `other`'s objective
/// ([`GiveUp::Stalled`]). The same however late it is learnt, so the answer does not depend on timing.
pub fn verdict(marks: &[Mark], other: (f64, f64, Option<u64>)) -> Option<(Mark, GiveUp)> {
    let (objective, work, inliers) = other;
    if !objective.is_finite() {
        return None;
    }
    (0..marks.len())
        .filter(|&i| marks[i].work >= work)
        .find_map(|i| {
            let m = marks[i];
            if inliers == Some(m.inliers) {
                return Some((m, GiveUp::SameInliers));
            }
            let recent = &marks[i.saturating_sub(3)..=i];
            let stalled = i >= 3
                && recent.iter().all(|m| m.scheduling)
                && (recent[0].objective - m.objective) / 3.0 * STALL_STEPS
                    < m.objective - objective;
            stalled.then_some((m, GiveUp::Stalled))
        })
}

/// The start that an [`agreement`] gives up: Geman-McClure's. Where the two agree, DCS gets there first
/// or at the same iteration (93 of the 96 corrupted files of seeds 1–18 whose starts agree) and lower
/// (all 96), so it goes on alone without waiting for the other start.
pub const AGREEING_START: usize = 0;

/// Where the marks of start [`AGREEING_START`] (`a`) and of the other (`b`) first agree: the first `i`
/// with `a[i]` and `a[i + 1]` over the same factors within threshold as `b[j]` and `b[j + 1]` for some
/// `j` (neither at index 0, the shared start), first by the work at which both second marks were done
/// (`i` then `j` on ties), among those done by `horizon`; the index of `a`'s second mark. One mark alike
/// is not enough: on M3500 with half its closures false, seed 13, the warm phases pass through one set
/// of inliers together and then part, DCS for a basin 1 700 higher; no two in a row in the 108 files of
/// seeds 1–18 ever parted.
pub fn agreement(a: &[Mark], b: &[Mark], horizon: f64) -> Option<usize> {
    let mut best: Option<(f64, usize)> = None;
    for i in 1..a.len().saturating_sub(1) {
        for j in 1..b.len().saturating_sub(1) {
            let work = a[i + 1].work.max(b[j + 1].work);
            if a[i].inliers == b[j].inliers
                && a[i + 1].inliers == b[j + 1].inliers
                && work <= horizon
                && best.is_none_or(|(w, _)| work < w)
            {
                best = Some((work, i + 1));
            }
        }
    }
    best.map(|(_, i)| i)
}

/// What `--robust auto`'s two starts share, to give up the one that has already lost, deterministically.
///
/// Work is counted in entries of the Cholesky factor per iteration (its fill: what makes a start with
/// many false edges in its pattern slow), not in seconds, so that the same input always gives the same
/// answer. Start `s` at work `W` is given up when the other finished with work below
/// `W / RACE_WORK_LIMIT` and a lower TLS objective than `s` has now. To know whether that holds, `s` waits
/// until the other has finished, has parked (`Race::park`) or has done at least `W / RACE_WORK_LIMIT`
/// itself; the waits cannot deadlock, as each asks for less than half of its own work. (Measured: giving
/// up at the other's work instead, or when the last step's rate could not close the gap, lost Victoria
/// Park's better basin in its second chance, TLS objective 17 813 against 15 996: the objective of a start
/// may rise for ten iterations and then fall by a fifth.)
#[derive(Debug, Default)]
pub struct Race {
    state: std::sync::Mutex<[Progress; 2]>,
    changed: std::sync::Condvar,
}

#[derive(Debug, Default, Clone)]
struct Progress {
    work: f64,
    /// TLS objective and work at the end (objective ∞ when the start failed).
    finished: Option<(f64, f64)>,
    /// The final inliers of a start that ended with frozen TLS weights, hashed ([`super::Gnc::final_inliers`]).
    inliers: Option<u64>,
    /// Waiting in [`Race::park`]: its work and objective stay as they are until the other finishes or
    /// parks too, so the other need not wait for it.
    parked: bool,
    /// Released from [`Race::park`] by the other start parking too: both go on, whenever it wakes (even
    /// after the other has finished).
    released: bool,
    /// Its marks so far ([`Race::agreed`]).
    marks: Vec<Mark>,
}

impl Race {
    fn lock(&self) -> std::sync::MutexGuard<'_, [Progress; 2]> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Start `start` (0 or 1) ended with TLS objective `objective` (∞ when it failed), and with `inliers`
    /// when its TLS weights were frozen at the end. Every start must end, or the other may wait for it:
    /// [`RaceEntry`] does this when dropped.
    pub fn finish(&self, start: usize, objective: f64, work: f64, inliers: Option<u64>) {
        let mut st = self.lock();
        if st[start].finished.is_none() {
            st[start].work = work;
            st[start].finished = Some((objective, work));
            st[start].inliers = inliers;
        }
        self.changed.notify_all();
    }

    /// Whether the other start has ended.
    pub fn other_finished(&self, start: usize) -> bool {
        self.lock()[1 - start].finished.is_some()
    }

    /// How the other start ended, if it has: its TLS objective, its work and its final inliers (hashed),
    /// when its weights were frozen at the end. Does not wait.
    pub(super) fn other_end(&self, start: usize) -> Option<(f64, f64, Option<u64>)> {
        let st = self.lock();
        let other = &st[1 - start];
        other
            .finished
            .map(|(objective, work)| (objective, work, other.inliers))
    }

    /// Start `start` has done `work` in all: the other's TLS objective if it finished with less than
    /// `work / RACE_WORK_LIMIT`.
    pub(super) fn beaten_by(&self, start: usize, work: f64) -> Option<f64> {
        let other = 1 - start;
        let limit = work / RACE_WORK_LIMIT;
        let mut st = self.lock();
        st[start].work = work;
        self.changed.notify_all();
        while st[other].finished.is_none() && st[other].work < limit && !st[other].parked {
            st = self.changed.wait(st).unwrap_or_else(|e| e.into_inner());
        }
        match st[other].finished {
            Some((objective, w)) if w < limit => Some(objective),
            _ => None,
        }
    }

    /// Record start `start`'s latest `mark`; for [`AGREEING_START`], the index of its mark at which its
    /// marks and the other's agree ([`agreement`]), among the marks both have done by then. Does not
    /// wait: a pair whose second marks are both done is found by whichever start records the later one,
    /// and none with less work can appear afterwards, so the pair found does not depend on timing. The
    /// other start is never given up so while this one runs: all its other verdicts need this one ended.
    pub(super) fn agreed(&self, start: usize, mark: Mark) -> Option<usize> {
        let mut st = self.lock();
        st[start].marks.push(mark);
        // An agreeing start at its end may be waiting for this mark ([`Race::agreed_at_end`]).
        self.changed.notify_all();
        if start != AGREEING_START {
            return None;
        }
        let other = &st[1 - start];
        let horizon = if other.finished.is_some() {
            f64::INFINITY
        } else {
            other.marks.last().map_or(0.0, |m| m.work)
        };
        agreement(&st[start].marks, &other.marks, mark.work.min(horizon))
    }

    /// At the end of start `start`'s run (work `work` in all, not given up): for [`AGREEING_START`], the
    /// index of its mark at which its marks and the other's agree ([`agreement`]) among the pairs done by
    /// `work`, once the other has done that much too (or has finished or parked). A pair that the other
    /// completes after this start's last mark would have given this start up had the other been quicker,
    /// and a start that ends instead changes what the other makes of it ([`GiveUp::SameInliers`]); so it
    /// is given up here, whatever the timing. (Before, city10000 with half its closures false, seed 55,
    /// took 158 or 159 iterations from one run to the next; DESIGN 60.) The wait cannot deadlock: the other waits
    /// for this start only while this one has done less than half the other's work
    /// ([`Race::beaten_by`]), and this one only while the other has done less than this one.
    pub(super) fn agreed_at_end(&self, start: usize, work: f64) -> Option<usize> {
        if start != AGREEING_START {
            return None;
        }
        let other = 1 - start;
        let mut st = self.lock();
        st[start].work = work;
        self.changed.notify_all();
        while st[other].finished.is_none()
            && !st[other].parked
            && st[other].marks.last().map_or(0.0, |m| m.work) < work
        {
            st = self.changed.wait(st).unwrap_or_else(|e| e.into_inner());
        }
        agreement(&st[start].marks, &st[other].marks, work)
    }

    /// Start `start`'s warm phase ended too far from any basin for TLS (more than half of the
    /// outlier-prone factors beyond their threshold), and what comes next, GNC from the convex end, weighs
    /// every false edge at first: on a large graph one such factorization costs seconds (city10000 with
    /// 50 % false closures: 6.9·10⁷ factor entries against 1.5·10⁶). So it waits for the other start:
    /// the other's final objective and work when the other finished, `None` (go on) when the other also
    /// had to park. Both released in one step, so the outcome does not depend on timing: the first to
    /// park learns it was released even when it wakes only after the other has finished.
    pub(super) fn park(&self, start: usize, work: f64) -> Option<(f64, f64)> {
        let other = 1 - start;
        let mut st = self.lock();
        st[start].work = work;
        if st[other].parked {
            st[other].parked = false;
            st[other].released = true;
            self.changed.notify_all();
            return None;
        }
        st[start].parked = true;
        self.changed.notify_all();
        while st[start].parked && st[other].finished.is_none() {
            st = self.changed.wait(st).unwrap_or_else(|e| e.into_inner());
        }
        st[start].parked = false;
        if std::mem::take(&mut st[start].released) {
            return None;
        }
        st[other].finished
    }
}

/// A start's place in a [`Race`]; marks it finished (as failed, unless [`Race::finish`] came first) when
/// dropped, so that an error or a panic never leaves the other start waiting.
pub struct RaceEntry<'a> {
    /// The race both starts share.
    pub race: &'a Race,
    /// Which start this is: 0 or 1.
    pub start: usize,
}

impl Drop for RaceEntry<'_> {
    fn drop(&mut self) {
        let work = self.race.lock()[self.start].work;
        self.race.finish(self.start, f64::INFINITY, work, None);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_parked_start_learns_the_others_final_objective() {
        let race = Race::default();
        let got = std::thread::scope(|scope| {
            let parked = scope.spawn(|| race.park(0, 10.0));
            // The other runs on, never waiting for the parked start, however far ahead it gets.
            assert_eq!(race.beaten_by(1, 1e9), None);
            race.finish(1, 42.0, 1e9, None);
            parked.join().unwrap()
        });
        assert_eq!(got, Some((42.0, 1e9)));
    }

    #[test]
    fn two_parked_starts_both_go_on() {
        let race = Race::default();
        let (a, b) = std::thread::scope(|scope| {
            let a = scope.spawn(|| race.park(0, 5.0));
            let b = race.park(1, 7.0);
            (a.join().unwrap(), b)
        });
        assert_eq!((a, b), (None, None));
        // Released, neither counts as parked: the next wait is for the other's work again.
        let st = race.lock();
        assert!(!st[0].parked && !st[1].parked);
    }

    #[test]
    fn a_start_released_by_the_other_parking_learns_so_after_the_other_has_finished() {
        let race = Race::default();
        // The first start is waiting in `park`; the second parks too, releasing it, and finishes
        // before the first wakes.
        race.lock()[0].parked = true;
        assert_eq!(race.park(1, 3.0), None);
        race.finish(1, f64::INFINITY, 3.0, None);
        {
            let st = race.lock();
            assert!(!st[0].parked && st[0].released);
        }
        // The first start's wait then ends on the other's finish, and still says: released, go on.
        assert_eq!(race.park(0, 1.0), None);
        assert!(!race.lock()[0].released);
    }

    #[test]
    fn a_start_is_given_up_only_past_twice_the_others_work() {
        let race = Race::default();
        race.finish(1, 3.0, 0.0, None);
        // The other finished at work 0 < any limit: its objective is returned at once.
        assert_eq!(race.beaten_by(0, 1.0), Some(3.0));
        let race = Race::default();
        {
            let mut st = race.lock();
            st[1].work = 10.0;
            st[1].finished = Some((3.0, 10.0));
        }
        assert_eq!(race.beaten_by(0, 19.0), None);
        assert_eq!(race.beaten_by(0, 21.0), Some(3.0));
    }

    #[test]
    fn a_start_is_given_up_at_its_first_mark_past_the_others_work_that_repeats_it_or_stalls() {
        let mark = |work: f64, objective, inliers, scheduling| Mark {
            iterations: work as usize,
            work,
            objective,
            inliers,
            scheduling,
        };
        let marks = [
            mark(1.0, 50.0, 7, false),
            mark(2.0, 40.0, 9, false),
            mark(3.0, 30.0, 7, false),
            mark(4.0, 29.0, 7, true),
        ];
        // Not ended, failed: no verdict.
        assert_eq!(verdict(&marks, (f64::INFINITY, 1.0, Some(7))), None);
        // Ended at work 1.5 over inliers 7: the first mark at or past 1.5 with them is the third.
        assert_eq!(
            verdict(&marks, (5.0, 1.5, Some(7))),
            Some((marks[2], GiveUp::SameInliers))
        );
        // Past every mark, or over other inliers, or without frozen weights: not given up (yet).
        assert_eq!(verdict(&marks, (5.0, 4.5, Some(7))), None);
        assert_eq!(verdict(&marks, (5.0, 1.0, Some(8))), None);
        assert_eq!(verdict(&marks, (5.0, 1.0, None)), None);
        // A schedule creeping down by 0.1 a step, 20 above the other's end: stalled at its fourth step.
        let creeping: Vec<Mark> = (0..6)
            .map(|i| mark(i as f64, 30.0 - 0.1 * i as f64, 1, i >= 1))
            .collect();
        assert_eq!(
            verdict(&creeping, (10.0, 0.0, Some(7))),
            Some((creeping[4], GiveUp::Stalled))
        );
        // The same steps 1 above the other's end could close the gap: not stalled.
        assert_eq!(verdict(&creeping, (28.5, 0.0, Some(7))), None);
    }

    /// A mark at `work` over the inliers hashed as `inliers`.
    fn mark(work: f64, inliers: u64) -> Mark {
        Mark {
            iterations: work as usize,
            work,
            objective: 0.0,
            inliers,
            scheduling: false,
        }
    }

    #[test]
    fn two_starts_agree_at_the_first_two_marks_in_a_row_over_the_same_inliers() {
        let gm = [
            mark(0.0, 1),
            mark(1.0, 2),
            mark(2.0, 5),
            mark(3.0, 6),
            mark(4.0, 7),
        ];
        // DCS passes through GM's inliers 2 alone (not two in a row), then 6 and 7.
        let dcs = [
            mark(0.0, 1),
            mark(1.5, 2),
            mark(2.5, 3),
            mark(3.5, 6),
            mark(4.5, 7),
        ];
        // The shared start (index 0) never counts; 6 then 7 is the pair, GM's second mark index 4,
        // known once both second marks are done (work 4.5).
        assert_eq!(agreement(&gm, &dcs, f64::INFINITY), Some(4));
        assert_eq!(agreement(&gm, &dcs, 4.5), Some(4));
        assert_eq!(agreement(&gm, &dcs, 4.4), None);
        // One mark alike, then apart: no agreement.
        let parting = [mark(0.0, 1), mark(1.5, 6), mark(2.5, 8)];
        assert_eq!(agreement(&gm, &parting, f64::INFINITY), None);

        // Through the race: DCS (start 1) records its marks, GM learns of the pair at its own mark.
        let race = Race::default();
        for m in &dcs[..4] {
            assert_eq!(race.agreed(1, *m), None);
        }
        for m in &gm[..4] {
            assert_eq!(race.agreed(AGREEING_START, *m), None);
        }
        // GM's fifth mark: DCS is still running and has done work 3.5 only, so the pair is not known.
        assert_eq!(race.agreed(AGREEING_START, gm[4]), None);
        // Once DCS's mark of the pair is in, or DCS has finished, GM's next look finds it.
        assert_eq!(race.agreed(1, dcs[4]), None);
        {
            let st = race.lock();
            assert_eq!(agreement(&st[0].marks, &st[1].marks, 4.5), Some(4));
        }
        race.finish(1, 1.0, 4.5, None);
        assert_eq!(race.agreed(AGREEING_START, mark(5.0, 7)), Some(4));
    }

    #[test]
    fn an_agreeing_start_at_its_end_waits_for_the_other_to_complete_the_pair() {
        let race = Race::default();
        // GM's marks 6 then 7; DCS has only reached 6 when GM ends at work 4.2.
        for m in [mark(0.0, 1), mark(1.0, 2), mark(3.0, 6), mark(4.0, 7)] {
            assert_eq!(race.agreed(AGREEING_START, m), None);
        }
        for m in [mark(0.0, 1), mark(2.0, 3), mark(3.5, 6)] {
            assert_eq!(race.agreed(1, m), None);
        }
        let at_end = std::thread::scope(|scope| {
            let gm = scope.spawn(|| race.agreed_at_end(AGREEING_START, 4.2));
            // DCS's next mark completes the pair (work 4.1, before GM's end): GM, waiting, is given up
            // at its mark 3, as it would have been had DCS been quicker.
            race.agreed(1, mark(4.1, 7));
            // A later mark lets GM's wait end whichever order the two threads ran in.
            race.agreed(1, mark(5.0, 8));
            gm.join().unwrap()
        });
        assert_eq!(at_end, Some(3));
        // A pair completed only after GM's end does not give it up; nor does anything give up the
        // other start.
        let race = Race::default();
        for m in [mark(0.0, 1), mark(1.0, 6), mark(2.0, 7)] {
            race.agreed(AGREEING_START, m);
        }
        for m in [mark(0.0, 1), mark(1.5, 6), mark(3.0, 7)] {
            race.agreed(1, m);
        }
        assert_eq!(race.agreed_at_end(AGREEING_START, 2.5), None);
        assert_eq!(race.agreed_at_end(1, 9.0), None);
    }
}
