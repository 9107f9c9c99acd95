//! The experiment around the network: training runs in their folders, evaluation and its
//! metrics, reports and plots, and the progress shown on long work.

pub mod config;
pub mod evaluate;
mod font;
pub mod plot;
pub mod progress;
pub mod report;
pub mod train;
