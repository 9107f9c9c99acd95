//! Results split into subsets of the pairs: by the pair's kind (what makes it hard for
//! keypoints, from a synthetic scene's `pair_kinds.txt`) and by whether the keypoint
//! baseline worked on it. This is the paper's question asked of every pair: does the
//! network hold up where keypoints fail?

use crate::metrics::{PairErrors, Summary};
use super::report::Evaluation;
use crate::data::synth::kinds::{PairKind, ALL_KINDS};
use std::collections::HashMap;
use std::fmt::Write as _;

/// A keypoint estimate "worked" when it found a pose whose rotation is within this of the
/// truth (a wrong pose from wrong matches is as much a failure as none).
pub const KEYPOINTS_WORK_DEG: f64 = 10.0;

/// One subset of the pairs and each method's summary on it.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Subset {
    pub name: String,
    pub pairs: usize,
    /// Per method (in the order given), and the no-image floor last.
    pub summaries: Vec<Summary>,
}

#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Split {
    /// By pair kind (empty when the scene has no kinds file).
    pub by_kind: Vec<Subset>,
    /// By whether `reference` worked on the pair (see KEYPOINTS_WORK_DEG).
    pub by_keypoints: Vec<Subset>,
    /// The keypoint evaluation the second split is by.
    pub reference: Option<String>,
}

fn subset(name: String, evals: &[&Evaluation], keep: &[bool]) -> Option<Subset> {
    let pairs = keep.iter().filter(|k| **k).count();
    if pairs == 0 {
        return None;
    }
    let pick = |errors: Vec<PairErrors>| errors.into_iter().zip(keep).filter(|(_, k)| **k).map(|(e, _)| e).collect::<Vec<_>>();
    let mut summaries: Vec<Summary> = evals.iter().map(|e| Summary::of(&e.method, &pick(e.errors()))).collect();
    if let Some(first) = evals.first() {
        let floor: Vec<PairErrors> = pick(first.floor_errors());
        summaries.push(Summary::of(&first.floor.method, &floor));
    }
    Some(Subset { name, pairs, summaries })
}

/// Splits evaluations of the same pairs (in the same order). `kinds`: the scene's pair
/// kinds; `reference`: the keypoint evaluation whose success splits the pairs.
pub fn split(evals: &[&Evaluation], kinds: Option<&HashMap<(String, String), PairKind>>, reference: Option<&Evaluation>) -> Split {
    let Some(first) = evals.first() else {
        return Split { by_kind: Vec::new(), by_keypoints: Vec::new(), reference: None };
    };
    let by_kind = kinds
        .map(|kinds| {
            ALL_KINDS
                .iter()
                .filter_map(|&k| {
                    let keep: Vec<bool> = first.pairs.iter().map(|p| kinds.get(&(p.image_a.clone(), p.image_b.clone())) == Some(&k)).collect();
                    subset(k.name().to_string(), evals, &keep)
                })
                .collect()
        })
        .unwrap_or_default();
    let by_keypoints = reference
        .map(|r| {
            let worked: Vec<bool> = r.pairs.iter().map(|p| !p.errors.failed && p.errors.rotation_deg <= KEYPOINTS_WORK_DEG).collect();
            let failed: Vec<bool> = worked.iter().map(|w| !w).collect();
            [(format!("{} worked", r.method), worked), (format!("{} failed", r.method), failed)]
                .into_iter()
                .filter_map(|(name, keep)| subset(name, evals, &keep))
                .collect()
        })
        .unwrap_or_default();
    Split { by_kind, by_keypoints, reference: reference.map(|r| r.method.clone()) }
}

/// Medians of one subset table: a row per subset, T (m) / R (deg) per method.
fn table(title: &str, subsets: &[Subset]) -> String {
    let Some(first) = subsets.first() else { return String::new() };
    let mut out = format!("{title}\n{:<28} {:>6}", "", "pairs");
    for s in &first.summaries {
        let _ = write!(out, " {:>20}", short(&s.method));
    }
    out.push('\n');
    for sub in subsets {
        let _ = write!(out, "{:<28} {:>6}", sub.name, sub.pairs);
        for s in &sub.summaries {
            let _ = write!(out, " {:>20}", format!("{:.2} / {:.2}", s.median_translation_m, s.median_rotation_deg));
        }
        out.push('\n');
    }
    out
}

/// A method's name without its parenthesised detail, to fit a column.
fn short(method: &str) -> String {
    method.split(" (").next().unwrap_or(method).chars().take(20).collect()
}

impl Split {
    /// Both tables as text (medians T m / R deg).
    pub fn tables(&self) -> String {
        let mut out = String::new();
        if !self.by_kind.is_empty() {
            out += &table("medians by pair kind (T m / R deg)", &self.by_kind);
            out.push('\n');
        }
        if !self.by_keypoints.is_empty() {
            out += &table(
                &format!("medians by whether the keypoint baseline worked (a pose within {KEYPOINTS_WORK_DEG} deg of the true rotation; T m / R deg)"),
                &self.by_keypoints,
            );
        }
        out
    }

    /// The first method's medians (T m, R deg) on the pairs where the keypoints failed.
    pub fn median_where_keypoints_failed(&self) -> Option<(f64, f64)> {
        let failed = self.by_keypoints.iter().find(|s| s.name.ends_with(" failed"))?;
        let s = failed.summaries.first()?;
        Some((s.median_translation_m, s.median_rotation_deg))
    }
}

/// The median of a method's rotation errors on one subset, for tests and reports.
pub fn median_rotation(s: &Subset, method: usize) -> f64 {
    s.summaries.get(method).map_or(f64::NAN, |m| m.median_rotation_deg)
}


#[cfg(test)]
mod tests {
    use super::*;
    use crate::data::pairs::PairRecord;
    use crate::geometry::Pose;
    use glam::{DQuat, DVec3};

    fn pair(i: usize) -> PairRecord {
        let a = Pose::new(DVec3::ZERO, DQuat::IDENTITY);
        let b = Pose::new(DVec3::new(1.0 + i as f64, 0.0, 0.0), DQuat::from_rotation_y((5.0 + i as f64).to_radians()));
        PairRecord { image_a: format!("seq1/frame{i:05}.png"), pose_a: a, image_b: format!("seq1/frame{:05}.png", i + 10), pose_b: b, source: None }
    }

    fn eval(method: &str, pairs: &[PairRecord], rotation: impl Fn(usize) -> f64) -> Evaluation {
        let errors: Vec<PairErrors> = (0..pairs.len()).map(|i| PairErrors { translation_m: 0.1 * i as f64, rotation_deg: rotation(i), direction_deg: 1.0, failed: false }).collect();
        Evaluation::new(method, "scene", "test", "test", pairs, &errors)
    }

    /// Six pairs, the first three easy and the rest textureless; the keypoints work on the
    /// easy ones only. Each subset's medians are those of its own pairs.
    #[test]
    fn subsets_hold_their_own_pairs_medians() {
        let pairs: Vec<PairRecord> = (0..6).map(pair).collect();
        let network = eval("RPNet", &pairs, |i| 1.0 + i as f64);
        let keypoints = eval("SURFFull (classical)", &pairs, |i| if i < 3 { 0.5 } else { 90.0 });
        let kinds: HashMap<(String, String), PairKind> =
            pairs.iter().enumerate().map(|(i, p)| ((p.image_a.clone(), p.image_b.clone()), if i < 3 { PairKind::Easy } else { PairKind::Textureless })).collect();
        let s = split(&[&network, &keypoints], Some(&kinds), Some(&keypoints));
        let names: Vec<&str> = s.by_kind.iter().map(|k| k.name.as_str()).collect();
        assert_eq!(names, ["easy", "textureless"]);
        assert_eq!((s.by_kind[0].pairs, s.by_kind[1].pairs), (3, 3));
        // RPNet: rotations 1, 2, 3 on the easy pairs, 4, 5, 6 on the others.
        assert_eq!((median_rotation(&s.by_kind[0], 0), median_rotation(&s.by_kind[1], 0)), (2.0, 5.0));
        // The floor (last column): the true rotations, 5 + i degrees.
        assert!((median_rotation(&s.by_kind[1], 2) - 9.0).abs() < 1e-9);
        assert_eq!(s.by_keypoints[0].name, "SURFFull (classical) worked");
        assert_eq!(s.by_keypoints[1].pairs, 3);
        assert_eq!(s.median_where_keypoints_failed().map(|m| m.1), Some(5.0));
        let text = s.tables();
        assert!(text.contains("medians by pair kind") && text.contains("textureless") && text.contains("SURFFull (classical) failed"), "{text}");
    }
}
