//! Inflows and drains (`sources`): the mass balance is exact, drains leave no fluid behind, and an inflow holds its
//! free surface at the requested level while a drain pulls water away.

use porous_sph::math::Real;
use porous_sph::scene::Scene;
use porous_sph::solver::Simulation;
use std::collections::HashSet;

const R: Real = 0.01;
const LEVEL: Real = 0.2;

fn channel() -> Scene {
    Scene::from_json(&format!(
        r#"{{
      "dim": 2, "particle_radius": {R}, "end_time": 1.5, "time_step": {{"fixed": 0.001}},
      "fluid": {{"viscosity": 0.01}},
      "fluid_blocks": [{{"min": [0.0, 0.0], "max": [0.6, 0.2]}}],
      "boundaries": [{{"tank": {{"min": [0.0, 0.0], "max": [0.6, 0.4], "open_top": true}}}}],
      "inflows": [{{"min": [0.0, 0.0], "max": [0.1, 0.4], "level": {LEVEL}}}],
      "drains": [{{"min": [0.56, -0.1], "max": [0.7, 0.04]}}]
    }}"#
    ))
    .unwrap()
}

#[test]
fn inflow_and_drain_balance_the_fluid_exactly_and_hold_the_level() {
    let scene = channel();
    let mut sim = Simulation::<2>::from_scene(&scene).unwrap();
    let f = sim.fluid();
    let v_f = f.mass[0] / sim.settings().rest_density;
    let n0 = f.len();
    let m0: Real = f.mass.iter().sum();
    let mut tops = Vec::new();
    while sim.time() < scene.end_time {
        let s = sim.step().unwrap();
        let f = sim.fluid();
        assert_eq!(s.fluid_particles, f.len());
        // Volumes count whole particles: current = initial + added − drained, to round-off.
        let balance = n0 as Real * v_f + s.inflow_volume - s.drained_volume;
        assert!(
            (f.len() as Real * v_f - balance).abs() < 1e-9 * balance,
            "step {}: {} particles, balance {} particles",
            s.step,
            f.len(),
            balance / v_f
        );
        let m: Real = f.mass.iter().sum();
        assert!((m - (m0 + 1000.0 * (s.inflow_volume - s.drained_volume))).abs() < 1e-9 * m);
        assert!(
            !f.position.iter().any(|x| x[0] >= 0.56 && x[1] <= 0.04),
            "step {}: fluid left in the drain",
            s.step,
        );
        if sim.time() > 0.5 {
            // Highest centre per column of the inflow region (module docs of `sources`).
            let mut top = [Real::NEG_INFINITY; 5];
            for x in &f.position {
                if x[0] < 0.1 {
                    let c = ((x[0] / (2.0 * R)) as usize).min(4);
                    top[c] = top[c].max(x[1]);
                }
            }
            tops.push(top.iter().sum::<Real>() / 5.0);
        }
    }
    let f = sim.fluid();
    let ids: HashSet<u32> = f.id.iter().copied().collect();
    assert_eq!(ids.len(), f.len(), "ids must stay unique");
    let s = sim.step().unwrap();
    assert!(s.inflow_volume > 0.01, "inflow {}", s.inflow_volume);
    assert!(s.drained_volume > 0.01, "drained {}", s.drained_volume);
    // The free surface (top centres + r) averaged over the last second: at the level within one spacing.
    let surface = tops.iter().sum::<Real>() / tops.len() as Real + R;
    assert!(
        (surface - LEVEL).abs() <= 2.0 * R,
        "surface in the inflow region at {surface}, level {LEVEL}"
    );
}
