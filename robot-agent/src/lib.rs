//! Cartomatic robot agent: the program that runs on each robot. Frames from a source (the
//! simulator, a folder of PCD files, a recording, a ROS 2 bag, or the robot's own ROS 2 graph)
//! go through perception ([`cartomatic_perception`]), a model ([`cartomatic_classify`]) and
//! placement, and out as observations on Zenoh ([`node`]); [`record`] writes and reads MCAP
//! recordings of a run; [`ros2`] makes the agent a node of the robot's ROS 2 graph over
//! rmw_zenoh; [`look`] follows the server's look requests.

pub mod lockstep;
pub mod look;
pub mod node;
pub mod record;
pub mod ros2;
