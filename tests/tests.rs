//! Integration tests: one binary, a module per system family (see `Cargo.toml`).

mod clustering;
