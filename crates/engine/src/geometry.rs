//! The seabed under a frame set: the water depth at its time (the echo sounder), each
//! camera's height above the seabed (depth less its `draft_m`), the footprint along the
//! track it sees (`fov_deg.along`), and so the time a spot stays in view: the set's latency
//! budget. Without a depth, or cameras that give their draft and field of view, the
//! profile's fixed budget holds.

use crate::plan::RunPlan;
use rgs_log::SeabedDepth;

/// What a frame set's depth gives.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SetGeometry {
    /// The depth and what follows from it, when a depth is known.
    pub depth: Option<SeabedDepth>,
    /// The budget the set is held to (ms): the explicit `vessel.latency_budget_ms` when
    /// shorter, else the time in view of the smallest depth-derived footprint, else the
    /// profile's fixed budget.
    pub budget_ms: Option<f64>,
}

/// The geometry of a set with `depth` (metres, and the reading's age in ms) under it.
pub fn set_geometry(plan: &RunPlan, depth: Option<(f64, u64)>) -> SetGeometry {
    let p = &plan.profile;
    let fixed = plan.budget_ms();
    let Some((depth_m, age_ms)) = depth else {
        return SetGeometry {
            depth: None,
            budget_ms: fixed,
        };
    };
    let heights: Vec<(f64, &rgs_profile::Camera)> = p
        .cameras
        .iter()
        .filter_map(|c| c.draft_m.map(|d| (depth_m - d.get(), c)))
        .collect();
    let altitude_m = heights.iter().map(|(a, _)| *a).reduce(f64::min);
    let footprint_along_m = heights
        .iter()
        .filter_map(|(a, c)| c.footprint_along_at(*a))
        .reduce(f64::min);
    let in_view = footprint_along_m.map(|f| f / p.vessel.speed_mps.get() * 1000.0);
    let budget_ms = match (p.vessel.latency_budget_ms.map(|b| b.get()), in_view) {
        (Some(b), Some(v)) => Some(b.min(v)),
        (Some(b), None) => Some(b),
        (None, Some(v)) => Some(v),
        (None, None) => fixed,
    };
    SetGeometry {
        depth: Some(SeabedDepth {
            depth_m,
            age_ms,
            altitude_m,
            footprint_along_m,
        }),
        budget_ms,
    }
}
