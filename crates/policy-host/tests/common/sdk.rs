//! The host's frame as the SDK's: what a plugin compiled natively is given (the benches'
//! baselines and the built-ins' native comparisons).

use rgs_policy_host::{FrameAnalysis, Level};

/// The SDK's view of a host frame.
pub fn to_sdk(f: &FrameAnalysis) -> rgs_policy_sdk::FrameAnalysis {
    rgs_policy_sdk::FrameAnalysis {
        frame_index: f.frame_index,
        timestamp_ns: f.timestamp_ns,
        level: match f.level {
            Level::Patch => rgs_policy_sdk::Level::Patch,
            Level::Image => rgs_policy_sdk::Level::Image,
        },
        classes: f.classes.clone(),
        alpha: f.alpha,
        cameras: f
            .cameras
            .iter()
            .map(|c| rgs_policy_sdk::Camera {
                id: c.id.clone(),
                side: c.side.clone(),
                rows: c.rows,
                cols: c.cols,
                probs: c.probs.clone(),
            })
            .collect(),
    }
}
