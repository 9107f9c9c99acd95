//! The engine's integration tests, in one binary so wgpu links once and every test shares
//! one device (lavapipe in CI).

mod checkpoint;
mod common;
mod errors;
mod gradients;
mod import;
mod kernels;
mod model;
mod optim;
mod pose;
mod replicas;
mod tape;
mod training;
