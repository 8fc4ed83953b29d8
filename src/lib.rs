//! # dibl-ecs
//!
//! Dynamic image-based lighting with spatio-temporal light clustering, as a data-oriented
//! ECS-style CPU renderer. A video environment map (VEM) is importance-sampled frame by
//! frame; the samples become virtual directional lights, either one frame each (the
//! per-frame baseline) or clustered over space, luminance and time into lights that
//! persist across frames (the paper's method). Shading is tile-based with shadow rays.
//!
//! The crate is split like the pipeline it runs:
//! - [`components`] and [`resources`]: the plain data that lives in a [`hecs::World`] and
//!   beside it;
//! - [`schedule`]: the ordered list of systems a scene asks for, in three stages;
//! - [`scene`]: the RON scene format, parsed strictly and then validated;
//! - [`envmap`], [`geometry`], [`camera`], [`color`], [`rng`], [`io`]: the framework's
//!   shared machinery;
//! - [`systems`]: the systems themselves, one folder per family (see `systems/mod.rs`);
//! - [`app`]: `play`, `plan` and `vem`, the entry points the CLI calls, with [`manifest`]
//!   (one run per output folder) and [`fingerprint`] (stable hashes of what a scene renders);
//! - [`compare`] (with [`stats`] for its confidence intervals): scoring every method of a
//!   scene against ground truth;
//! - [`view`]: the interactive preview in the browser (`dibl-ecs view`).
//!
//! Conventions (lat-long mapping, pdfs, camera) are set out in `docs/design.md`.
#![warn(missing_docs)]
// `unsafe` appears only where code compiled for AVX2 is called behind a run-time check:
// the ray kernel (AVX intrinsics) and the sum over lights (`systems/shading/accumulate.rs`).
#![deny(unsafe_code)]

#[allow(unsafe_code)]
pub mod accel;
pub mod app;
pub mod budget;
pub mod camera;
pub mod color;
pub mod compare;
pub mod components;
pub mod envmap;
pub mod error;
pub mod export;
pub mod farm;
pub mod figure;
pub mod fingerprint;
pub mod geometry;
pub mod interrupt;
pub mod io;
pub mod manifest;
pub mod progress;
pub mod resources;
pub mod rng;
pub mod scene;
pub mod schedule;
pub mod scoring;
pub mod sobol;
pub mod stats;
pub mod view;

#[path = "../systems/mod.rs"]
pub mod systems;

pub use error::{Error, Result};
