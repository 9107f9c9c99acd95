//! Cambridge Landmarks scenes and everything read from them: pose files, the NVM
//! reconstruction's focal lengths, pairs and pair lists, image preprocessing, the batch
//! loader, and the synthetic scene renderer that writes the same layout. Nothing here
//! knows about the GPU or the network.

pub mod cambridge;
pub mod fingerprint;
pub mod pairs;
pub mod preprocess;
pub mod loader;
pub mod synth;
