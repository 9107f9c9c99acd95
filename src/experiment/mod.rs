//! The experiment around the network: training runs in their folders, evaluation and its
//! metrics, reports and plots, and the progress shown on long work.

pub mod assess;
pub mod builtin;
pub mod comparison;
pub mod config;
pub mod defaults;
pub mod evaluate;
mod font;
pub mod keypoints;
pub mod plot;
pub mod progress;
pub mod report;
pub mod split;
pub mod stages;
pub mod suite;
pub mod train;
