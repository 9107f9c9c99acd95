//! The network side: optimisers, parameters, GoogLeNet and the RPNet variants.

pub mod optim;
