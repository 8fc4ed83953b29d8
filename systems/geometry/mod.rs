//! The geometry family: loads the scene's meshes and primitives into the world, and moves
//! the entries that move each frame.

mod load;
mod pose;

pub use load::LoadGeometry;
pub use pose::PoseMeshes;
