//! The measures of relative pose the paper reports, standing on geometry alone: one
//! pair's errors, a method's summary (medians, shares under thresholds), the floors of
//! predictors that see no image, and the tables. Used by the network's evaluation and the
//! keypoint baseline alike.

use crate::geometry::{direction_error_deg, rotation_error_deg, translation_error};
use glam::{DQuat, DVec3};

/// The errors of one pair. A method that produced no estimate for a pair (the classical
/// baseline with too few matches) records `failed` and the worst case: 180 degrees, and
/// the translation error of predicting T = 0 (|T|) plus |T| (pointing backwards).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PairErrors {
    pub translation_m: f64,
    pub rotation_deg: f64,
    pub direction_deg: f64,
    pub failed: bool,
}

impl PairErrors {
    pub fn of(t_hat: DVec3, q_hat: DQuat, t: DVec3, q: DQuat) -> PairErrors {
        PairErrors {
            translation_m: translation_error(t_hat, t),
            rotation_deg: rotation_error_deg(q_hat, q),
            direction_deg: direction_error_deg(t_hat, t),
            failed: false,
        }
    }

    pub fn failure(t: DVec3) -> PairErrors {
        PairErrors { translation_m: 2.0 * t.length(), rotation_deg: 180.0, direction_deg: 180.0, failed: true }
    }
}

/// The thresholds of the cumulative shares reported in tables (the plots use many more).
pub const TRANSLATION_THRESHOLDS_M: [f64; 4] = [0.5, 1.0, 2.0, 5.0];
pub const ROTATION_THRESHOLDS_DEG: [f64; 4] = [2.0, 5.0, 10.0, 20.0];

/// One method's results on a set of pairs.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Summary {
    pub method: String,
    pub pairs: usize,
    pub failures: usize,
    pub median_translation_m: f64,
    pub median_rotation_deg: f64,
    pub median_direction_deg: f64,
    /// (threshold m, share of pairs with a translation error at most that).
    pub translation_under: Vec<(f64, f64)>,
    pub rotation_under: Vec<(f64, f64)>,
}

fn share_under(values: &[f64], threshold: f64) -> f64 {
    values.iter().filter(|&&v| v <= threshold).count() as f64 / values.len().max(1) as f64
}

impl Summary {
    pub fn of(method: &str, errors: &[PairErrors]) -> Summary {
        let t: Vec<f64> = errors.iter().map(|e| e.translation_m).collect();
        let r: Vec<f64> = errors.iter().map(|e| e.rotation_deg).collect();
        Summary {
            method: method.to_string(),
            pairs: errors.len(),
            failures: errors.iter().filter(|e| e.failed).count(),
            median_translation_m: median(t.clone()),
            median_rotation_deg: median(r.clone()),
            median_direction_deg: median(errors.iter().map(|e| e.direction_deg).collect()),
            translation_under: TRANSLATION_THRESHOLDS_M.iter().map(|&x| (x, share_under(&t, x))).collect(),
            rotation_under: ROTATION_THRESHOLDS_DEG.iter().map(|&x| (x, share_under(&r, x))).collect(),
        }
    }
}

/// The predictors that use no image, as one row, from the pairs' true relative poses:
/// T = 0 (translation error |T|; it has no direction, so the 90 degrees a random guess gets
/// on average is recorded) and the identity rotation.
pub fn floor_summary(relative_poses: impl IntoIterator<Item = (DVec3, DQuat)>) -> Summary {
    let errors: Vec<PairErrors> = relative_poses
        .into_iter()
        .map(|(t, q)| PairErrors { translation_m: t.length(), rotation_deg: rotation_error_deg(DQuat::IDENTITY, q), direction_deg: 90.0, failed: false })
        .collect();
    Summary::of("floor (T = 0, identity R)", &errors)
}

/// The median (NaN for none; the mean of the middle two for an even count).
pub fn median(mut v: Vec<f64>) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The column names of `table_row`.
pub fn table_header() -> String {
    format!("{:<34} {:>6} {:>9} {:>10} {:>10} {:>9}", "method", "pairs", "T (m)", "R (deg)", "dir (deg)", "failures")
}

/// A summary as one fixed-width row (medians; NaN shown as -).
pub fn table_row(s: &Summary) -> String {
    let f = |v: f64, p: usize| if v.is_nan() { "-".to_string() } else { format!("{v:.p$}") };
    format!(
        "{:<34} {:>6} {:>9} {:>10} {:>10} {:>9}",
        s.method,
        s.pairs,
        f(s.median_translation_m, 2),
        f(s.median_rotation_deg, 2),
        f(s.median_direction_deg, 1),
        s.failures
    )
}

/// The shares under the thresholds as a table (one row per method).
pub fn thresholds_table(rows: &[&Summary]) -> String {
    let mut out = format!("{:<34}", "share of pairs under");
    for t in TRANSLATION_THRESHOLDS_M {
        out += &format!(" {:>7}", format!("{t}m"));
    }
    for r in ROTATION_THRESHOLDS_DEG {
        out += &format!(" {:>7}", format!("{r}deg"));
    }
    out.push('\n');
    for s in rows {
        out += &format!("{:<34}", s.method);
        for (_, v) in s.translation_under.iter().chain(&s.rotation_under) {
            out += &format!(" {:>6.1}%", 100.0 * v);
        }
        out.push('\n');
    }
    out
}
