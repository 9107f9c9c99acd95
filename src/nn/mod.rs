//! The network side: optimisers, parameters, GoogLeNet and the RPNet variants.

pub mod optim;
pub mod average;
pub mod backend;
pub mod export;
pub mod googlenet;
pub mod model;
pub mod onnx;
pub mod replicas;
