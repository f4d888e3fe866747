//! The Rerun recording of a run: particles, per-step solver statistics and study overlays.
//!
//! Layout (DESIGN.md, "Recording layout"): timelines `sim_time` (seconds) and `step`; entity paths, below the case
//! prefix set with [`Recorder::set_case`]:
//!
//! | path                             | content                                                        |
//! |----------------------------------|----------------------------------------------------------------|
//! | `boundary`                       | static wall samples, grey, logged once per case                |
//! | `moving_walls`                   | samples of the walls that move along a path, every frame, dark grey |
//! | `fluid`                          | fluid particles every frame interval, coloured by density      |
//! | `solid`                          | porous solid particles every frame, yellow (dry) → red (saturated) |
//! | `solver/pressure/iterations`     | pressure (IISPH) iterations per step                           |
//! | `solver/pressure/density_error`  | average predicted density error after the pressure solve       |
//! | `solver/divergence/iterations`   | divergence-free solve iterations, when the scene has one       |
//! | `solver/cg/iterations`           | implicit velocity solve (CG) iterations, when the scene has one |
//! | `solver/cg/residual`             | final relative CG residual                                     |
//! | `solver/kinetic_energy`          | `Σ ½ m v²` in joules (per metre of depth in 2D)                |
//! | `analysis/...`                  | study curves ([`Recorder::log_line`]) and scalars ([`Recorder::log_scalar`]) |
//! | anything else                    | scene-space overlays and study scalars                         |
//!
//! Positions and radii are in metres, written as `f32`. **2D scenes** are logged as 2D points with the
//! y coordinate negated: Rerun's 2D views draw +y downwards, and the negation makes gravity point down on screen
//! (hovering shows −y). Lines of [`Recorder::log_line`] get the same treatment, so they too appear y-up.
//! In 3D the view coordinates are right-handed z-up (gravity along −z), and wall samples are drawn as small dots
//! (a quarter of the particle radius) so that the walls do not hide the fluid.
//!
//! Fluid colours ([`density_color`]) show the relative density deviation `ρ/ρ₀ − 1`: pale white-blue for
//! under-dense particles (−2 % and below: the free surface and spray, where the kernel support is not full), water
//! blue at rest density, violet at +0.5 % compression and red at +1 % and above (the pressure solve left the fluid
//! visibly compressed). Bright green marks a NaN density.
//!
//! A blueprint sets the viewer layout: per case a spatial view of the particles (2D or 3D, after the scene) next to
//! time series of the solver statistics; several cases become tabs named after their prefix. Lines below
//! `analysis/` (curves in their own units, such as a measured against an expected profile) get a 2D view of their
//! own, `analysis`; lines elsewhere (such as `overlay/seepage_line`, in scene coordinates) are drawn over the
//! particles (in 3D scenes: in a 2D view `overlays` next to them). Spatial views keep a 1:1 aspect ratio, so give
//! curves comparable units on both axes (dimensionless, say). Study scalars outside `solver/` get a time series
//! view `study scalars`.
//!
//! **When the blueprint is sent.** Streaming live to a viewer, it is re-sent whenever a case starts or gains such
//! content, so no view stays empty while the run goes on. Into a file it is written as the first case takes
//! shape (so a one-case run that is killed still has its layout) and then once more, by [`Recorder::close`]
//! (which every study exit path calls, the unstable one included), if later cases changed it: each blueprint
//! holds every case so far, so re-sending it per case grows the file (and the Rerun SDK's in-memory index of the
//! file's chunks, kept until the footer is written) with the square of the number of cases; a 585-case stability
//! sweep ran out of 24 GB that way.

use crate::checkpoint::Clock;
use crate::math::{Real, Vector};
use crate::run::Observer;
use crate::solver::{Simulation, StepStats};
use anyhow::Context as _;
use rerun::blueprint::{
    Blueprint, BlueprintActivation, ContainerLike, Horizontal, Spatial2DView, Spatial3DView, Tabs,
    TimeSeriesView, Vertical,
};
use rerun::{
    Color, LineStrips2D, Points2D, Points3D, RecordingStream, RecordingStreamBuilder, Scalars,
};
use std::path::PathBuf;
use std::sync::Mutex;

/// Where a recording goes.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum RrdTarget {
    /// No recording: the [`Recorder`] does nothing.
    None,
    /// An `.rrd` file (its parent directory must exist). The file is complete after [`Recorder::close`].
    File(PathBuf),
    /// Stream live to a running viewer over gRPC. `None` is the default address
    /// (`rerun+http://127.0.0.1:9876/proxy`, what `rerun` listens on); `host:port` is accepted as a short form.
    Connect(Option<String>),
}

/// Timeline of simulated seconds.
const SIM_TIME: &str = "sim_time";
/// Timeline of step numbers.
const STEP: &str = "step";

const BOUNDARY_COLOR: [u8; 3] = [150, 150, 150];
/// Colour of the samples of moving walls (darker than the static ones).
const MOVING_WALL_COLOR: [u8; 3] = [90, 90, 110];
/// Radius of wall samples in 3D views, in particle radii: small dots, so that the walls do not hide the fluid
/// (Rerun draws translucent points dark and still occluding, so transparency is no way out).
const BOUNDARY_RADIUS_3D: f32 = 0.25;
/// Draw orders in 2D views: walls below the fluid, overlays on top.
const BOUNDARY_DRAW_ORDER: f32 = 10.0;
const FLUID_DRAW_ORDER: f32 = 20.0;
const SOLID_DRAW_ORDER: f32 = 15.0;
/// Solid colours: dry (saturation 0) and saturated (1).
const DRY_COLOR: [u8; 3] = [245, 205, 50];
const SATURATED_COLOR: [u8; 3] = [200, 30, 30];

/// Colour of a solid particle of saturation `s` (Eq. 12): yellow when dry, red when saturated, linear between.
pub(crate) fn saturation_color(s: Real) -> [u8; 3] {
    let s = if s.is_finite() {
        s.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let mix = |a: u8, b: u8| (a as Real + s * (b as Real - a as Real)).round() as u8;
    [
        mix(DRY_COLOR[0], SATURATED_COLOR[0]),
        mix(DRY_COLOR[1], SATURATED_COLOR[1]),
        mix(DRY_COLOR[2], SATURATED_COLOR[2]),
    ]
}
const OVERLAY_DRAW_ORDER: f32 = 30.0;

/// The density colour ramp: `(ρ/ρ₀ − 1, sRGB)` control points, linearly interpolated, clamped at both ends.
/// Lightness falls from the under-dense end to rest density; compression is told apart by hue (blue → violet →
/// red), so both directions stay readable.
const DENSITY_RAMP: [(Real, [u8; 3]); 5] = [
    (-0.02, [232, 246, 255]), // strongly under-dense: free surface, spray
    (-0.01, [120, 180, 235]), // light blue
    (0.0, [30, 95, 205]),     // rest density: water blue
    (0.005, [135, 55, 175]),  // +0.5 % compressed: violet
    (0.01, [215, 35, 45]),    // +1 % and more: red
];

/// Colour of a fluid particle of density `density` in a fluid of rest density `rest_density`, after the relative
/// deviation `ρ/ρ₀ − 1` on [`DENSITY_RAMP`]: pale below −2 %, blue at rest density, violet at +0.5 %, red from
/// +1 %. NaN (an unstable particle) is drawn bright green so it stands out.
pub(crate) fn density_color(density: Real, rest_density: Real) -> [u8; 3] {
    let x = density / rest_density - 1.0;
    if !x.is_finite() {
        return [0, 255, 0];
    }
    let first = DENSITY_RAMP[0];
    let last = DENSITY_RAMP[DENSITY_RAMP.len() - 1];
    if x <= first.0 {
        return first.1;
    }
    if x >= last.0 {
        return last.1;
    }
    for w in DENSITY_RAMP.windows(2) {
        let ((x0, c0), (x1, c1)) = (w[0], w[1]);
        if x <= x1 {
            let s = (x - x0) / (x1 - x0);
            let mix = |a: u8, b: u8| (a as Real + s * (b as Real - a as Real)).round() as u8;
            return [mix(c0[0], c1[0]), mix(c0[1], c1[1]), mix(c0[2], c1[2])];
        }
    }
    last.1
}

/// What the blueprint shows of one case.
#[derive(Clone, Debug, PartialEq)]
struct CaseLayout {
    prefix: String,
    /// Scene dimension, once the case has started.
    dim: Option<usize>,
    /// The scene has an implicit velocity solve (CG series exist).
    cg: bool,
    /// The scene has a divergence-free solve (its iteration series exists).
    divergence: bool,
    /// Lines were logged below `analysis/` (curves in their own units: a view of their own).
    analysis_lines: bool,
    /// Lines were logged elsewhere (scene-space overlays: drawn over the particles, or next to them in 3D).
    scene_lines: bool,
    /// Scalars outside `solver/` were logged.
    extra_scalars: bool,
}

impl CaseLayout {
    fn new(prefix: &str) -> Self {
        Self {
            prefix: prefix.to_string(),
            dim: None,
            cg: false,
            divergence: false,
            analysis_lines: false,
            scene_lines: false,
            extra_scalars: false,
        }
    }

    /// The viewer layout of the case: particles (and 2D overlays) on the left, time series on the right.
    fn container(&self) -> Horizontal {
        // The case root: `/` or `/prefix`; `base` is what absolute child paths start with.
        let base = if self.prefix.is_empty() {
            String::new()
        } else {
            format!("/{}", self.prefix)
        };
        let origin = if base.is_empty() {
            "/".to_string()
        } else {
            base.clone()
        };
        let scene_contents = ["+ $origin/**", "- $origin/analysis/**"];
        let mut left: Vec<ContainerLike> = Vec::new();
        if self.dim == Some(3) {
            left.push(
                Spatial3DView::new("particles")
                    .with_origin(origin.as_str())
                    .with_contents(scene_contents)
                    .into(),
            );
            if self.scene_lines {
                left.push(
                    Spatial2DView::new("overlays")
                        .with_origin(origin.as_str())
                        .with_contents(scene_contents)
                        .into(),
                );
            }
        } else {
            left.push(
                Spatial2DView::new("particles")
                    .with_origin(origin.as_str())
                    .with_contents(scene_contents)
                    .into(),
            );
        }
        if self.analysis_lines {
            left.push(
                Spatial2DView::new("analysis")
                    .with_origin(format!("{base}/analysis"))
                    .into(),
            );
        }
        let series = |name: &str, paths: &[&str]| -> ContainerLike {
            TimeSeriesView::new(name)
                .with_contents(paths.iter().map(|p| format!("{base}/{p}")))
                .into()
        };
        let mut iterations = vec!["solver/pressure/iterations"];
        if self.divergence {
            iterations.push("solver/divergence/iterations");
        }
        if self.cg {
            iterations.push("solver/cg/iterations");
        }
        let mut right = vec![
            series(
                if iterations.len() > 1 {
                    "solver iterations"
                } else {
                    "pressure iterations"
                },
                &iterations,
            ),
            series("density error", &["solver/pressure/density_error"]),
        ];
        if self.cg {
            right.push(series("CG residual", &["solver/cg/residual"]));
        }
        right.push(series("kinetic energy [J]", &["solver/kinetic_energy"]));
        if self.extra_scalars {
            right.push(
                TimeSeriesView::new("study scalars")
                    .with_origin(origin.as_str())
                    .with_contents(["+ $origin/**", "- $origin/solver/**"])
                    .into(),
            );
        }
        let name = if self.prefix.is_empty() {
            "run".to_string()
        } else {
            self.prefix.clone()
        };
        Horizontal::new([Vertical::new(left).into(), Vertical::new(right).into()])
            .with_name(name)
            .with_column_shares(vec![3.0, 2.0])
    }
}

/// The viewer layout of all cases so far, and whether the stream has seen its latest version.
#[derive(Debug, Default)]
struct Layout {
    cases: Vec<CaseLayout>,
    unsent: bool,
}

impl Layout {
    /// The blueprint: the one case's layout, or a tab per case.
    fn blueprint(&self) -> Blueprint {
        if self.cases.len() == 1 {
            Blueprint::new(self.cases[0].container())
        } else {
            Blueprint::new(Tabs::new(self.cases.iter().map(|c| c.container().into())))
        }
    }

    /// Sends the blueprint to `rec`, making it the active and default one.
    fn send(&mut self, rec: &RecordingStream) -> anyhow::Result<()> {
        self.unsent = false;
        self.blueprint()
            .send(
                rec,
                BlueprintActivation {
                    make_active: true,
                    make_default: true,
                },
            )
            .context("sending the blueprint")
    }
}

/// Writes a Rerun recording of one or more cases (see the module docs for the layout).
///
/// An [`Observer`]: `start` logs the walls and the first fluid frame, `observe` logs the solver statistics of every
/// step and a fluid frame every frame interval, `finish` flushes. [`Recorder::close`] (or dropping the recorder)
/// completes the file.
pub struct Recorder {
    stream: Option<RecordingStream>,
    prefix: String,
    frame_interval: Real,
    /// The frame clock: frames are due at `origin + k · interval`.
    clock: Option<Clock>,
    /// Cases seen so far, for the blueprint (a mutex because overlays are logged through `&self`).
    layout: Mutex<Layout>,
    /// Streaming to a live viewer: re-send the blueprint whenever it changes (a file gets the first case's, then
    /// the final one at `close`).
    live: bool,
    /// What a failed flush is about.
    flush_context: String,
}

/// 2D points for the viewer, whose y axis points down: y negated, as `f32`.
fn y_up(points: &[[f64; 2]]) -> Vec<[f32; 2]> {
    points
        .iter()
        .map(|p| [p[0] as f32, -(p[1] as f32)])
        .collect()
}

impl Recorder {
    /// Opens a recording for application `app_id`. [`RrdTarget::None`] gives a recorder that does nothing.
    pub fn new(app_id: &str, target: &RrdTarget) -> anyhow::Result<Self> {
        Self::with_recording_id(app_id, target, None)
    }

    /// [`Recorder::new`] with the recording id `id` (`None`: a random one). A resumed run's recording takes the id
    /// of the run it continues, so that the viewer shows the two files as one recording.
    pub fn with_recording_id(
        app_id: &str,
        target: &RrdTarget,
        id: Option<&str>,
    ) -> anyhow::Result<Self> {
        let app_id = rerun::ApplicationId::try_new(app_id)
            .map_err(|e| anyhow::anyhow!("invalid recording application id {app_id:?}: {e}"))?;
        let builder = || {
            let b = RecordingStreamBuilder::new(app_id.clone());
            match id {
                Some(id) => b.recording_id(id),
                None => b,
            }
        };
        let flush_context = match target {
            RrdTarget::File(path) => format!("flushing the recording {}", path.display()),
            RrdTarget::Connect(_) => {
                "flushing the recording to the Rerun viewer (is it running?)".to_string()
            }
            RrdTarget::None => String::new(),
        };
        let stream = match target {
            RrdTarget::None => None,
            RrdTarget::File(path) => Some(
                builder()
                    .save(path)
                    .with_context(|| format!("cannot create recording {}", path.display()))?,
            ),
            RrdTarget::Connect(None) => Some(
                builder()
                    .connect_grpc()
                    .context("cannot connect to the Rerun viewer")?,
            ),
            RrdTarget::Connect(Some(addr)) => {
                let url = if addr.contains("://") {
                    addr.clone()
                } else {
                    format!("rerun+http://{addr}/proxy")
                };
                Some(
                    builder()
                        .connect_grpc_opts(url.clone())
                        .with_context(|| format!("cannot connect to the Rerun viewer at {url}"))?,
                )
            }
        };
        Ok(Self {
            stream,
            prefix: String::new(),
            frame_interval: 1.0 / 60.0,
            clock: None,
            layout: Mutex::new(Layout::default()),
            live: matches!(target, RrdTarget::Connect(_)),
            flush_context,
        })
    }

    /// Starts a case: entities go below `prefix` (`""` puts them at the root: `fluid`, `boundary`, `solver/...`;
    /// `"hydrostatic"` gives `hydrostatic/fluid` and so on), fluid frames every `frame_interval` simulated seconds
    /// (every step if it is not positive). Resets the frame clock: the next `start` or `observe` logs a frame.
    pub fn set_case(&mut self, prefix: &str, frame_interval: f64) {
        self.prefix = prefix.trim_matches('/').to_string();
        self.frame_interval = frame_interval;
        self.clock = None;
    }

    /// The recording's id (`None` without a stream).
    pub fn recording_id(&self) -> Option<String> {
        let info = self.stream.as_ref()?.store_info()?;
        Some(info.recording_id().to_string())
    }

    /// The frame clock (`None` before the first frame of a case), for a checkpoint.
    pub fn frame_clock(&self) -> Option<Clock> {
        self.clock
    }

    /// Sets the frame clock, after `start`, when a run resumes from a checkpoint: the frames then fall where the
    /// uninterrupted run logs them.
    pub fn set_frame_clock(&mut self, clock: Option<Clock>) {
        if clock.is_some() {
            self.clock = clock;
        }
    }

    /// The underlying stream (`None` for [`RrdTarget::None`] or after [`Recorder::close`]), for study overlays
    /// that need more than [`Recorder::log_line`] and [`Recorder::log_scalar`]. Log from the thread that runs the
    /// simulation, and mind the current case prefix.
    pub fn stream(&self) -> Option<&RecordingStream> {
        self.stream.as_ref()
    }

    /// The full entity path of `path` in the current case.
    fn entity(&self, path: &str) -> String {
        let path = path.trim_matches('/');
        match (self.prefix.is_empty(), path.is_empty()) {
            (true, _) => path.to_string(),
            (false, true) => self.prefix.clone(),
            (false, false) => format!("{}/{}", self.prefix, path),
        }
    }

    /// Logs a 2D polyline at `prefix/path` on the `sim_time` timeline (only: the `step` timeline is cleared for it),
    /// for analysis overlays such as an expected next to a measured curve. Below `analysis/` the line goes to the
    /// case's `analysis` view (any units, ideally the same on both axes); elsewhere it is a scene-space overlay
    /// drawn over the particles (metres). Like the particles, y is negated on the way to the viewer, so the line
    /// appears y-up.
    pub fn log_line(
        &self,
        path: &str,
        sim_time: f64,
        points: &[[f64; 2]],
        color: [u8; 3],
    ) -> anyhow::Result<()> {
        self.log_overlay(
            path,
            sim_time,
            &LineStrips2D::new([y_up(points)])
                .with_colors([Color::from_rgb(color[0], color[1], color[2])])
                .with_draw_order(OVERLAY_DRAW_ORDER),
        )
    }

    /// Logs an overlay `archetype` at `prefix/path` on the `sim_time` timeline only and records it in the layout:
    /// in the analysis view below `analysis/`, over the particles elsewhere.
    fn log_overlay(
        &self,
        path: &str,
        sim_time: f64,
        archetype: &impl rerun::AsComponents,
    ) -> anyhow::Result<()> {
        let Some(rec) = &self.stream else {
            return Ok(());
        };
        let entity = self.entity(path);
        rec.reset_time();
        rec.set_duration_secs(SIM_TIME, sim_time);
        rec.log(entity.as_str(), archetype)
            .with_context(|| format!("logging overlay {entity}"))?;
        let analysis = path.trim_start_matches('/').starts_with("analysis/");
        self.update_layout(|c| {
            if analysis {
                c.analysis_lines = true
            } else {
                c.scene_lines = true
            }
        })
    }

    /// Logs 2D points at `prefix/path` on the `sim_time` timeline, like [`log_line`](Self::log_line) (below
    /// `analysis/` in the case's analysis view; y negated on the way to the viewer), for scattered results such
    /// as the runs of a sweep.
    pub fn log_points(
        &self,
        path: &str,
        sim_time: f64,
        points: &[[f64; 2]],
        color: [u8; 3],
    ) -> anyhow::Result<()> {
        self.log_overlay(
            path,
            sim_time,
            &Points2D::new(y_up(points))
                .with_colors([Color::from_rgb(color[0], color[1], color[2])])
                .with_radii([0.02])
                .with_draw_order(OVERLAY_DRAW_ORDER),
        )
    }

    /// Logs one value of a scalar series at `prefix/path`, at `sim_time` and `step`.
    pub fn log_scalar(
        &self,
        path: &str,
        sim_time: f64,
        step: u64,
        value: f64,
    ) -> anyhow::Result<()> {
        let Some(rec) = &self.stream else {
            return Ok(());
        };
        rec.set_duration_secs(SIM_TIME, sim_time);
        rec.set_time_sequence(STEP, step as i64);
        let entity = self.entity(path);
        rec.log(entity.as_str(), &Scalars::single(value))
            .with_context(|| format!("logging scalar {entity}"))?;
        if !path.trim_start_matches('/').starts_with("solver/") {
            self.update_layout(|c| c.extra_scalars = true)?;
        }
        Ok(())
    }

    /// Writes the blueprint if the stream has not seen its latest version, flushes everything and closes the
    /// stream; only then is an `.rrd` file complete (its blueprint and footer written). Later calls do nothing;
    /// later logging is ignored.
    pub fn close(&mut self) -> anyhow::Result<()> {
        let Some(rec) = self.stream.take() else {
            return Ok(());
        };
        let sent = self.send_pending_blueprint(&rec);
        let flushed = rec
            .flush_blocking()
            .with_context(|| self.flush_context.clone());
        // Dropping the sink (even if a study still holds a clone of the stream) writes the footer.
        rec.disconnect();
        drop(rec);
        sent.and(flushed)
    }

    /// Sends the blueprint to `rec` if it has not seen the latest version.
    fn send_pending_blueprint(&self, rec: &RecordingStream) -> anyhow::Result<()> {
        let mut layout = self.layout.lock().unwrap_or_else(|e| e.into_inner());
        if layout.unsent {
            layout.send(rec)
        } else {
            Ok(())
        }
    }

    /// Applies `change` to the current case's layout; if that changed anything, re-sends the blueprint to a live
    /// viewer, or marks it for [`Recorder::close`] (see the module docs, "When the blueprint is sent").
    fn update_layout(&self, change: impl FnOnce(&mut CaseLayout)) -> anyhow::Result<()> {
        let Some(rec) = &self.stream else {
            return Ok(());
        };
        let mut layout = self.layout.lock().unwrap_or_else(|e| e.into_inner());
        let cases = &mut layout.cases;
        let (index, is_new) = match cases.iter().position(|c| c.prefix == self.prefix) {
            Some(i) => (i, false),
            None => {
                cases.push(CaseLayout::new(&self.prefix));
                (cases.len() - 1, true)
            }
        };
        let before = cases[index].clone();
        change(&mut cases[index]);
        if !is_new && cases[index] == before {
            return Ok(());
        }
        if self.live || layout.cases.len() == 1 {
            layout.send(rec)
        } else {
            layout.unsent = true;
            Ok(())
        }
    }

    /// Logs the fluid (and the porous solid) particles of `sim` at the current time. The fluid is coloured by the
    /// density of Eq. 4, the one the pressure solve drives to `ρ_f⁰` in and out of pores, so its colour shows
    /// compression errors everywhere (the bulk density of Eq. 1 is `φ ρ_f⁰` in every wet pore by design).
    fn log_fluid<const D: usize>(
        &self,
        rec: &RecordingStream,
        sim: &Simulation<D>,
    ) -> anyhow::Result<()> {
        let moving = sim.moving_walls();
        if !moving.is_empty() {
            let x: Vec<Vector<D>> = moving
                .iter()
                .flat_map(|w| w.positions_at(sim.time()))
                .collect();
            let r = sim.settings().particle_radius as f32;
            let c = MOVING_WALL_COLOR;
            log_points(
                rec,
                &self.entity("moving_walls"),
                &x,
                [Color::from_rgb(c[0], c[1], c[2])],
                if D == 3 { BOUNDARY_RADIUS_3D * r } else { r },
                BOUNDARY_DRAW_ORDER,
                false,
            )?;
        }
        let solid = sim.solid();
        if !solid.is_empty() {
            let colors = solid.saturation.iter().map(|&s| {
                let c = saturation_color(s);
                Color::from_rgb(c[0], c[1], c[2])
            });
            log_points(
                rec,
                &self.entity("solid"),
                &solid.position,
                colors,
                sim.settings().particle_radius as f32,
                SOLID_DRAW_ORDER,
                false,
            )?;
        }
        let fluid = sim.fluid();
        let rest = sim.settings().rest_density;
        let colors = fluid.density.iter().map(|&rho| {
            let c = density_color(rho, rest);
            Color::from_rgb(c[0], c[1], c[2])
        });
        let radius = sim.settings().particle_radius as f32;
        log_points(
            rec,
            &self.entity("fluid"),
            &fluid.position,
            colors,
            radius,
            FLUID_DRAW_ORDER,
            false,
        )
    }
}

/// Logs `positions` as 2D (y negated) or 3D points, temporal or static.
fn log_points<const D: usize>(
    rec: &RecordingStream,
    entity: &str,
    positions: &[Vector<D>],
    colors: impl IntoIterator<Item = Color>,
    radius: f32,
    draw_order: f32,
    is_static: bool,
) -> anyhow::Result<()> {
    let result = if D == 2 {
        let points = Points2D::new(positions.iter().map(|p| [p[0] as f32, -(p[1] as f32)]))
            .with_colors(colors)
            .with_radii([radius])
            .with_draw_order(draw_order);
        if is_static {
            rec.log_static(entity, &points)
        } else {
            rec.log(entity, &points)
        }
    } else {
        anyhow::ensure!(D == 3, "recordings support 2D and 3D scenes, not {D}D");
        let points = Points3D::new(
            positions
                .iter()
                .map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]),
        )
        .with_colors(colors)
        .with_radii([radius]);
        if is_static {
            rec.log_static(entity, &points)
        } else {
            rec.log(entity, &points)
        }
    };
    result.with_context(|| format!("logging {entity}"))
}

impl Drop for Recorder {
    fn drop(&mut self) {
        let _ = self.close();
    }
}

impl<const D: usize> Observer<D> for Recorder {
    fn start(&mut self, sim: &Simulation<D>) -> anyhow::Result<()> {
        if self.stream.is_none() {
            return Ok(());
        }
        self.update_layout(|c| c.dim = Some(D))?;
        let Some(rec) = &self.stream else {
            return Ok(());
        };
        rec.set_duration_secs(SIM_TIME, sim.time());
        rec.set_time_sequence(STEP, sim.step_count() as i64);
        let r = sim.settings().particle_radius as f32;
        let boundary = sim.boundary();
        if D == 3 {
            // Gravity is along −z (DESIGN.md, "Units"): tell the 3D view which way is up.
            let root = if self.prefix.is_empty() {
                "/".to_string()
            } else {
                self.prefix.clone()
            };
            rec.log_static(root.as_str(), &rerun::ViewCoordinates::RIGHT_HAND_Z_UP())
                .context("logging view coordinates")?;
        }
        // In 3D, walls of full-size samples would hide the fluid behind them: draw them as small dots there.
        let boundary_radius = if D == 3 { BOUNDARY_RADIUS_3D * r } else { r };
        let grey = Color::from_rgb(BOUNDARY_COLOR[0], BOUNDARY_COLOR[1], BOUNDARY_COLOR[2]);
        let moving = sim.moving_walls();
        let still: Vec<Vector<D>> = if moving.is_empty() {
            boundary.position.clone()
        } else {
            (0..boundary.len())
                .filter(|&k| !moving.iter().any(|w| w.range.contains(&k)))
                .map(|k| boundary.position[k])
                .collect()
        };
        log_points(
            rec,
            &self.entity("boundary"),
            &still,
            [grey],
            boundary_radius,
            BOUNDARY_DRAW_ORDER,
            true,
        )?;
        self.log_fluid(rec, sim)?;
        self.clock = Some(Clock {
            origin: sim.time(),
            next: 1,
        });
        Ok(())
    }

    fn observe(&mut self, sim: &Simulation<D>, stats: &StepStats) -> anyhow::Result<()> {
        if self.stream.is_none() {
            return Ok(());
        }
        if stats.velocity.is_some() {
            self.update_layout(|c| c.cg = true)?;
        }
        if stats.divergence.is_some() {
            self.update_layout(|c| c.divergence = true)?;
        }
        let Some(rec) = &self.stream else {
            return Ok(());
        };
        rec.set_duration_secs(SIM_TIME, stats.time);
        rec.set_time_sequence(STEP, stats.step as i64);
        let scalar = |path: &str, value: f64| -> anyhow::Result<()> {
            let entity = self.entity(path);
            rec.log(entity.as_str(), &Scalars::single(value))
                .with_context(|| format!("logging {entity}"))
        };
        scalar(
            "solver/pressure/iterations",
            stats.pressure.iterations as f64,
        )?;
        scalar(
            "solver/pressure/density_error",
            stats.pressure.density_error_avg,
        )?;
        if let Some(d) = &stats.divergence {
            scalar("solver/divergence/iterations", d.iterations as f64)?;
        }
        if let Some(cg) = &stats.velocity {
            scalar("solver/cg/iterations", cg.iterations as f64)?;
            scalar("solver/cg/residual", cg.residual)?;
        }
        scalar("solver/kinetic_energy", stats.kinetic_energy)?;

        // A frame is due when the step ends within half a step of (or past) the frame time.
        let t = stats.time + 0.5 * stats.dt;
        let due = match self.clock {
            None => true,
            Some(c) => {
                self.frame_interval <= 0.0 || t >= c.origin + c.next as Real * self.frame_interval
            }
        };
        if due {
            self.log_fluid(rec, sim)?;
            self.clock = Some(match self.clock {
                None => Clock {
                    origin: stats.time,
                    next: 1,
                },
                Some(c) if self.frame_interval > 0.0 => Clock {
                    origin: c.origin,
                    next: ((t - c.origin) / self.frame_interval).floor() as u64 + 1,
                },
                Some(c) => c,
            });
        }
        Ok(())
    }

    fn finish(&mut self, _sim: &Simulation<D>) -> anyhow::Result<()> {
        match &self.stream {
            Some(rec) => rec
                .flush_blocking()
                .with_context(|| self.flush_context.clone()),
            None => Ok(()),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::Scene;

    const SCENE: &str = r#"{"dim":2,"particle_radius":0.02,"end_time":0.01,
        "fluid_blocks":[{"min":[0,0],"max":[0.2,0.2]}],
        "boundaries":[{"tank":{"min":[0,0],"max":[0.4,0.4],"open_top":true}}]}"#;

    #[test]
    fn saturation_colors_run_from_yellow_to_red() {
        assert_eq!(saturation_color(0.0), DRY_COLOR);
        assert_eq!(saturation_color(1.0), SATURATED_COLOR);
        assert_eq!(saturation_color(2.0), SATURATED_COLOR);
        assert_eq!(saturation_color(Real::NAN), DRY_COLOR);
        let half = saturation_color(0.5);
        assert!(half[1] < DRY_COLOR[1] && half[1] > SATURATED_COLOR[1]);
    }

    #[test]
    fn density_colors_follow_the_ramp() {
        assert_eq!(density_color(1000.0, 1000.0), [30, 95, 205]);
        assert_eq!(density_color(900.0, 1000.0), [232, 246, 255]);
        assert_eq!(density_color(1100.0, 1000.0), [215, 35, 45]);
        assert_eq!(density_color(f64::NAN, 1000.0), [0, 255, 0]);
        // Between control points: monotone in each channel from rest to the violet point.
        let mid = density_color(1002.5, 1000.0);
        assert!(mid[0] > 30 && mid[0] < 135 && mid[1] < 95 && mid[1] > 55);
    }

    #[test]
    fn entity_paths_respect_the_prefix() {
        let mut rec = Recorder::new("test", &RrdTarget::None).unwrap();
        assert_eq!(rec.entity("fluid"), "fluid");
        rec.set_case("hydrostatic", 0.01);
        assert_eq!(rec.entity("fluid"), "hydrostatic/fluid");
        assert_eq!(
            rec.entity("/solver/cg/residual"),
            "hydrostatic/solver/cg/residual"
        );
        assert!(rec.stream().is_none());
    }

    #[test]
    fn none_target_is_a_no_op() {
        let scene = Scene::from_json(SCENE).unwrap();
        let mut sim = Simulation::<2>::from_scene(&scene).unwrap();
        let mut rec = Recorder::new("test", &RrdTarget::None).unwrap();
        Observer::<2>::start(&mut rec, &sim).unwrap();
        let stats = sim.step().unwrap();
        rec.observe(&sim, &stats).unwrap();
        rec.log_line("analysis/line", 0.0, &[[0.0, 0.0], [1.0, 1.0]], [255, 0, 0])
            .unwrap();
        rec.log_scalar("analysis/value", 0.0, 0, 1.0).unwrap();
        Observer::<2>::finish(&mut rec, &sim).unwrap();
        rec.close().unwrap();
        rec.close().unwrap();
    }

    #[test]
    fn writes_a_complete_rrd_file() {
        let dir = std::env::temp_dir().join(format!("porous_sph_recording_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("test.rrd");
        let _ = std::fs::remove_file(&path);

        let scene = Scene::from_json(SCENE).unwrap();
        let mut rec = Recorder::new("porous_sph_test", &RrdTarget::File(path.clone())).unwrap();
        // Two cases into one recording, as a study does.
        for case in ["first", "second"] {
            let mut sim = Simulation::<2>::from_scene(&scene).unwrap();
            rec.set_case(case, 1e-3);
            Observer::<2>::start(&mut rec, &sim).unwrap();
            for _ in 0..4 {
                let stats = sim.step().unwrap();
                rec.observe(&sim, &stats).unwrap();
            }
            rec.log_line(
                "analysis/expected",
                sim.time(),
                &[[0.0, 0.0], [0.4, 0.2]],
                [255, 128, 0],
            )
            .unwrap();
            rec.log_scalar("analysis/height", sim.time(), sim.step_count(), 0.2)
                .unwrap();
            Observer::<2>::finish(&mut rec, &sim).unwrap();
        }
        assert!(rec.stream().is_some());
        rec.close().unwrap();
        assert!(rec.stream().is_none());
        rec.close().unwrap(); // idempotent
        let len = std::fs::metadata(&path).unwrap().len();
        assert!(len > 1000, "recording is only {len} bytes");
        std::fs::remove_dir_all(&dir).ok();
    }

    /// Blueprint messages a file-mode recorder of `cases` cases sends before `close` (only the first case's), and
    /// at `close`.
    fn blueprint_messages(cases: usize) -> (usize, usize) {
        let (stream, storage) = RecordingStreamBuilder::new("porous_sph_test")
            .memory()
            .unwrap();
        let mut rec = Recorder::new("unused", &RrdTarget::None).unwrap();
        rec.stream = Some(stream);
        let count = |messages: Vec<rerun::log::LogMsg>| {
            messages
                .iter()
                .filter(|m| m.store_id().kind() == rerun::StoreKind::Blueprint)
                .count()
        };
        for k in 0..cases {
            rec.set_case(&format!("case_{k}"), 0.0);
            rec.update_layout(|c| c.dim = Some(2)).unwrap();
            rec.update_layout(|c| c.analysis_lines = true).unwrap();
        }
        let before_close = count(storage.take());
        // What `close` sends before it disconnects (which hands the memory sink's messages to another sink).
        rec.send_pending_blueprint(rec.stream().unwrap()).unwrap();
        (before_close, count(storage.take()))
    }

    #[test]
    fn a_file_gets_the_first_case_blueprint_and_one_of_all_cases_at_close() {
        // Re-sent per case, each blueprint holding every case so far, the blueprint grew with the square of the
        // number of cases (193 of the 205 MB of a 73-case stability recording, and out of memory at 585 cases).
        let (first_case, few) = blueprint_messages(10);
        assert!(
            first_case > 0,
            "the first case's blueprint is not written as it takes shape"
        );
        assert!(few > 0, "no blueprint written at close");
        let (before, many) = blueprint_messages(40);
        assert_eq!(
            before, first_case,
            "blueprints sent before close grow with the number of cases"
        );
        // One blueprint of 40 tabs is about 4× one of 10, not 16× as a re-send per case gives.
        assert!(
            many <= 6 * few,
            "blueprint messages for 40 cases {many} vs 10 cases {few}: not linear"
        );
    }

    #[test]
    fn in_memory_stream_receives_messages() {
        // The builder's memory sink, to check that frames and scalars reach the stream.
        let (stream, storage) = RecordingStreamBuilder::new("porous_sph_test")
            .memory()
            .unwrap();
        let mut rec = Recorder::new("unused", &RrdTarget::None).unwrap();
        rec.stream = Some(stream);
        rec.set_case("", 0.0);
        let scene = Scene::from_json(SCENE).unwrap();
        let mut sim = Simulation::<2>::from_scene(&scene).unwrap();
        Observer::<2>::start(&mut rec, &sim).unwrap();
        for _ in 0..3 {
            let stats = sim.step().unwrap();
            rec.observe(&sim, &stats).unwrap();
        }
        Observer::<2>::finish(&mut rec, &sim).unwrap();
        let messages = storage.take();
        assert!(messages.len() > 3, "only {} messages", messages.len());
        rec.close().unwrap();
    }
}
