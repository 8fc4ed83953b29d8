//! The geometry family: loads the scene's meshes and primitives into the world.

mod load;

pub use load::LoadGeometry;
