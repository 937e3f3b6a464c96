//! Cartomatic's tools that run the whole system: the demo (the server and simulated robots in
//! one process, scored against the truth: [`demo`]), the hostile-input generator of the
//! security tests ([`hostile`]), the offline exploration model of the active fleet
//! ([`explore`]), and the load benchmark's generator, sink and poller (the
//! `cartomatic-loadgen` binary). They compose the agent ([`robot_agent`]), the simulator
//! ([`cartomatic_sim`]), the classifiers ([`cartomatic_classify`]) and the server
//! ([`cartomatic_server`]); the server itself depends on none of the first three.

pub mod demo;
pub mod explore;
pub mod hostile;
