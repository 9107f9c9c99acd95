//! The defaults `train` takes from its configs, as the tables `train --help` prints: built
//! from `TrainConfig::full` and `TrainConfig::quick` themselves, so the help cannot drift
//! from what a run is given.

use super::config::{SceneSize, TrainConfig, REFERENCE_BASELINE_M};
use crate::nn::googlenet::{LossWeights, Variant, ALL_VARIANTS};
use crate::nn::model::Init;
use crate::nn::optim::OptimizerKind;
use std::path::Path;

/// One config family: its column heading, and the config for a variant.
struct Family {
    heading: &'static str,
    /// The unit of its step counts: the authors' settings are in epochs (the steps follow
    /// from the scene's pair count), the quick configs in steps.
    unit: &'static str,
    config: fn(Variant) -> TrainConfig,
}

const FAMILIES: [Family; 3] = [
    Family { heading: "authors' (--scene)", unit: " epochs", config: |v| TrainConfig::full(v, Path::new(""), 0) },
    Family { heading: "--quick, CPU adapter", unit: "", config: |v| TrainConfig::quick_for_scene(v, Path::new(""), true, SceneSize { train_pairs: 0, median_baseline_m: REFERENCE_BASELINE_M }) },
    Family { heading: "--quick, GPU", unit: "", config: |v| TrainConfig::quick_for_scene(v, Path::new(""), false, SceneSize { train_pairs: 0, median_baseline_m: REFERENCE_BASELINE_M }) },
];

/// A number as a person writes it: 1e-5, 0.03, 100.
fn num(v: f64) -> String {
    // Through f32's shortest form when the value came from one (1e-5 and 0.3, not
    // 9.99999974e-6 and 0.30000001).
    let from_f32 = (v as f32) as f64 == v;
    match (v != 0.0 && !(1e-3..1e5).contains(&v.abs()), from_f32) {
        (true, true) => format!("{:e}", v as f32),
        (true, false) => format!("{v:e}"),
        (false, true) => format!("{}", v as f32),
        (false, false) => format!("{v}"),
    }
}

fn on_off(b: bool) -> String {
    (if b { "on" } else { "off" }).to_string()
}

/// A setting's value in a config, step counts written with the family's unit.
type Setting = fn(&TrainConfig, &str) -> String;

/// The rows of the settings table: an option's name and its value.
fn settings() -> Vec<(&'static str, Setting)> {
    vec![
        ("--steps", |c, u| match &c.length {
            Some(l) => format!("{} passes, at least {}", l.passes, l.min_steps),
            None => format!("{}{u}", c.steps),
        }),
        ("--time-budget", |c, _| match c.length.as_ref().and_then(|l| l.budget_s) {
            Some(b) => format!("{} min", b / 60.0),
            None => "none".into(),
        }),
        ("--batch", |c, _| c.batch.to_string()),
        ("--optimizer", |c, _| match c.optimizer.kind {
            OptimizerKind::Sgd { momentum, nesterov } => format!("{} (--momentum {})", if nesterov { "nesterov" } else { "sgd" }, num(momentum as f64)),
            OptimizerKind::Adam { .. } => "adam".into(),
        }),
        ("--lr", |c, _| num(c.optimizer.schedule.base as f64)),
        ("--lr-gamma", |c, _| num(c.optimizer.schedule.gamma as f64)),
        ("--lr-every", |c, u| match c.optimizer.schedule.every {
            0 => "0 (constant)".into(),
            every => format!("{every}{u}"),
        }),
        ("--weight-decay", |c, _| num(c.optimizer.weight_decay as f64)),
        ("--xyz-decay", |c, _| on_off(c.optimizer.xyz_decay)),
        ("--input", |c, _| c.model.input.to_string()),
        ("--width", |c, _| num(c.model.width)),
        ("--short-side", |c, _| c.short_side.to_string()),
        ("--random-crops", |c, _| on_off(c.random_crops)),
        ("--crop-rotation", |c, _| on_off(c.crop_rotation)),
        ("--mirror", |c, _| on_off(c.mirror)),
        ("--dropout", |c, _| on_off(c.model.dropout)),
        ("--init-scheme", |c, _| match c.init {
            Init::Xavier => "xavier".into(),
            Init::He => "he".into(),
        }),
        ("--validate-every", |c, u| format!("{}{u}", c.validate_every)),
        ("--validation-pairs", |c, _| match c.validation_pairs {
            0 => "0 (all)".into(),
            n => n.to_string(),
        }),
        ("--checkpoint-every", |c, u| format!("{}{u}", c.checkpoint_every)),
        ("--test-checkpoint", |c, _| c.test_checkpoint.name().into()),
    ]
}

/// One family's value of a setting over the variants: the common one, and the variants
/// that differ in brackets ("1e-5 (RPNetFC 1e-3)").
fn cell(family: &Family, value: Setting) -> String {
    let values: Vec<(Variant, String)> = ALL_VARIANTS.iter().map(|&v| (v, value(&(family.config)(v), family.unit))).collect();
    let count = |s: &String| values.iter().filter(|(_, o)| o == s).count();
    // The most common value; on a tie the first variant's (the paper's order).
    let common = values.iter().map(|(_, s)| s).fold(&values[0].1, |best, s| if count(s) > count(best) { s } else { best }).clone();
    let others: Vec<String> = values.iter().filter(|(_, s)| *s != common).map(|(v, s)| format!("{} {s}", v.paper_name())).collect();
    if others.is_empty() {
        common
    } else {
        format!("{common} ({})", others.join(", "))
    }
}

/// Rows of text columns, each padded to its widest cell, two spaces apart.
pub fn columns(rows: &[Vec<String>]) -> String {
    let widths: Vec<usize> = (0..rows[0].len()).map(|i| rows.iter().map(|r| r[i].chars().count()).max().unwrap_or(0)).collect();
    rows.iter()
        .map(|r| {
            let line: Vec<String> = r.iter().zip(&widths).map(|(s, w)| format!("{s:<w$}")).collect();
            format!("  {}\n", line.join("  ").trim_end())
        })
        .collect()
}

fn weights(w: &LossWeights) -> Vec<String> {
    [w.rel_t, w.rel_q, w.abs_t, w.abs_q, w.aux].iter().map(|&x| num(x as f64)).collect()
}

/// The two tables: each setting's default per config (the variants that differ named in
/// brackets), then the loss weights per variant and config.
pub fn defaults_table() -> String {
    let mut rows = vec![std::iter::once("option".to_string()).chain(FAMILIES.iter().map(|f| f.heading.to_string())).collect::<Vec<_>>()];
    for (option, value) in settings() {
        rows.push(std::iter::once(option.to_string()).chain(FAMILIES.iter().map(|f| cell(f, value))).collect());
    }
    let mut out = String::from(
        "Defaults by config (the authors' step counts are epochs of the scene's training pairs; with --steps or --epochs \
         the decays and validations keep their share of the run; the built-in job, `train` without --scene, takes the quick \
         config's 1500 steps):\n\n",
    );
    out += &columns(&rows);

    // The loss weights: per variant, a quick config's line only where it differs.
    let mut rows = vec![["variant, config", "--rel-t", "--rel-q", "--abs-t", "--abs-q", "--aux-weight"].map(String::from).to_vec()];
    for v in ALL_VARIANTS {
        let mut seen: Vec<(Vec<String>, Vec<&str>)> = Vec::new();
        for f in &FAMILIES {
            let w = weights(&(f.config)(v).model.weights);
            match seen.iter_mut().find(|(sw, _)| *sw == w) {
                Some((_, names)) => names.push(f.heading),
                None => seen.push((w, vec![f.heading])),
            }
        }
        for (i, (w, names)) in seen.iter().enumerate() {
            // Both quick configs alike: "--quick".
            let names = if names.len() == 2 && names.iter().all(|n| n.starts_with("--quick")) { "--quick".to_string() } else { names.join(", ") };
            let label = if i == 0 { v.paper_name().to_string() } else { format!("{}, {names}", v.paper_name()) };
            rows.push(std::iter::once(label).chain(w.iter().cloned()).collect());
        }
    }
    out += "\nLoss weights (--beta sets --rel-q, or PoseNet's --abs-q, to beta times the translation's weight):\n\n";
    out += &columns(&rows);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row<'a>(table: &'a str, option: &str) -> Vec<&'a str> {
        let line = table.lines().find(|l| l.split("  ").find(|s| !s.is_empty()) == Some(option)).unwrap_or_else(|| panic!("no row {option} in\n{table}"));
        line.split("  ").map(str::trim).filter(|s| !s.is_empty()).collect()
    }

    /// The table reads the configs: a value differing by variant names the variant, step
    /// counts carry their unit, and a quick config's loss weights get a line where they
    /// differ from the authors'.
    #[test]
    fn the_table_shows_each_configs_values() {
        let table = defaults_table();
        let full = TrainConfig::full(Variant::RpNet, Path::new(""), 0);
        let fc = TrainConfig::full(Variant::RpNetFc, Path::new(""), 0);
        let quick = TrainConfig::quick_for_scene(Variant::RpNet, Path::new(""), true, SceneSize { train_pairs: 0, median_baseline_m: REFERENCE_BASELINE_M });
        assert_ne!(full.optimizer.schedule.base, fc.optimizer.schedule.base, "the test expects RPNetFC's lr to differ");
        assert_eq!(row(&table, "--lr")[1], format!("{} (RPNetFC {})", num(full.optimizer.schedule.base as f64), num(fc.optimizer.schedule.base as f64)));
        assert_eq!(row(&table, "--steps")[1], format!("{} epochs", full.steps));
        assert_eq!(row(&table, "--steps")[2], format!("{} passes, at least {}", super::super::config::QUICK_PASSES, quick.steps));
        assert_eq!(row(&table, "--steps")[3], format!("{} passes, at least 3000", super::super::config::QUICK_PASSES));
        assert_eq!(row(&table, "--time-budget")[1..], ["none", "25 min", "none"]);
        assert_eq!(row(&table, "--lr-every")[2], quick.optimizer.schedule.every.to_string());
        assert_eq!(row(&table, "--input")[3], TrainConfig::quick_for_scene(Variant::RpNet, Path::new(""), false, SceneSize { train_pairs: 0, median_baseline_m: REFERENCE_BASELINE_M }).model.input.to_string());
        assert_eq!(row(&table, "--crop-rotation")[1..], ["off", &on_off(quick.crop_rotation), "off"]);
        assert_eq!(row(&table, "RPNet")[1..], weights(&full.model.weights)[..]);
        let quick_line = table.lines().find(|l| l.trim_start().starts_with("RPNet, --quick")).expect("a line for RPNet's quick weights");
        assert!(quick_line.contains(&num(quick.model.weights.rel_q as f64)), "{quick_line}");
        // PoseNet's quick weights are the authors': no second line.
        assert!(!table.contains("PoseNet, --quick"), "{table}");
        assert_eq!(num(1e-5f32 as f64), "1e-5");
        assert_eq!(num(1e-5), "1e-5");
        assert_eq!(num(0.3f32 as f64), "0.3");
        assert_eq!(num(0.125), "0.125");
    }
}
