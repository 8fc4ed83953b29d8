//! The environment family: loads the frames of the video environment map into the world.

mod load;

pub use load::LoadEnvironment;
