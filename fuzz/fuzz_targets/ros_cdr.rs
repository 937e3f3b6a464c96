//! ROS 2 CDR decoding of every message the agent reads, and what it makes of them
//! (`cartomatic_ros::fuzz`): the cloud conversion, the depth projection, the TF buffer.
#![no_main]

libfuzzer_sys::fuzz_target!(|data: &[u8]| cartomatic_ros::fuzz(data));
