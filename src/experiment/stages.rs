//! Where a job's time went: its stages in order, each with its wall time, printed as one
//! line and kept as `times.json` in the run folder, so a job that runs long says which stage
//! was slow (the built-in job's 10 minutes are its render, the kernels' first compile, the
//! training, the evaluation and the keypoint rows).

use super::progress::duration;
use crate::error::Result;
use std::path::Path;
use std::time::{Duration, Instant};

#[derive(Debug)]
pub struct Stages {
    started: Instant,
    mark: Instant,
    done: Vec<Stage>,
}

#[derive(Debug, Clone, PartialEq)]
pub struct Stage {
    pub name: String,
    pub seconds: f64,
    /// Parts of it timed where they ran (the training's first step, which compiles the
    /// kernels on a new machine).
    pub parts: Vec<(String, f64)>,
}

impl Stages {
    /// Timing from now.
    pub fn start() -> Stages {
        Self::since(Instant::now())
    }

    /// Timing from `started` (the job's start, before its first stage began).
    pub fn since(started: Instant) -> Stages {
        Stages { started, mark: started, done: Vec::new() }
    }

    /// The stage that ended now, named `name`: the time since the last one ended.
    pub fn end(&mut self, name: &str) {
        let now = Instant::now();
        self.done.push(Stage { name: name.to_string(), seconds: (now - self.mark).as_secs_f64(), parts: Vec::new() });
        self.mark = now;
    }

    /// A part of the stage that ended last, timed where it ran.
    pub fn part(&mut self, name: &str, seconds: f64) {
        if let Some(last) = self.done.last_mut() {
            last.parts.push((name.to_string(), seconds));
        }
    }

    /// Forgets the time since the last stage ended (work not worth a stage of its own is
    /// then left in the total only).
    pub fn skip(&mut self) {
        self.mark = Instant::now();
    }

    pub fn stages(&self) -> &[Stage] {
        &self.done
    }

    pub fn total_seconds(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// "time: render 2m25s, training 5m52s (first step 14s), ...; total 10m21s".
    pub fn line(&self) -> String {
        let took = |s: f64| duration(Duration::from_secs_f64(s));
        let stages: Vec<String> = self
            .done
            .iter()
            .map(|stage| {
                let parts: Vec<String> = stage.parts.iter().map(|(name, s)| format!("{name} {}", took(*s))).collect();
                let parts = if parts.is_empty() { String::new() } else { format!(" ({})", parts.join(", ")) };
                format!("{} {}{parts}", stage.name, took(stage.seconds))
            })
            .collect();
        format!("time: {}; total {}", stages.join(", "), took(self.total_seconds()))
    }

    /// `{"stages": [{"stage": ..., "seconds": ..., "parts": {...}}, ...], "total_seconds": ...}`
    /// at `path`.
    pub fn save(&self, path: &Path) -> Result<()> {
        let stages: Vec<_> = self
            .done
            .iter()
            .map(|stage| {
                let parts: serde_json::Map<String, serde_json::Value> = stage.parts.iter().map(|(n, s)| (n.clone(), serde_json::json!(s))).collect();
                serde_json::json!({ "stage": stage.name, "seconds": stage.seconds, "parts": parts })
            })
            .collect();
        let json = serde_json::json!({ "stages": stages, "total_seconds": self.total_seconds() });
        crate::fsutil::write_atomic(path, serde_json::to_string_pretty(&json).expect("times serialise").as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stages_are_kept_in_order_with_their_own_time() {
        let started = Instant::now() - Duration::from_secs(200);
        let mut stages = Stages::since(started);
        // The first stage ends now: all 200 s since the start are its.
        stages.end("render");
        std::thread::sleep(Duration::from_millis(20));
        stages.end("training");
        stages.part("first step", 12.0);
        let got = stages.stages();
        assert_eq!(got.iter().map(|s| s.name.as_str()).collect::<Vec<_>>(), ["render", "training"]);
        assert!((199.0..260.0).contains(&got[0].seconds), "render took {}", got[0].seconds);
        // The training's time is since the render ended, not since the start.
        assert!((0.02..5.0).contains(&got[1].seconds), "training took {}", got[1].seconds);
        assert_eq!(got[1].parts, [("first step".to_string(), 12.0)]);
        assert!(got[0].parts.is_empty());
        let line = stages.line();
        assert!(line.starts_with("time: render 3m"), "{line}");
        assert!(line.contains("s, training 0s (first step 12s); total 3m"), "{line}");
    }

    #[test]
    fn skipped_time_counts_in_the_total_only() {
        let mut stages = Stages::since(Instant::now() - Duration::from_secs(100));
        stages.skip();
        stages.end("evaluation");
        assert!(stages.stages()[0].seconds < 5.0);
        stages.part("rows kept", 0.5);
        assert!(stages.total_seconds() >= 100.0);
        let dir = std::env::temp_dir().join(format!("rpnet-stages-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("times.json");
        stages.save(&path).unwrap();
        let json: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(json["stages"][0]["stage"], "evaluation");
        assert_eq!(json["stages"][0]["parts"]["rows kept"], 0.5);
        assert!(json["total_seconds"].as_f64().unwrap() >= 100.0);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
