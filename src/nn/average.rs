//! The running mean of a model's weights over the end of a run (Polyak averaging; stochastic
//! weight averaging, Izmailov et al. 2018): snapshots taken every few steps, averaged on the
//! host. The mean of weights that a noisy optimiser scatters around a minimum lies nearer
//! its centre than any one of them, and differs less from seed to seed.
//!
//! The state is the mean itself (f32, as the weights) and the count, updated as
//! `mean += (x - mean) / n`, so a checkpoint of it is the whole state and a resumed run
//! continues exactly as one that was never stopped.

use crate::error::{shape_err, Result};

#[derive(Debug, Clone, Default, PartialEq)]
pub struct WeightAverage {
    /// Snapshots averaged so far.
    pub count: u64,
    /// The mean of each parameter tensor (empty before the first snapshot).
    pub mean: Vec<Vec<f32>>,
}

impl WeightAverage {
    /// A state saved earlier: `mean` of `count` snapshots.
    pub fn resume(count: u64, mean: Vec<Vec<f32>>) -> WeightAverage {
        WeightAverage { count, mean }
    }

    /// Adds one snapshot of every parameter tensor (in the model's order).
    pub fn add(&mut self, snapshot: &[Vec<f32>]) -> Result<()> {
        if self.count == 0 {
            self.mean = snapshot.to_vec();
            self.count = 1;
            return Ok(());
        }
        if snapshot.len() != self.mean.len() || snapshot.iter().zip(&self.mean).any(|(s, m)| s.len() != m.len()) {
            return shape_err("weight average", format!("a snapshot of {} tensors does not match the {} averaged", snapshot.len(), self.mean.len()));
        }
        self.count += 1;
        let w = 1.0 / self.count as f32;
        for (m, s) in self.mean.iter_mut().zip(snapshot) {
            for (m, &x) in m.iter_mut().zip(s) {
                *m += (x - *m) * w;
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_mean_of_snapshots_is_their_average() {
        let mut a = WeightAverage::default();
        for k in 0..4 {
            let k = k as f32;
            a.add(&[vec![k, 2.0 * k], vec![10.0 - k]]).unwrap();
        }
        assert_eq!(a.count, 4);
        assert_eq!(a.mean, vec![vec![1.5, 3.0], vec![8.5]]);
    }

    #[test]
    fn a_resumed_average_continues_as_one_never_stopped() {
        let snaps: Vec<Vec<Vec<f32>>> = (0..7).map(|k| vec![vec![(k as f32 * 0.37).sin(), k as f32 / 3.0]]).collect();
        let mut whole = WeightAverage::default();
        for s in &snaps {
            whole.add(s).unwrap();
        }
        let mut first = WeightAverage::default();
        for s in &snaps[..3] {
            first.add(s).unwrap();
        }
        let mut resumed = WeightAverage::resume(first.count, first.mean.clone());
        for s in &snaps[3..] {
            resumed.add(s).unwrap();
        }
        assert_eq!(resumed, whole);
    }

    #[test]
    fn a_snapshot_of_another_shape_is_refused() {
        let mut a = WeightAverage::default();
        a.add(&[vec![1.0, 2.0]]).unwrap();
        assert!(a.add(&[vec![1.0]]).is_err());
        assert!(a.add(&[vec![1.0, 2.0], vec![3.0]]).is_err());
    }
}
