//! # trex-conformance: the plugin conformance kit and fixture frames

pub mod fixtures;
