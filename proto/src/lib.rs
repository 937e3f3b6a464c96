//! Cartomatic wire types (`Observation`, `RobotStatus`, `FusedObject`) and the Zenoh key space of
//! `design.md`. The types arrive with the robot-agent issue (#5); this crate holds no I/O.
