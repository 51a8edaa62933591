//! The ROS 1 bag v2.0 container (placeholder until the reader lands).
