//! The activation family: per frame, selects the lights alive at `t`.

mod activate;

pub use activate::ActivateLights;
