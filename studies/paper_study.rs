//! `paper_study`: the paper's own scenes, as its authors ship them with their implementation (the first author's
//! public SPlisHSPlasH fork, `data/Scenes/Porous_{Climb,Float,Seep}.json`), run in porous-sph and checked against
//! the model's predictions.
//!
//! The scenes and how the authors' parameters map to porous-sph's are in `porous_sph::scene::paper`.
//!
//! - **Seep**: a 0.96 m block of water falls onto a dry elastic porous block (φ 0.6, μ_por 5 Pa·s) that fills the
//!   container's footprint. `seep.csv`: `time,absorbed_fraction,saturation_mean,green_ampt` with the absorbed
//!   fraction = fluid volume inside the body / its pore volume. Check: Green–Ampt infiltration
//!   (`analytic::GreenAmpt`, from the scene's own parameters: pore speed `u∞ = φ ρ g/(C_d μ_por)`, ponded head
//!   the water block's height, contact when the falling block meets the body) within `seep_tolerance` at every
//!   time of `seep_times`, and the largest error shrinking from `seep_coarse_radius` to the scene's radius.
//! - **Float**: an elastic porous box (bulk density 300 kg/m³) dropped onto water. `float.csv`:
//!   `time,submerged_fraction,saturation_mean,tilt_deg,archimedes_fraction,water_level,pore_water_above,
//!   pore_fill_below`. Archimedes with the measured pore water accounted for: body and pore water float with
//!   `V_sub/V = (m_s + ρ_f V_pore water)/(ρ_f V)`, checked over the last `float_window` seconds.
//! - **Climb**: an elastic porous block (φ 0.6, α₀ 500, β_cap 0.5, μ_por 1) standing between two pools. `climb.csv`:
//!   `time,wet_front,pool_level,saturated_front,block_top,pore_water_top` (wet front: highest solid particle with
//!   S > 0.1; saturated front: with S > 0.9; pool level: median top of the fluid columns over the pools, 2H from the
//!   block and the walls; pore water top: highest fluid particle inside the block, a spacing in from its faces).
//!   Checks: both fronts have levelled (an exponential approach fitted to each front's rise over the last half of
//!   the run leaves at most 2r to come, `fit::Approach`), and their mean rises over the last `climb_window`
//!   seconds, and that of the pore water's top, match the capillary model's equilibrium, saturation falling
//!   linearly from 1 at `(1 − β) Z*` to 0 at
//!   `Z* = α₀ M₂/(d ρ g V_f)` (capped by the block's top).
//!
//! Every case writes its scene as `<case>.scene.json` (run it with `porous run`) and also checks that no fluid
//! mass is gained or lost and that the run stays stable. Quick (CI) sizes:
//! r = 0.02 m for Seep (0.04 m for its coarse run), 0.025 m for Climb (to 1.6 s, long enough to level) and Float
//! (its own radius), shortened end times; full sizes run Climb and Seep at the fork's r = 0.01 m (188 k and 226 k
//! particles).

use polars::prelude::Column;
use porous_sph::analytic::GreenAmpt;
use porous_sph::fit::Approach;
use porous_sph::math::{Matrix, Real, Vector};
use porous_sph::model::capillary::kernel_second_moment;
use porous_sph::model::drag::darcy_coefficient;
use porous_sph::model::elasticity::polar_rotation;
use porous_sph::run::Observer;
use porous_sph::scene::paper::{self, D, G, RHO_F};
use porous_sph::scene::{Scene, Shape};
use porous_sph::solver::{Simulation, StepStats};
use porous_sph::study::{require_parts, require_positive, Study, StudyConfig};
use serde::{Deserialize, Serialize};

const STUDY: &str = "paper_study";
const PARTS: [&str; 3] = ["seep", "float", "climb"];

#[derive(Serialize, Deserialize, Debug, Clone)]
#[serde(deny_unknown_fields, default)]
struct Config {
    /// The scenes to run, of `seep`, `float`, `climb`.
    parts: Vec<String>,
    /// Particle radius of Climb, m (the fork's own: 0.01).
    climb_radius: Real,
    /// Simulated seconds of Climb.
    climb_end: Real,
    /// Climb's front heights are averaged over this many final seconds (the fronts count as levelled when an
    /// exponential approach fitted over the last half of the run leaves at most 2r to come).
    climb_window: Real,
    /// Particle radius of Float, m (the fork's own: 0.025).
    float_radius: Real,
    /// Simulated seconds of Float.
    float_end: Real,
    /// Float's Archimedes check averages over this many final seconds.
    float_window: Real,
    /// Particle radius of Seep, m (the fork's own: 0.01).
    seep_radius: Real,
    /// Particle radius of Seep's coarser run for the refinement check, m (null: no refinement check).
    seep_coarse_radius: Option<Real>,
    /// Simulated seconds of Seep.
    seep_end: Real,
    /// Times at which Seep's absorbed fraction is checked against Green–Ampt, s (those after `seep_end` are left out).
    seep_times: Vec<Real>,
    /// Allowed difference of Seep's absorbed fraction from Green–Ampt.
    seep_tolerance: Real,
    /// Solid friction of the authors' Float and Seep (skeleton 0.01 m²/s, walls 0.1 m²/s); false runs without.
    solid_friction: bool,
    /// Seconds between samples of the time series.
    sample_interval: Real,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            parts: PARTS.iter().map(|c| c.to_string()).collect(),
            climb_radius: 0.01,
            climb_end: 2.1,
            climb_window: 0.3,
            float_radius: 0.025,
            float_end: 3.0,
            float_window: 0.5,
            seep_radius: 0.01,
            seep_coarse_radius: Some(0.02),
            seep_end: 2.0,
            seep_times: vec![0.3, 0.5, 1.0, 1.5, 2.0],
            seep_tolerance: 0.05,
            solid_friction: true,
            sample_interval: 0.05,
        }
    }
}

impl StudyConfig for Config {
    fn quick() -> Self {
        Self {
            climb_radius: 0.025,
            climb_end: 1.6,
            float_end: 2.5,
            seep_radius: 0.02,
            seep_coarse_radius: Some(0.04),
            seep_end: 0.55,
            ..Self::default()
        }
    }

    fn validate(&self) -> Result<(), String> {
        require_parts(&self.parts, &PARTS)?;
        require_positive(&[
            ("climb_radius", self.climb_radius),
            ("climb_end", self.climb_end),
            ("climb_window", self.climb_window),
            ("float_radius", self.float_radius),
            ("float_end", self.float_end),
            ("float_window", self.float_window),
            ("seep_radius", self.seep_radius),
            ("seep_end", self.seep_end),
            ("seep_tolerance", self.seep_tolerance),
            ("sample_interval", self.sample_interval),
        ])?;
        for (name, r) in [
            ("climb_radius", self.climb_radius),
            ("float_radius", self.float_radius),
            ("seep_radius", self.seep_radius),
        ] {
            if !(0.004..=0.05).contains(&r) {
                return Err(format!(
                    "config field `{name}` must be in [0.004, 0.05] m (got {r})"
                ));
            }
        }
        if 2.0 * self.climb_window >= self.climb_end {
            return Err(format!(
                "config field `climb_window` must be shorter than half of `climb_end` ({} s; got {})",
                self.climb_end, self.climb_window
            ));
        }
        if let Some(r) = self.seep_coarse_radius {
            if !(r.is_finite() && r > self.seep_radius && r <= 0.08) {
                return Err(format!(
                    "config field `seep_coarse_radius` must be larger than `seep_radius` and at most 0.08 m (got {r})"
                ));
            }
        }
        if self.float_window >= self.float_end {
            return Err(format!(
                "config field `float_window` must be shorter than `float_end` (got {} ≥ {})",
                self.float_window, self.float_end
            ));
        }
        if self.seep_times.iter().any(|t| !(t.is_finite() && *t > 0.0)) {
            return Err("config field `seep_times` must hold positive times".into());
        }
        Ok(())
    }
}

/// The tops of the fluid columns (cells of `2r` in x and y) whose centres satisfy `keep`, each as the highest
/// particle centre plus `r`: the free surface there.
fn column_tops(sim: &Simulation<D>, keep: impl Fn(Real, Real) -> bool) -> Vec<Real> {
    let r = sim.settings().particle_radius;
    let mut tops = std::collections::BTreeMap::<(i64, i64), Real>::new();
    for x in &sim.fluid().position {
        if !keep(x[0], x[1]) {
            continue;
        }
        let key = (
            (x[0] / (2.0 * r)).floor() as i64,
            (x[1] / (2.0 * r)).floor() as i64,
        );
        let top = tops.entry(key).or_insert(Real::NEG_INFINITY);
        *top = top.max(x[2] + r);
    }
    tops.into_values().collect()
}

fn median(mut v: Vec<Real>) -> Real {
    if v.is_empty() {
        return Real::NAN;
    }
    v.sort_by(Real::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// Lateral bounds `(x_min, x_max, y_min, y_max)` of the solid particles.
fn solid_footprint(sim: &Simulation<D>) -> [Real; 4] {
    sim.solid().position.iter().fold(
        [
            Real::INFINITY,
            Real::NEG_INFINITY,
            Real::INFINITY,
            Real::NEG_INFINITY,
        ],
        |b, x| {
            [
                b[0].min(x[0]),
                b[1].max(x[0]),
                b[2].min(x[1]),
                b[3].max(x[1]),
            ]
        },
    )
}

fn fluid_mass(sim: &Simulation<D>) -> Real {
    sim.fluid().mass.iter().sum()
}

/// Samples a case's time series every `interval` seconds with `sample`, and keeps the fluid mass at the start.
struct Probe<F> {
    interval: Real,
    next: Real,
    sample: F,
    rows: Vec<Vec<Real>>,
    start_mass: Real,
}

impl<F: FnMut(&Simulation<D>, &StepStats) -> Vec<Real>> Probe<F> {
    fn new(interval: Real, sample: F) -> Self {
        Self {
            interval,
            next: 0.0,
            sample,
            rows: Vec::new(),
            start_mass: Real::NAN,
        }
    }

    /// Column `c` of the rows.
    fn column(&self, c: usize) -> Vec<Real> {
        self.rows.iter().map(|r| r[c]).collect()
    }
}

impl<F: FnMut(&Simulation<D>, &StepStats) -> Vec<Real>> Observer<D> for Probe<F> {
    fn start(&mut self, sim: &Simulation<D>) -> anyhow::Result<()> {
        self.start_mass = fluid_mass(sim);
        Ok(())
    }

    fn observe(&mut self, sim: &Simulation<D>, stats: &StepStats) -> anyhow::Result<()> {
        if stats.time + 1e-9 >= self.next {
            self.next += self.interval;
            let row = (self.sample)(sim, stats);
            self.rows.push(row);
        }
        Ok(())
    }
}

/// Writes the rows of `probe` as the table `name` with `columns`.
fn write_series<F>(study: &Study, name: &str, columns: &[&str], probe: &Probe<F>)
where
    F: FnMut(&Simulation<D>, &StepStats) -> Vec<Real>,
{
    study.write_table(
        name,
        columns
            .iter()
            .enumerate()
            .map(|(c, n)| Column::new((*n).into(), probe.column(c)))
            .collect(),
    );
}

/// Writes `scene` as `<case>.scene.json` into the output directory: the scene file a user can run with
/// `porous run` (a failure is reported, not fatal).
fn write_scene(study: &Study, case: &str, scene: &Scene) {
    let path = study.out_dir.join(format!("{case}.scene.json"));
    let written = serde_json::to_string_pretty(scene)
        .map_err(anyhow::Error::from)
        .and_then(|text| std::fs::write(&path, text).map_err(anyhow::Error::from));
    if let Err(e) = written {
        eprintln!("{STUDY}: cannot write {}: {e:#}", path.display());
    }
}

/// Records the checks every case shares: fluid mass kept exactly.
fn check_mass(study: &mut Study, case: &str, start: Real, sim: &Simulation<D>) {
    let change = (fluid_mass(sim) / start - 1.0).abs();
    study.check_at_most(case, "relative fluid mass change", change, 1e-12, "1");
}

/// Green–Ampt for a Seep scene at radius `r`: the pore speed of the model's drag, the water block as the ponded
/// head, contact when the block's lowest particles (falling freely from rest) meet the body's top particles.
fn seep_prediction(scene: &Scene) -> GreenAmpt {
    let r = scene.particle_radius;
    let h = 4.0 * r;
    let body = &scene.porous_bodies[0];
    let Shape::Box(b) = &body.shape else {
        unreachable!("the Seep body is a box")
    };
    let water = &scene.fluid_blocks[0];
    let gap = (water.min[2] + r) - (b.max[2] - r) - 2.0 * r;
    GreenAmpt {
        pore_speed: body.porosity * RHO_F * G / (darcy_coefficient(D, h) * body.drag),
        ponded_head: water.max[2] - water.min[2],
        suction_head: 0.0,
        porosity: body.porosity,
        depth: b.max[2] - b.min[2],
        contact_time: (2.0 * gap.max(0.0) / G).sqrt(),
    }
}

/// Runs Seep at radius `r`; returns the largest deviation from Green–Ampt over the checked times.
fn seep(study: &mut Study, c: &Config, r: Real) -> Option<Real> {
    let case = format!("seep_r{r}");
    let scene = paper::seep().scene(r, c.seep_end, c.solid_friction);
    write_scene(study, &case, &scene);
    let ga = seep_prediction(&scene);
    println!(
        "{STUDY}: {case}: Green–Ampt u∞ = {:.4} m/s, head {:.3} m, layer {:.3} m, contact at {:.3} s",
        ga.pore_speed, ga.ponded_head, ga.depth, ga.contact_time
    );
    let mut probe = Probe::new(c.sample_interval, |_: &Simulation<D>, st: &StepStats| {
        let b = &st.bodies[0];
        vec![
            st.time,
            b.absorbed_volume / b.pore_volume,
            b.saturation_mean,
            ga.absorbed_fraction(st.time),
        ]
    });
    let sim = study.simulate::<D>(&case, &scene, &mut [&mut probe])?;
    write_series(
        study,
        &format!("{case}.csv"),
        &["time", "absorbed_fraction", "saturation_mean", "green_ampt"],
        &probe,
    );
    if r == c.seep_radius {
        write_series(
            study,
            "seep.csv",
            &["time", "absorbed_fraction", "saturation_mean", "green_ampt"],
            &probe,
        );
    }
    let mut worst: Real = 0.0;
    for &t in c.seep_times.iter().filter(|&&t| t <= c.seep_end + 1e-9) {
        let Some(row) = probe
            .rows
            .iter()
            .min_by(|a, b| (a[0] - t).abs().total_cmp(&(b[0] - t).abs()))
        else {
            continue;
        };
        worst = worst.max((row[1] - row[3]).abs());
        if r != c.seep_radius {
            // The coarse run only measures how far it is from its own prediction (the refinement check).
            println!(
                "{STUDY}: {case}: absorbed fraction at t = {t} s {:.3}, Green–Ampt {:.3}",
                row[1], row[3]
            );
            continue;
        }
        study.check_close(
            &case,
            &format!("absorbed fraction at t = {t} s against Green-Ampt"),
            row[1],
            row[3],
            c.seep_tolerance,
            "1",
        );
    }
    check_mass(study, &case, probe.start_mass, &sim);
    Some(worst)
}

/// The body's rotation from its rest state (polar part of `Σ V (x − c)(X − C)ᵀ`), as the tilt of its vertical axis
/// in degrees.
fn tilt_deg(sim: &Simulation<D>) -> Real {
    let Some(e) = sim.elastic() else {
        return Real::NAN;
    };
    let s = sim.solid();
    let n = e.index.len() as Real;
    let c: Vector<D> = e.index.iter().map(|&k| s.position[k]).sum::<Vector<D>>() / n;
    let rest_c: Vector<D> = (0..e.index.len())
        .map(|i| *e.rest_position(i))
        .sum::<Vector<D>>()
        / n;
    let mut a = Matrix::<D>::zeros();
    for (i, &k) in e.index.iter().enumerate() {
        a += (s.position[k] - c) * (e.rest_position(i) - rest_c).transpose();
    }
    let rot = polar_rotation(&a, &Matrix::<D>::identity());
    rot[(2, 2)].clamp(-1.0, 1.0).acos().to_degrees()
}

/// The water level outside the floating body: median column top more than `H` from the body and the walls.
fn outside_level(sim: &Simulation<D>, half_width: [Real; 2]) -> Real {
    let h = sim.kernel().support();
    let [x0, x1, y0, y1] = solid_footprint(sim);
    median(column_tops(sim, |x, y| {
        let away = x < x0 - h || x > x1 + h || y < y0 - h || y > y1 + h;
        let off_walls = x.abs() < half_width[0] - h && y.abs() < half_width[1] - h;
        away && off_walls
    }))
}

fn float(study: &mut Study, c: &Config) {
    let r = c.float_radius;
    let case = format!("float_r{r}");
    let paper = paper::float();
    let scene = paper.scene(r, c.float_end, c.solid_friction);
    write_scene(study, &case, &scene);
    let half_width = paper.half_width;
    // Per sample: time, submerged fraction, mean saturation, tilt, Archimedes' fraction, level, pore water above
    // the level (fraction of the pore volume above it), fill of the pores below it.
    let mut probe = Probe::new(c.sample_interval, |sim: &Simulation<D>, st: &StepStats| {
        let b = &st.bodies[0];
        let level = outside_level(sim, half_width);
        let s = sim.solid();
        let total: Real = s.volume.iter().sum();
        // Each particle stands for a layer 2r thick around its centre: the part of it below the level.
        let r = sim.settings().particle_radius;
        let below: Real = (0..s.len())
            .map(|k| s.volume[k] * ((level - s.position[k][2] + r) / (2.0 * r)).clamp(0.0, 1.0))
            .sum();
        let submerged = below / total;
        let skeleton_mass: Real = s.mass.iter().sum();
        let archimedes = (skeleton_mass + RHO_F * b.absorbed_volume) / (RHO_F * b.solid_volume);
        // Pore water per lattice volume above and below the level (Eq. 12 saturations weighted by pore volume).
        let (mut above_w, mut above_v, mut below_w, mut below_v) = (0.0, 0.0, 0.0, 0.0);
        for k in 0..s.len() {
            let pore = s.porosity[k] * s.volume[k];
            if s.position[k][2] < level {
                below_w += s.saturation[k] * pore;
                below_v += pore;
            } else {
                above_w += s.saturation[k] * pore;
                above_v += pore;
            }
        }
        vec![
            st.time,
            submerged,
            b.saturation_mean,
            tilt_deg(sim),
            archimedes,
            level,
            above_w / above_v.max(Real::MIN_POSITIVE),
            below_w / below_v.max(Real::MIN_POSITIVE),
        ]
    });
    let Some(sim) = study.simulate::<D>(&case, &scene, &mut [&mut probe]) else {
        return;
    };
    let columns = [
        "time",
        "submerged_fraction",
        "saturation_mean",
        "tilt_deg",
        "archimedes_fraction",
        "water_level",
        "saturation_above_level",
        "saturation_below_level",
    ];
    write_series(study, "float.csv", &columns, &probe);
    let window: Vec<&Vec<Real>> = probe
        .rows
        .iter()
        .filter(|row| row[0] >= c.float_end - c.float_window - 1e-9)
        .collect();
    let mean = |col: usize| window.iter().map(|r| r[col]).sum::<Real>() / window.len() as Real;
    let (sub, arch) = (mean(1), mean(4));
    println!(
        "{STUDY}: {case}: over the last {} s submerged {sub:.4}, Archimedes with the pore water {arch:.4}, \
         dry body {:.4}, mean saturation {:.4}, saturation above / below the level {:.3} / {:.3}, \
         tilt {:.2}°",
        c.float_window,
        paper.bulk_density / RHO_F,
        mean(2),
        mean(6),
        mean(7),
        mean(3),
    );
    // The waterline is resolved to about one particle radius (the level is a column top plus r, the free surface's
    // particles are not at rest density): r over the body's height.
    let height = {
        let Shape::Box(b) = &scene.porous_bodies[0].shape else {
            unreachable!("the Float body is a box")
        };
        b.max[2] - b.min[2]
    };
    study.check_close(
        &case,
        "submerged fraction against Archimedes with the measured pore water (last window)",
        sub,
        arch,
        r / height,
        "1",
    );
    check_mass(study, &case, probe.start_mass, &sim);
}

fn climb(study: &mut Study, c: &Config) {
    let r = c.climb_radius;
    let case = format!("climb_r{r}");
    let paper = paper::climb();
    let scene = paper.scene(r, c.climb_end, c.solid_friction);
    write_scene(study, &case, &scene);
    let half_width = paper.half_width;
    let mut probe = Probe::new(c.sample_interval, |sim: &Simulation<D>, st: &StepStats| {
        let h = sim.kernel().support();
        let s = sim.solid();
        let highest = |threshold: Real| {
            (0..s.len())
                .filter(|&k| s.saturation[k] > threshold)
                .map(|k| s.position[k][2])
                .fold(Real::NAN, Real::max)
        };
        let [x0, x1, y0, y1] = solid_footprint(sim);
        // The pore water's top: the highest fluid particle inside the block, a spacing in from its faces (outside
        // them the pools' water wets the faces).
        let spacing = 2.0 * sim.settings().particle_radius;
        let pore_water_top = sim
            .fluid()
            .position
            .iter()
            .filter(|p| {
                p[0] > x0 + spacing
                    && p[0] < x1 - spacing
                    && p[1] > y0 + spacing
                    && p[1] < y1 - spacing
            })
            .map(|p| p[2])
            .fold(Real::NAN, Real::max);
        let level = median(column_tops(sim, |x, y| {
            (x < x0 - 2.0 * h || x > x1 + 2.0 * h)
                && x.abs() < half_width[0] - 2.0 * h
                && y.abs() < half_width[1] - 2.0 * h
        }));
        let top = s.position.iter().map(|x| x[2]).fold(Real::NAN, Real::max);
        vec![
            st.time,
            highest(0.1),
            level,
            highest(0.9),
            top,
            pore_water_top,
        ]
    });
    let Some(sim) = study.simulate::<D>(&case, &scene, &mut [&mut probe]) else {
        return;
    };
    write_series(
        study,
        "climb.csv",
        &[
            "time",
            "wet_front",
            "pool_level",
            "saturated_front",
            "block_top",
            "pore_water_top",
        ],
        &probe,
    );
    let h = 4.0 * r;
    let body = &scene.porous_bodies[0];
    let beta = body.adhesion_falloff;
    let z_star = body.adhesion * kernel_second_moment(D, h) / (RHO_F * G * (2.0 * r).powi(3));
    // Means over the last window and the one before it (the fronts are single particles, so one sample can jump
    // by a spacing): the rises above the pools, and the room left below the block's top.
    let end = probe.rows.last().map_or(Real::NAN, |row| row[0]);
    let mean = |from: Real, to: Real, value: &dyn Fn(&[Real]) -> Real| {
        let picked: Vec<Real> = probe
            .rows
            .iter()
            .filter(|row| row[0] > from + 1e-9 && row[0] <= to + 1e-9)
            .map(|row| value(row))
            .collect();
        picked.iter().sum::<Real>() / picked.len() as Real
    };
    let w = c.climb_window;
    let wet = |row: &[Real]| row[1] - row[2];
    let saturated = |row: &[Real]| row[3] - row[2];
    let room = |row: &[Real]| row[4] - row[2];
    let wet_rise = mean(end - w, end, &wet);
    let saturated_rise = mean(end - w, end, &saturated);
    let pore_water_rise = mean(end - w, end, &|row: &[Real]| row[5] - row[2]);
    let room = mean(end - w, end, &room);
    // The model's equilibrium (MODEL.md, capillary rise): saturation 1 up to (1 − β) Z* above the pools, falling
    // linearly to 0 at Z*, so saturation s is reached at (1 − s β) Z*; no particle sits above the block's top.
    let expect = |s: Real| ((1.0 - s * beta) * z_star).min(room);
    println!(
        "{STUDY}: {case}: over the last {w} s of {end:.2} s the wet front rose {wet_rise:.3} m and the saturated front \
         {saturated_rise:.3} m above the pools, {room:.3} m below the block top (capillary model Z* = {z_star:.3} m, \
         (1 − β) Z* = {:.3} m)",
        (1.0 - beta) * z_star,
    );
    // Levelled: an exponential approach fitted to each front's rise over the last half of the run (near equilibrium
    // a Darcy-limited rise approaches its height exponentially) leaves at most 2r to come. A front still climbing
    // steadily fits no approach and leaves far more.
    for (name, rise) in [
        ("wet", &wet as &dyn Fn(&[Real]) -> Real),
        ("saturated", &saturated),
    ] {
        let (t, z): (Vec<Real>, Vec<Real>) = probe
            .rows
            .iter()
            .filter(|row| row[0] >= 0.5 * end - 1e-9 && row[2].is_finite() && rise(row).is_finite())
            .map(|row| (row[0], rise(row)))
            .unzip();
        let fitted = Approach::fit(&t, &z);
        let remaining = fitted.map_or(Real::NAN, |f| f.remaining().abs());
        if let Some(f) = fitted {
            println!(
                "{STUDY}: {case}: {name} front's rise from {:.2} s fits {:.3} − {:.3}·exp(−(t − {:.2})/{:.2}) m \
                 (rms {:.4} m{}): {:.3} m still to come",
                f.start,
                f.asymptote,
                f.amplitude,
                f.start,
                f.time_constant,
                f.rms,
                if f.bounded { ", no curvature: still climbing steadily" } else { "" },
                f.remaining(),
            );
        }
        study.check_at_most(
            &case,
            &format!("{name} front: rise still to come by the exponential approach fitted over the last half (levelled: at most 2r)"),
            remaining,
            2.0 * r,
            "m",
        );
    }
    study.check_close(
        &case,
        &format!(
            "mean rise of the wet front (S > 0.1), last {w} s: (1 - 0.1 beta) Z* or the block top"
        ),
        wet_rise,
        expect(0.1),
        2.0 * r,
        "m",
    );
    study.check_close(
        &case,
        &format!("mean rise of the saturated front (S > 0.9), last {w} s: (1 - 0.9 beta) Z* or the block top"),
        saturated_rise,
        expect(0.9),
        2.0 * r,
        "m",
    );
    // Where the pore water ends: the model's saturation reaches 0 at Z*. This measures the fluid itself, not the
    // solid's kernel-smoothed saturation (Eq. 12), which reaches above the last wet pore.
    study.check_close(
        &case,
        &format!("mean rise of the pore water's top (highest fluid particle inside the block), last {w} s: Z* or the block top"),
        pore_water_rise,
        expect(0.0),
        2.0 * r,
        "m",
    );
    check_mass(study, &case, probe.start_mass, &sim);
}

fn main() {
    let (mut study, c) = Study::start::<Config>(STUDY);
    for part in c.parts.clone() {
        match part.as_str() {
            "seep" => {
                let fine = seep(&mut study, &c, c.seep_radius);
                if let Some(coarse_r) = c.seep_coarse_radius {
                    let coarse = seep(&mut study, &c, coarse_r);
                    if let (Some(fine), Some(coarse)) = (fine, coarse) {
                        study.check_at_most(
                            &format!("seep_r{}", c.seep_radius),
                            &format!(
                                "largest Green-Ampt deviation (at most that at r = {coarse_r} m)"
                            ),
                            fine,
                            coarse,
                            "1",
                        );
                    }
                }
            }
            "float" => float(&mut study, &c),
            "climb" => climb(&mut study, &c),
            _ => unreachable!("validated"),
        }
    }
    study.finish();
}
