//! Integration tests: one binary, a module per system family (see `Cargo.toml`).
//! Run with `cargo test --release` (pixel loops are slow unoptimised).

mod common;

mod activation;
mod bad_input;
mod budget;
mod clustering;
mod coherent;
mod compare;
mod contracts;
mod dynamics;
mod farm;
mod feedback;
mod metrics;
mod mitsuba;
mod motion;
mod outputs;
mod play;
mod playback;
mod regions;
mod sampling;
mod scene;
mod shading;
mod snippets;
mod stability;
mod view;
mod windows;
