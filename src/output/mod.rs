//! Outputs: Rerun recordings and Polars tables; observers of a run.
//!
//! - [`Recorder`] writes a Rerun recording (`.rrd` file or a live viewer): particles, per-step solver scalars and
//!   study overlays, laid out by a blueprint so the file opens with a sensible view (DESIGN.md, "Recording layout").
//! - [`TableWriter`] writes `steps.csv` while running, and `steps.parquet`, `residuals.parquet` and
//!   `particles.parquet` (DESIGN.md, "The study contract").
//!
//! Both are [`Observer`](crate::run::Observer)s: hand them to [`run`](crate::run::run). Both serve several cases
//! in a row (`set_case`), and both leave complete files on disk after every `finish`.

pub mod recording;
pub mod table;

pub use recording::{Recorder, RrdTarget};
pub use table::{f64_column, read_csv, text_column, write_csv, write_parquet, TableWriter};
