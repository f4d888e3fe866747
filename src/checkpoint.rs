//! Checkpoints: the whole state of a run in one file, from which the run continues bit for bit.
//!
//! A checkpoint holds the [`Simulation`] entire — particles of every phase, rigid and elastic bodies, moving walls,
//! inflows, neighbour caches, the solvers' warm starts, time and step — and the outputs' clocks ([`OutputClocks`]:
//! when the next recording frame and particle snapshot are due, and the recording's id), behind a [`Header`] that
//! names the scene it was written for. The format is MessagePack (`rmp-serde`): the header, then the simulation,
//! two values one after the other, so [`read_header`] checks a file without reading the state. A checkpoint is
//! written to `checkpoint.msgpack.partial` and renamed over `checkpoint.msgpack`, so a stop at any moment leaves
//! the last complete checkpoint in place.
//!
//! Nothing the solver computes from these fields is left out, and the neighbour lists are stored with the order of
//! their rows, so a resumed run adds its sums in the same order as the uninterrupted one: the results are
//! identical to the last bit (`tests/checkpoint.rs`).

use crate::math::Real;
use crate::scene::Scene;
use crate::solver::Simulation;
use anyhow::Context;
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{BufReader, BufWriter, Write};
use std::path::{Path, PathBuf};

/// The file name of a run's checkpoint in its output directory.
pub const FILE: &str = "checkpoint.msgpack";

/// What the file says it is (first field of the header).
const FORMAT: &str = "porous-sph checkpoint";

/// Bumped whenever the serialized state changes shape; a checkpoint of another version is refused.
pub const VERSION: u32 = 1;

/// When the next output is due: a clock with frames at `origin + k · interval` whose next frame is `next`.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Clock {
    /// Simulated time of frame 0, s.
    pub origin: Real,
    /// Index of the next frame.
    pub next: u64,
}

/// The outputs' own state at a checkpoint.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct OutputClocks {
    /// The particle-snapshot clock of `particles.parquet` (`None`: none taken yet, or no snapshots).
    pub snapshots: Option<Clock>,
    /// The frame clock of the recording (`None`: no recording or none logged yet).
    pub frames: Option<Clock>,
    /// The recording's id, which a resumed run's recording takes so that the viewer joins the two files.
    pub recording_id: Option<String>,
    /// The checkpoint clock itself.
    pub checkpoints: Option<Clock>,
}

/// The header of a checkpoint file.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Header {
    /// Always [`FORMAT`].
    pub format: String,
    /// [`VERSION`] of the writer.
    pub version: u32,
    /// The crate version that wrote it (informative).
    pub writer: String,
    /// Dimension of the simulation.
    pub dim: usize,
    /// The scene the run was started from.
    pub scene: Scene,
    /// Simulated time, s.
    pub time: Real,
    /// Steps taken.
    pub step: u64,
    /// The outputs' clocks.
    pub outputs: OutputClocks,
}

impl Header {
    /// Refuses a checkpoint written for another dimension, version or scene than `scene` (its `end_time` and
    /// `output` settings may differ: a resumed run may be longer, or record differently).
    pub fn check_matches(&self, scene: &Scene) -> Result<(), String> {
        if self.format != FORMAT {
            return Err(format!(
                "not a porous-sph checkpoint (format {:?})",
                self.format
            ));
        }
        if self.version != VERSION {
            return Err(format!(
                "checkpoint format version {} (written by porous-sph {}), this program reads version {VERSION}",
                self.version, self.writer
            ));
        }
        if self.dim != scene.dim {
            return Err(format!(
                "the checkpoint is of a {}D run, the scene is {}D",
                self.dim, scene.dim
            ));
        }
        let comparable = |s: &Scene| Scene {
            end_time: 0.0,
            output: Default::default(),
            ..s.clone()
        };
        if comparable(&self.scene) != comparable(scene) {
            let a = serde_json::to_value(comparable(&self.scene)).unwrap_or_default();
            let b = serde_json::to_value(comparable(scene)).unwrap_or_default();
            let fields: Vec<String> = match (a, b) {
                (serde_json::Value::Object(a), serde_json::Value::Object(b)) => a
                    .iter()
                    .filter(|(k, v)| b.get(*k) != Some(v))
                    .map(|(k, _)| format!("`{k}`"))
                    .collect(),
                _ => Vec::new(),
            };
            return Err(format!(
                "the scene differs from the one the checkpoint was written for (in {}); only `end_time` and `output` \
                 may change on resume",
                if fields.is_empty() { "some field".to_string() } else { fields.join(", ") }
            ));
        }
        Ok(())
    }
}

/// Writes the checkpoint of `sim` (run from `scene`) with the outputs' `clocks` into `dir`, atomically.
pub fn write<const D: usize>(
    dir: &Path,
    scene: &Scene,
    sim: &Simulation<D>,
    clocks: &OutputClocks,
) -> anyhow::Result<PathBuf> {
    let target = dir.join(FILE);
    let partial = dir.join(format!("{FILE}.partial"));
    let header = Header {
        format: FORMAT.to_string(),
        version: VERSION,
        writer: env!("CARGO_PKG_VERSION").to_string(),
        dim: D,
        scene: scene.clone(),
        time: sim.time(),
        step: sim.step_count(),
        outputs: clocks.clone(),
    };
    let write = || -> anyhow::Result<()> {
        let file = File::create(&partial)?;
        let mut out = BufWriter::with_capacity(1 << 20, file);
        rmp_serde::encode::write(&mut out, &header)?;
        rmp_serde::encode::write(&mut out, sim)?;
        out.flush()?;
        out.into_inner().map_err(|e| e.into_error())?.sync_all()?;
        Ok(())
    };
    write().with_context(|| format!("writing the checkpoint {}", partial.display()))?;
    std::fs::rename(&partial, &target)
        .with_context(|| format!("cannot move {} to {}", partial.display(), target.display()))?;
    Ok(target)
}

/// Reads the header of the checkpoint at `path` only.
pub fn read_header(path: &Path) -> anyhow::Result<Header> {
    let file = File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    rmp_serde::decode::from_read(BufReader::new(file))
        .with_context(|| format!("{} is not a readable checkpoint", path.display()))
}

/// Reads the checkpoint at `path`: its header and the simulation, checked against `scene`.
pub fn read<const D: usize>(path: &Path, scene: &Scene) -> anyhow::Result<(Header, Simulation<D>)> {
    let file = File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    let mut input = BufReader::with_capacity(1 << 20, file);
    let header: Header = rmp_serde::decode::from_read(&mut input)
        .with_context(|| format!("{} is not a readable checkpoint", path.display()))?;
    anyhow::ensure!(
        header.dim == D,
        "{}: the checkpoint is of a {}D run, not {D}D",
        path.display(),
        header.dim
    );
    header
        .check_matches(scene)
        .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    let sim: Simulation<D> = rmp_serde::decode::from_read(&mut input)
        .with_context(|| format!("{}: the simulation state is unreadable", path.display()))?;
    anyhow::ensure!(
        sim.step_count() == header.step && sim.time() == header.time,
        "{}: the state (step {}) does not match its header (step {})",
        path.display(),
        sim.step_count(),
        header.step
    );
    Ok((header, sim))
}

/// Writes a run's checkpoints into its output directory: every `interval` simulated seconds (at the end of the
/// step within half a step of each due time, like the particle snapshots), and once more where the run stops
/// ([`Checkpointer::write_final`]).
pub struct Checkpointer {
    dir: PathBuf,
    scene: Scene,
    interval: Real,
    clock: Option<Clock>,
    /// Step of the last checkpoint written.
    written: Option<u64>,
}

impl Checkpointer {
    /// Checkpoints of the run of `scene` into `dir` every `interval` seconds; `clock` is the checkpoint clock of the
    /// run being resumed (`None` for a new run: it starts at the first step).
    pub fn new(dir: &Path, scene: &Scene, interval: Real, clock: Option<Clock>) -> Self {
        Self {
            dir: dir.to_path_buf(),
            scene: scene.clone(),
            interval,
            clock,
            written: None,
        }
    }

    /// The checkpoint clock.
    pub fn clock(&self) -> Option<Clock> {
        self.clock
    }

    /// After a step of length `dt`: writes a checkpoint if one is due; `clocks` gives the outputs' clocks.
    /// Returns whether it wrote one.
    pub fn after_step<const D: usize>(
        &mut self,
        sim: &Simulation<D>,
        dt: Real,
        clocks: impl FnOnce() -> OutputClocks,
    ) -> anyhow::Result<bool> {
        let t = sim.time() + 0.5 * dt;
        let clock = match self.clock {
            None => Clock {
                origin: sim.time() - dt,
                next: 1,
            },
            Some(c) => c,
        };
        self.clock = Some(clock);
        if t < clock.origin + clock.next as Real * self.interval {
            return Ok(false);
        }
        self.clock = Some(Clock {
            origin: clock.origin,
            next: ((t - clock.origin) / self.interval).floor() as u64 + 1,
        });
        self.write(sim, clocks())?;
        Ok(true)
    }

    /// Writes a checkpoint of the state where the run stopped (finished or interrupted), unless the last one is
    /// of this step.
    pub fn write_final<const D: usize>(
        &mut self,
        sim: &Simulation<D>,
        clocks: OutputClocks,
    ) -> anyhow::Result<()> {
        if self.written == Some(sim.step_count()) {
            return Ok(());
        }
        self.write(sim, clocks)
    }

    fn write<const D: usize>(
        &mut self,
        sim: &Simulation<D>,
        mut clocks: OutputClocks,
    ) -> anyhow::Result<()> {
        clocks.checkpoints = self.clock;
        write(&self.dir, &self.scene, sim, &clocks)?;
        self.written = Some(sim.step_count());
        Ok(())
    }
}
