//! Integration tests: one binary, a module per system family (see `Cargo.toml`).
//! Run with `cargo test --release` (pixel loops are slow unoptimised).

mod common;

mod activation;
mod clustering;
mod play;
mod sampling;
mod scene;
mod shading;
