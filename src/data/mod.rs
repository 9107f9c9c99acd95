//! Cambridge Landmarks scenes and everything read from them: pose files, the NVM
//! reconstruction's focal lengths, COLMAP models imported into that layout, pairs, pair
//! lists and a scene's pairs for training, image preprocessing, the batch loader, and the
//! synthetic scene renderer that writes the same layout. Nothing here knows about the GPU
//! or the network (tests/cli.rs keeps that wall).

pub mod cambridge;
pub mod colmap;
pub mod fingerprint;
pub mod import;
pub mod pairs;
pub mod preprocess;
pub mod scene_pairs;
pub mod loader;
pub mod synth;
