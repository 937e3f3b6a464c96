//! End-to-end tests of Cartomatic (real Zenoh sessions and HTTP servers on loopback) live in this
//! crate's `tests/` folder; they arrive with the agent, server and main-job issues (#5 to #7).
