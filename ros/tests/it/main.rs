//! cartomatic-ros: one test binary.
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod cdr;
mod cloud;
mod depth;
mod frames;
mod peer;
mod rmw;
mod tf;
