//! What a reviewer says, as the journal holds it ([`Entry`]: a verdict, a photo's label,
//! cells' labels), and the labels in force once the journal is folded ([`Labels`]: a later
//! entry for the same thing overrides an earlier one; a `null` label takes it back).

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// The journal's entry format.
pub const JOURNAL_FORMAT: u32 = 1;

/// A reviewer's word on a decision.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Verdict {
    /// The decision was right.
    Agree,
    /// The decision was wrong.
    Disagree,
    /// Not sure, or nothing to say: reviewed, no verdict.
    Skip,
}

impl Verdict {
    /// Its name in the files.
    pub fn as_str(self) -> &'static str {
        match self {
            Verdict::Agree => "agree",
            Verdict::Disagree => "disagree",
            Verdict::Skip => "skip",
        }
    }
}

/// One cell's label (`label: null` takes it back); `x`, `y`: where it was clicked, in the
/// frame's pixels (absent when the model's class was confirmed without a click).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CellLabel {
    /// Grid row.
    pub row: u32,
    /// Grid column.
    pub col: u32,
    /// A class name, or none.
    pub label: Option<String>,
    /// Pixel column clicked.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x: Option<f64>,
    /// Pixel row clicked.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y: Option<f64>,
}

/// What an entry says.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum Label {
    /// The verdict on frame set `seq`'s decision.
    Verdict {
        /// Frame set.
        seq: u64,
        /// The word.
        verdict: Verdict,
    },
    /// The image-level label of a camera's photo.
    Image {
        /// Frame set.
        seq: u64,
        /// Camera.
        camera: String,
        /// A class name, or none.
        label: Option<String>,
    },
    /// Cells of a camera's photo.
    Cells {
        /// Frame set.
        seq: u64,
        /// Camera.
        camera: String,
        /// The cells.
        cells: Vec<CellLabel>,
    },
}

impl Label {
    /// The frame set it is about.
    pub fn seq(&self) -> u64 {
        match self {
            Label::Verdict { seq, .. } | Label::Image { seq, .. } | Label::Cells { seq, .. } => {
                *seq
            }
        }
    }
}

/// A journal line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    /// [`JOURNAL_FORMAT`].
    pub format: u32,
    /// When it was given (ms since the Unix epoch).
    pub at_ms: u64,
    /// Who gave it.
    pub reviewer: String,
    /// What it says.
    #[serde(flatten)]
    pub label: Label,
}

/// A cell's label in force.
#[derive(Debug, Clone, PartialEq)]
pub struct CellState {
    /// Class name.
    pub label: String,
    /// Where it was clicked (x, y in frame pixels).
    pub point: Option<(f64, f64)>,
}

/// The labels in force, the journal folded.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Labels {
    /// Per frame set: the verdict and when.
    pub verdicts: BTreeMap<u64, (Verdict, u64)>,
    /// Per (frame set, camera): the photo's label.
    pub images: BTreeMap<(u64, String), String>,
    /// Per (frame set, camera, row, col): the cell's label.
    pub cells: BTreeMap<(u64, String, u32, u32), CellState>,
}

impl Labels {
    /// Folds one entry in (a later one overrides).
    pub fn apply(&mut self, e: &Entry) {
        match &e.label {
            Label::Verdict { seq, verdict } => {
                self.verdicts.insert(*seq, (*verdict, e.at_ms));
            }
            Label::Image { seq, camera, label } => {
                let k = (*seq, camera.clone());
                match label {
                    Some(l) => self.images.insert(k, l.clone()),
                    None => self.images.remove(&k),
                };
            }
            Label::Cells { seq, camera, cells } => {
                for c in cells {
                    let k = (*seq, camera.clone(), c.row, c.col);
                    match &c.label {
                        Some(l) => {
                            let point = c.x.zip(c.y);
                            self.cells.insert(
                                k,
                                CellState {
                                    label: l.clone(),
                                    point,
                                },
                            );
                        }
                        None => {
                            self.cells.remove(&k);
                        }
                    }
                }
            }
        }
    }

    /// The labels of frame set `seq`, as the page shows them.
    pub fn of_set(&self, seq: u64) -> serde_json::Value {
        let images: BTreeMap<&str, &str> = self
            .images
            .range((seq, String::new())..)
            .take_while(|((s, _), _)| *s == seq)
            .map(|((_, c), l)| (c.as_str(), l.as_str()))
            .collect();
        let mut cells: BTreeMap<&str, Vec<(u32, u32, &str)>> = BTreeMap::new();
        for ((_, cam, r, c), st) in self
            .cells
            .range((seq, String::new(), 0, 0)..)
            .take_while(|((s, ..), _)| *s == seq)
        {
            cells
                .entry(cam.as_str())
                .or_default()
                .push((*r, *c, st.label.as_str()));
        }
        serde_json::json!({
            "verdict": self.verdicts.get(&seq).map(|(v, _)| v.as_str()),
            "images": images,
            "cells": cells,
        })
    }
}
