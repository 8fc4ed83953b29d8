//! The camera family: poses a moving camera for each frame.

mod pose;

pub use pose::PoseCamera;
