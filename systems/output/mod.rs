//! The output family: frames as EXR and PNG, the GIF preview and `run.json`. Every file
//! is written atomically (temporary file, then rename), and a frame with a NaN or infinite
//! pixel is an error, never a file.
//!
//! | system | stage | writes |
//! |---|---|---|
//! | `write_frame` | per frame | `frames/NNNN.exr` (linear f32 RGB), `frames/NNNN.png` (exposure, tone map, sRGB) |
//! | `write_gif` | finish | `preview.gif` |
//! | `write_light_figure` | finish | `lights.png`: lights over five consecutive frames (paper Figs. 4, 5) |
//! | `write_run_report` | finish | `run.json` |

mod frames;
mod gif;
mod light_figure;
mod report;

pub use frames::{frame_path, WriteFrame};
pub use gif::WriteGif;
pub use light_figure::{panel_size, WriteLightFigure, MAX_PANEL_W, MIN_PANEL_W};
pub use report::{peak_memory_bytes, RunReport, WriteRunReport};
