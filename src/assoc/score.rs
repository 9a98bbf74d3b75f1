//! Scoring an association against the true landmark ids (simulated worlds, or files whose ids were dropped).
//!
//! Each estimated landmark is labelled with the true landmark most of its sightings belong to, and each true
//! landmark has a *principal* estimated landmark, the one holding most of its sightings (ties: the lower
//! index). A sighting is given its true landmark when its landmark is labelled with its true id and is that
//! id's principal: so both a split (the duplicate's sightings) and a merge (the minority's sightings) count
//! against the fraction.

use crate::sighting::Sightings;
use serde::Serialize;
use std::collections::HashMap;

/// The association against the truth.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Score {
    /// Distinct true landmarks among the sightings.
    pub true_landmarks: usize,
    /// Sightings given their true landmark.
    pub correct: usize,
    /// `correct` over all sightings (0 to 1; 0 when there are none).
    pub correct_fraction: f64,
    /// Merges of the correspondence test that joined landmarks labelled with different true ids.
    pub false_merges: usize,
    /// Estimated landmarks holding sightings of more than one true landmark.
    pub mixed_landmarks: usize,
    /// Duplicates left at the end: estimated landmarks labelled with a true id whose principal is another
    /// landmark (merges that should have happened and did not).
    pub missed_merges: usize,
}

/// Counts of true ids per estimated landmark.
fn counts(sightings: &Sightings, assignment: &[usize], m: usize) -> Vec<HashMap<i64, usize>> {
    let mut c = vec![HashMap::new(); m];
    for (s, &j) in sightings.list.iter().zip(assignment) {
        if let (Some(id), true) = (s.truth, j < m) {
            *c[j].entry(id).or_insert(0) += 1;
        }
    }
    c
}

/// The majority true id of each estimated landmark (ties: the smaller id).
pub fn labels(sightings: &Sightings, assignment: &[usize], m: usize) -> Vec<Option<i64>> {
    counts(sightings, assignment, m)
        .iter()
        .map(|c| {
            c.iter()
                .max_by(|a, b| a.1.cmp(b.1).then(b.0.cmp(a.0)))
                .map(|(id, _)| *id)
        })
        .collect()
}

/// The label of each estimated landmark that is its label's principal ([`Score`]), `None` for the others.
pub fn principal_labels(sightings: &Sightings, assignment: &[usize], m: usize) -> Vec<Option<i64>> {
    let label = labels(sightings, assignment, m);
    let principal = principals(&counts(sightings, assignment, m));
    label
        .iter()
        .enumerate()
        .map(|(j, l)| l.filter(|id| principal.get(id).map(|p| p.1) == Some(j)))
        .collect()
}

/// The principal landmark of each true id (most of its sightings, then the lower index), with its count.
fn principals(c: &[HashMap<i64, usize>]) -> HashMap<i64, (usize, usize)> {
    let mut principal: HashMap<i64, (usize, usize)> = HashMap::new();
    for (j, cj) in c.iter().enumerate() {
        for (&id, &n) in cj {
            let e = principal.entry(id).or_insert((n, j));
            if n > e.0 {
                *e = (n, j);
            }
        }
    }
    principal
}

/// The score, when every sighting has a true id.
pub fn score(
    sightings: &Sightings,
    assignment: &[usize],
    m: usize,
    merged: &[(Option<i64>, Option<i64>)],
) -> Option<Score> {
    if !sightings.has_truth() {
        return None;
    }
    let c = counts(sightings, assignment, m);
    let label = labels(sightings, assignment, m);
    let principal = principals(&c);
    let mut correct = 0;
    for (s, &j) in sightings.list.iter().zip(assignment) {
        let id = s.truth.expect("checked");
        if j < m && label[j] == Some(id) && principal.get(&id).map(|p| p.1) == Some(j) {
            correct += 1;
        }
    }
    let missed_merges = label
        .iter()
        .enumerate()
        .filter(|(j, l)| l.is_some_and(|id| principal.get(&id).map(|p| p.1) != Some(*j)))
        .count();
    let n = sightings.list.len();
    Some(Score {
        true_landmarks: principal.len(),
        correct,
        correct_fraction: correct as f64 / n.max(1) as f64,
        false_merges: merged
            .iter()
            .filter(|(a, b)| a.is_some() && b.is_some() && a != b)
            .count(),
        mixed_landmarks: c.iter().filter(|cj| cj.len() > 1).count(),
        missed_merges,
    })
}
