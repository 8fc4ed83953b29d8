//! The lights family: saves the lights a clusterer made (`lights.ron`) and loads them back,
//! so lights can be computed once and frames rendered elsewhere (`play --lights FILE`).
//!
//! | system | stage | does |
//! |---|---|---|
//! | `save_lights` | preprocess, after the clusterer | writes `lights.ron` |
//! | `load_lights` | preprocess, instead of sampling and clustering | spawns the lights of a file |

mod file;

pub use file::{LightFile, LightRecord, LoadLights, SaveLights};
