//! Cartomatic robot agent: the program that runs on each robot. Frames from a source (the
//! simulator, a folder of PCD files, a recording) go through perception
//! ([`cartomatic_perception`]), a model ([`cartomatic_classify`]) and placement, and out as
//! observations on Zenoh ([`node`]); [`record`] writes and reads MCAP recordings of a run.

pub mod node;
pub mod record;
