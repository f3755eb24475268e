//! Plain-Rust mirror of the WIT types, with helpers that every policy needs.

/// What is wrong with a frame analysis, as the SDK's checks find it.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    /// The analysis names no class.
    #[error("frame analysis has no classes")]
    NoClasses,
    /// The analysis has no camera.
    #[error("frame analysis has no cameras")]
    NoCameras,
    /// A camera's probabilities do not fill its grid.
    #[error(
        "camera `{camera}`: {got} probabilities for a {rows}x{cols} grid of {classes} classes (expected {expected})"
    )]
    GridSize {
        /// The camera's id.
        camera: String,
        /// Values it holds.
        got: usize,
        /// Grid rows.
        rows: u32,
        /// Grid columns.
        cols: u32,
        /// Classes per patch.
        classes: usize,
        /// `rows * cols * classes`.
        expected: usize,
    },
    /// A camera's probability that is NaN or infinite.
    #[error("camera `{camera}`: probability {index} is not finite ({value})")]
    NotFinite {
        /// The camera's id.
        camera: String,
        /// Index into its flat `probs`.
        index: usize,
        /// The value.
        value: f32,
    },
    /// A class the policy looks for by name is not in the analysis.
    #[error("class `{name}` is not among the analysis classes [{}]", .classes.join(", "))]
    UnknownClass {
        /// The class looked for.
        name: String,
        /// The analysis' classes.
        classes: Vec<String>,
    },
    /// The analysis' alpha is NaN or infinite.
    #[error("alpha is not finite ({0})")]
    AlphaNotFinite(f32),
    /// The policy needs alpha and the analysis has none.
    #[error("this policy needs alpha, and the frame analysis has none")]
    NoAlpha,
}

/// Classifier level the frame analysis comes from: the guest's mirror of the WIT `level`
/// (the host's counterpart is the classifier level of the profile); the SDK's bindings
/// convert between the two with `From`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Level {
    /// One probability vector per patch of a rows x cols grid.
    Patch,
    /// One probability vector for the whole image.
    Image,
}

/// One camera's share of a frame analysis.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    pub id: String,
    pub side: String,
    pub rows: u32,
    pub cols: u32,
    /// Flat row-major `[patch][class]`.
    pub probs: Vec<f32>,
}

/// What the classifier saw in one frame set.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameAnalysis {
    pub frame_index: u64,
    pub timestamp_ns: Option<u64>,
    pub level: Level,
    pub classes: Vec<String>,
    pub alpha: Option<f32>,
    pub cameras: Vec<Camera>,
}

/// The decision for one side of the vessel.
#[derive(Debug, Clone, PartialEq)]
pub struct SideDecision {
    pub side: String,
    pub deploy: bool,
    pub score: f32,
}

/// A policy's answer for one frame set.
#[derive(Debug, Clone, PartialEq)]
pub struct Decision {
    pub deploy: bool,
    /// In [0, 1].
    pub score: f32,
    /// Per-side decisions; empty when deciding for the whole vessel.
    pub sides: Vec<SideDecision>,
    pub coverage: Option<f32>,
    /// Short, human-readable (the host refuses very long reasons).
    pub reason: String,
}

/// Static description of a policy.
#[derive(Debug, Clone, PartialEq)]
pub struct Metadata {
    pub name: String,
    pub version: String,
    pub levels: Vec<Level>,
    /// JSON Schema of the settings object.
    pub settings_schema: String,
    pub needs_alpha: bool,
}

/// A named blob handed to `init`.
#[derive(Debug, Clone, PartialEq)]
pub struct Asset {
    pub name: String,
    pub bytes: Vec<u8>,
}

impl Camera {
    /// Number of patches (rows x cols).
    pub fn patch_count(&self) -> usize {
        self.rows as usize * self.cols as usize
    }

    /// Checks that `probs` holds `rows * cols * n_classes` finite values.
    pub fn check(&self, n_classes: usize) -> Result<(), FrameError> {
        let want = self.patch_count() * n_classes;
        if n_classes == 0 {
            return Err(FrameError::NoClasses);
        }
        if self.probs.len() != want {
            return Err(FrameError::GridSize {
                camera: self.id.clone(),
                got: self.probs.len(),
                rows: self.rows,
                cols: self.cols,
                classes: n_classes,
                expected: want,
            });
        }
        if let Some(i) = self.probs.iter().position(|p| !p.is_finite()) {
            return Err(FrameError::NotFinite {
                camera: self.id.clone(),
                index: i,
                value: self.probs[i],
            });
        }
        Ok(())
    }

    /// The per-patch probability vectors, row-major.
    pub fn patches(&self, n_classes: usize) -> impl Iterator<Item = &[f32]> {
        self.probs.chunks_exact(n_classes.max(1))
    }
}

/// Index of the largest value (the first one on ties); `None` for an empty slice.
pub fn argmax(v: &[f32]) -> Option<usize> {
    let mut best: Option<(usize, f32)> = None;
    for (i, &x) in v.iter().enumerate() {
        match best {
            Some((_, b)) if x <= b => {}
            _ => best = Some((i, x)),
        }
    }
    best.map(|(i, _)| i)
}

impl FrameAnalysis {
    /// Index of class `name` in [`FrameAnalysis::classes`], or an error naming it.
    pub fn class_index(&self, name: &str) -> Result<usize, FrameError> {
        self.classes
            .iter()
            .position(|c| c == name)
            .ok_or_else(|| FrameError::UnknownClass {
                name: name.to_string(),
                classes: self.classes.clone(),
            })
    }

    /// Checks every camera's grid (see [`Camera::check`]) and that there is one.
    pub fn check(&self) -> Result<(), FrameError> {
        if self.cameras.is_empty() {
            return Err(FrameError::NoCameras);
        }
        for c in &self.cameras {
            c.check(self.classes.len())?;
        }
        Ok(())
    }

    /// The distinct camera sides, in order of first appearance.
    pub fn sides(&self) -> Vec<&str> {
        let mut out: Vec<&str> = Vec::new();
        for c in &self.cameras {
            if !out.contains(&c.side.as_str()) {
                out.push(&c.side);
            }
        }
        out
    }

    /// The alpha, or an error saying the policy needs one.
    pub fn require_alpha(&self) -> Result<f32, FrameError> {
        match self.alpha {
            Some(a) if a.is_finite() => Ok(a),
            Some(a) => Err(FrameError::AlphaNotFinite(a)),
            None => Err(FrameError::NoAlpha),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(probs: Vec<f32>) -> FrameAnalysis {
        FrameAnalysis {
            frame_index: 0,
            timestamp_ns: None,
            level: Level::Patch,
            classes: vec!["no_deploy".into(), "coral".into(), "deploy".into()],
            alpha: Some(0.4),
            cameras: vec![Camera {
                id: "c0".into(),
                side: "port".into(),
                rows: 1,
                cols: 2,
                probs,
            }],
        }
    }

    #[test]
    fn argmax_takes_first_of_ties_and_handles_empty() {
        assert_eq!(argmax(&[0.2, 0.5, 0.5]), Some(1));
        assert_eq!(argmax(&[0.9, 0.05, 0.05]), Some(0));
        assert_eq!(argmax(&[]), None);
    }

    #[test]
    fn check_reports_shape_and_nan() {
        let ok = frame(vec![0.1, 0.2, 0.7, 0.3, 0.3, 0.4]);
        assert!(ok.check().is_ok());
        let short = frame(vec![0.1, 0.2, 0.7]);
        let e = short.check().unwrap_err().to_string();
        assert!(e.contains("expected 6"), "{e}");
        let nan = frame(vec![0.1, f32::NAN, 0.7, 0.3, 0.3, 0.4]);
        let e = nan.check().unwrap_err().to_string();
        assert!(e.contains("probability 1 is not finite"), "{e}");
    }

    #[test]
    fn class_index_by_name() {
        let f = frame(vec![]);
        assert_eq!(f.class_index("deploy"), Ok(2));
        let e = f.class_index("sand").unwrap_err().to_string();
        assert!(e.contains("`sand`"), "{e}");
    }

    #[test]
    fn sides_in_first_appearance_order() {
        let mut f = frame(vec![]);
        let mut c = f.cameras[0].clone();
        c.side = "starboard".into();
        f.cameras.push(c);
        f.cameras.push(f.cameras[0].clone());
        assert_eq!(f.sides(), vec!["port", "starboard"]);
    }
}
