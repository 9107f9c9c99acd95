//! The engine's integration tests, in one binary so wgpu links once and every test shares
//! one device (lavapipe in CI).

mod checkpoint;
mod common;
mod errors;
mod import;
mod ops;
mod model;
mod replicas;
mod tape;
mod training;
