//! Built-in policy `spatial-aggregation`: the paper's small CNN over the
//! per-patch probability grid `[3, rows, cols]` (channels in class order
//! no_deploy, coral, deploy, found by NAME in the analysis), outputting a
//! deploy probability; the device drops iff the probability > alpha (paper's
//! operating point 0.3).
//!
//! The weights arrive as an `init` asset (default name `weights`) in the
//! `RGSW` format of README.md; `tools/convert_weights.py` writes it from a
//! PyTorch state dict (or an `.npz` of the same keys).
//!
//! Each camera's grid goes through the network on its own; a side's score is
//! the mean over its cameras, the vessel-wide score the mean over all cameras.

pub mod net;
pub mod weights;

use net::{Net, NetError};
use rgs_policy_sdk::{
    Asset, Decision, FrameAnalysis, FrameError, Level, Metadata, Policy, SideDecision, argmax,
};
use serde::Deserialize;
use weights::WeightsError;

/// Settings (JSON object); every key is optional.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Settings {
    /// Name of the `init` asset holding the weights.
    pub weights_asset: String,
    /// Decide per side when the analysis has cameras on several sides.
    pub per_side: bool,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            weights_asset: "weights".to_string(),
            per_side: true,
        }
    }
}

const SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "spatial-aggregation settings",
  "type": "object",
  "additionalProperties": false,
  "properties": {
    "weights_asset": {"type": "string", "minLength": 1, "default": "weights",
                      "description": "name of the init asset holding the RGSW weights"},
    "per_side": {"type": "boolean", "default": true}
  }
}"#;

/// The spatial-aggregation policy.
#[derive(Debug, Clone)]
pub struct SpatialAggregation {
    settings: Settings,
    net: Net,
}

/// Why the spatial-aggregation policy cannot start or decide.
#[derive(Debug, thiserror::Error)]
pub enum SpatialAggregationError {
    /// The settings text is not a [`Settings`] object.
    #[error("invalid settings: {0}")]
    Settings(serde_json::Error),
    /// No asset of the name the settings give.
    #[error(
        "spatial-aggregation needs the weights asset `{wanted}` (got: [{}])",
        .given.join(", ")
    )]
    MissingWeights {
        /// The asset name from the settings.
        wanted: String,
        /// The names of the assets given.
        given: Vec<String>,
    },
    /// The weights asset is not `RGSW` v1.
    #[error(transparent)]
    Weights(#[from] WeightsError),
    /// The weights do not make the network, or a grid does not fit it.
    #[error(transparent)]
    Net(#[from] NetError),
    /// The frame analysis is malformed, lacks alpha or one of the three classes.
    #[error(transparent)]
    Frame(#[from] FrameError),
}

fn parse_settings(text: &str) -> Result<Settings, SpatialAggregationError> {
    if text.trim().is_empty() {
        return Ok(Settings::default());
    }
    serde_json::from_str(text).map_err(SpatialAggregationError::Settings)
}

impl SpatialAggregation {
    /// Deploy probability of each camera, in camera order.
    pub fn camera_scores(
        &self,
        frame: &FrameAnalysis,
    ) -> Result<Vec<f32>, SpatialAggregationError> {
        let order = [
            frame.class_index("no_deploy")?,
            frame.class_index("coral")?,
            frame.class_index("deploy")?,
        ];
        let n = frame.classes.len();
        let mut out = Vec::with_capacity(frame.cameras.len());
        for cam in &frame.cameras {
            let hw = cam.patch_count();
            let mut grid = vec![0.0f32; 3 * hw];
            for (p, v) in cam.patches(n).enumerate() {
                for (ch, &k) in order.iter().enumerate() {
                    grid[ch * hw + p] = v[k];
                }
            }
            out.push(
                self.net
                    .forward(&grid, cam.rows as usize, cam.cols as usize)?,
            );
        }
        Ok(out)
    }
}

impl Policy for SpatialAggregation {
    type Error = SpatialAggregationError;

    fn metadata() -> Metadata {
        Metadata {
            name: "spatial-aggregation".to_string(),
            version: env!("CARGO_PKG_VERSION").to_string(),
            levels: vec![Level::Patch],
            settings_schema: SCHEMA.to_string(),
            needs_alpha: true,
        }
    }

    fn init(settings: &str, assets: Vec<Asset>) -> Result<Self, SpatialAggregationError> {
        let settings = parse_settings(settings)?;
        let asset = assets
            .iter()
            .find(|a| a.name == settings.weights_asset)
            .ok_or_else(|| SpatialAggregationError::MissingWeights {
                wanted: settings.weights_asset.clone(),
                given: assets.iter().map(|a| a.name.clone()).collect(),
            })?;
        let tensors = weights::parse(&asset.bytes)?;
        let net = Net::from_tensors(&tensors)?;
        Ok(SpatialAggregation { settings, net })
    }

    fn decide(&mut self, frame: &FrameAnalysis) -> Result<Decision, SpatialAggregationError> {
        frame.check()?;
        let alpha = frame.require_alpha()?;
        let scores = self.camera_scores(frame)?;
        let mean = |side: Option<&str>| {
            let v: Vec<f32> = frame
                .cameras
                .iter()
                .zip(&scores)
                .filter(|(c, _)| side.is_none_or(|s| c.side == s))
                .map(|(_, &s)| s)
                .collect();
            v.iter().sum::<f32>() / v.len().max(1) as f32
        };
        let score = mean(None).clamp(0.0, 1.0);
        let deploy = score > alpha;
        let mut sides = Vec::new();
        let side_names = frame.sides();
        if self.settings.per_side && side_names.len() > 1 {
            for s in side_names {
                let sc = mean(Some(s)).clamp(0.0, 1.0);
                sides.push(SideDecision {
                    side: s.to_string(),
                    deploy: sc > alpha,
                    score: sc,
                });
            }
        }
        let k_coral = frame.class_index("coral")?;
        let n = frame.classes.len();
        let (mut coral, mut total) = (0usize, 0usize);
        for cam in &frame.cameras {
            for p in cam.patches(n) {
                total += 1;
                if argmax(p) == Some(k_coral) {
                    coral += 1;
                }
            }
        }
        Ok(Decision {
            deploy,
            score,
            sides,
            coverage: Some(coral as f32 / total.max(1) as f32),
            reason: format!(
                "spatial network p(deploy) = {score:.3} {} alpha {alpha:.3}",
                if deploy { ">" } else { "<=" }
            ),
        })
    }
}

rgs_policy_sdk::register_policy!(SpatialAggregation);
