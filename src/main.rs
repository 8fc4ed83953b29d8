//! `dibl-ecs`: the command line. Errors print as `error: …` with their cause chain and exit 2.

use anyhow::{Context, Result};
use clap::{Parser, Subcommand};
use dibl_ecs::app::{self, PlayOptions};
use dibl_ecs::scene::Scene;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Parser)]
#[command(name = "dibl-ecs", version, about = "Dynamic image-based lighting with persistent clustered lights")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a scene's animation (default: the built-in sun-sky scene).
    Play {
        /// Scene file (RON). Without it, the built-in `sun-sky.ron` plays.
        scene: Option<PathBuf>,
        /// Output folder (default: the scene's output.dir, else out/<scene name>).
        #[arg(long)]
        out: Option<PathBuf>,
        /// Render this named variant of the scene's schedule.
        #[arg(long)]
        variant: Option<String>,
        /// Render only frames A..B (B exclusive).
        #[arg(long, value_parser = parse_range)]
        frames: Option<std::ops::Range<u32>>,
        /// Render from a saved light file (lights.ron) instead of sampling and clustering.
        #[arg(long)]
        lights: Option<PathBuf>,
        /// Trace every shadow ray every frame, even for lights that persist (measures the reuse).
        #[arg(long)]
        no_reuse: bool,
        /// Print the schedule and exit without rendering.
        #[arg(long)]
        plan: bool,
    },
    /// Print the schedule a scene runs, with every system's parameters.
    Plan {
        /// Scene file (RON); default the built-in scene.
        scene: Option<PathBuf>,
        /// Variant to plan.
        #[arg(long)]
        variant: Option<String>,
    },
    /// Write the scene's video environment map frames as EXR files.
    Vem {
        /// Scene file (RON); default the built-in scene.
        scene: Option<PathBuf>,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
    },
}

fn parse_range(s: &str) -> std::result::Result<std::ops::Range<u32>, String> {
    let (a, b) = s.split_once("..").ok_or_else(|| format!("`{s}` is not a range A..B"))?;
    let a: u32 = a.trim().parse().map_err(|e| format!("`{a}`: {e}"))?;
    let b: u32 = b.trim().parse().map_err(|e| format!("`{b}`: {e}"))?;
    Ok(a..b)
}

fn load(scene: Option<&Path>, variant: Option<&str>) -> Result<Scene> {
    let s = match scene {
        Some(p) => Scene::load(p)?,
        None => Scene::embedded()?,
    };
    Ok(match variant {
        Some(v) => s.with_variant(v)?,
        None => s,
    })
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Play { scene, out, variant, frames, lights, no_reuse, plan } => {
            let s = load(scene.as_deref(), variant.as_deref())?;
            let opts = PlayOptions { out, frames, progress: true, lights, no_reuse };
            if plan {
                print!("{}", app::plan(&s, &opts));
                return Ok(());
            }
            let name = s.path.display().to_string();
            let played = app::play(s, &opts).with_context(|| format!("playing {name}"))?;
            print!("{}", app::summary(&played));
            println!("frames: {}", played.out_dir.join("frames").display());
        }
        Command::Plan { scene, variant } => print!("{}", app::plan(&load(scene.as_deref(), variant.as_deref())?, &PlayOptions::default())),
        Command::Vem { scene, out } => {
            let s = load(scene.as_deref(), None)?;
            let paths = app::write_vem(&s, &out)?;
            println!("wrote {} frames to {}", paths.len(), out.display());
        }
    }
    Ok(())
}

fn main() -> ExitCode {
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}
