//! What happened to a dispenser's drop, in the operator's words and in the colours every view
//! uses (overlay banners, the live console, the report, the GeoJSON and KML tracks).
//!
//! The colours are chosen to be read on a tablet in sunlight: saturated, high contrast pairs,
//! no pastel. Each state has its own background and a text colour of the opposite lightness:
//! late is black on saturated amber, held is white on dark blue, spacing is black on white
//! with a thick black border (white alone would vanish against a bright screen edge), a drop
//! made is white on dark green, no drop white on dark red (the "no deploy" red of every
//! view), empty white on black, a refused trigger black on magenta (an alarm that looks like
//! nothing else), scheduled black on saturated cyan, cancelled and anything unknown white on
//! dark grey.

/// What became of one dispenser's drop on one frame set (from the record's
/// `actuation[].outcome`).
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DropState {
    /// `deployed`: the trigger was sent.
    Dropped,
    /// `scheduled`: a timed drop queued for its moment (its trigger line not read yet).
    Scheduled,
    /// `late`: it wanted to drop, but the decision came after the latency budget.
    Late,
    /// `paused` (the crew held drops), `stopping` (a stop signal), `depth` (outside
    /// `vessel.depth_m`), `stationary` (the boat made no way): it wanted to drop and was held.
    Held(&'static str),
    /// `too-close`: within `min_spacing_m` of the last drop.
    Spacing,
    /// `empty`: no device left.
    Empty,
    /// `sink-failed`: the trigger sink refused it.
    Failed,
    /// `cancelled`: a timed drop never sent.
    Cancelled,
    /// `no-deploy`: nothing to drop.
    NoDrop,
    /// An outcome this build does not know, shown as written.
    Other(String),
}

/// A state's colours: background, text, and whether it needs a thick border to stand out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Palette {
    /// Background, RGB.
    pub bg: [u8; 3],
    /// Text, RGB.
    pub fg: [u8; 3],
    /// Drawn with a thick black border (a light background).
    pub border: bool,
}

const WHITE: [u8; 3] = [255, 255, 255];
const BLACK: [u8; 3] = [0, 0, 0];

/// The banner colour of a deploy decision (white text).
pub const DEPLOY_BG: [u8; 3] = [20, 110, 40];
/// The banner colour of a no-deploy decision (white text).
pub const NO_DEPLOY_BG: [u8; 3] = [140, 20, 20];

impl DropState {
    /// The state of a record's `outcome`.
    pub fn from_outcome(outcome: &str) -> DropState {
        match outcome {
            "deployed" => DropState::Dropped,
            "scheduled" => DropState::Scheduled,
            "late" => DropState::Late,
            "paused" => DropState::Held("crew pause"),
            "stopping" => DropState::Held("stop signal"),
            "depth" => DropState::Held("depth"),
            "stationary" => DropState::Held("boat stationary"),
            "too-close" => DropState::Spacing,
            "empty" => DropState::Empty,
            "sink-failed" => DropState::Failed,
            "cancelled" => DropState::Cancelled,
            "no-deploy" => DropState::NoDrop,
            other => DropState::Other(other.to_string()),
        }
    }

    /// The operator's word: `dropped`, `scheduled`, `late`, `held`, `spacing`, `empty`,
    /// `failed`, `cancelled`, `no drop`, or the outcome as written.
    pub fn word(&self) -> &str {
        match self {
            DropState::Dropped => "dropped",
            DropState::Scheduled => "scheduled",
            DropState::Late => "late",
            DropState::Held(_) => "held",
            DropState::Spacing => "spacing",
            DropState::Empty => "empty",
            DropState::Failed => "failed",
            DropState::Cancelled => "cancelled",
            DropState::NoDrop => "no drop",
            DropState::Other(s) => s,
        }
    }

    /// The word with why, when there is more to say: `held (crew pause)`.
    pub fn label(&self) -> String {
        match self {
            DropState::Held(why) => format!("held ({why})"),
            s => s.word().to_string(),
        }
    }

    /// Why it was held, for `held`: `crew pause`, `stop signal`, `depth`, `boat stationary`.
    pub fn why(&self) -> Option<&'static str> {
        match self {
            DropState::Held(why) => Some(why),
            _ => None,
        }
    }

    /// A CSS class / style id: `dropped`, ..., `no-drop`, `other`.
    pub fn key(&self) -> &'static str {
        match self {
            DropState::Dropped => "dropped",
            DropState::Scheduled => "scheduled",
            DropState::Late => "late",
            DropState::Held(_) => "held",
            DropState::Spacing => "spacing",
            DropState::Empty => "empty",
            DropState::Failed => "failed",
            DropState::Cancelled => "cancelled",
            DropState::NoDrop => "no-drop",
            DropState::Other(_) => "other",
        }
    }

    /// The policy wanted a drop here (every state but `no drop`).
    pub fn wanted(&self) -> bool {
        !matches!(self, DropState::NoDrop)
    }

    /// The colours the state is shown in.
    pub fn palette(&self) -> Palette {
        let (bg, fg, border) = match self {
            DropState::Dropped => (DEPLOY_BG, WHITE, false),
            DropState::Scheduled => ([0, 200, 230], BLACK, false),
            DropState::Late => ([255, 176, 0], BLACK, false),
            DropState::Held(_) => ([13, 43, 143], WHITE, false),
            DropState::Spacing => (WHITE, BLACK, true),
            DropState::Empty => (BLACK, WHITE, false),
            DropState::Failed => ([230, 0, 200], BLACK, false),
            DropState::NoDrop => (NO_DEPLOY_BG, WHITE, false),
            DropState::Cancelled | DropState::Other(_) => ([80, 80, 80], WHITE, false),
        };
        Palette { bg, fg, border }
    }

    /// For a track: how much a point's state says, most first (a set whose port dropped and
    /// whose starboard was held is a drop).
    pub fn rank(&self) -> u8 {
        match self {
            DropState::Dropped => 0,
            DropState::Scheduled => 1,
            DropState::Failed => 2,
            DropState::Late => 3,
            DropState::Held(_) => 4,
            DropState::Spacing => 5,
            DropState::Empty => 6,
            DropState::Cancelled => 7,
            DropState::Other(_) => 8,
            DropState::NoDrop => 9,
        }
    }

    /// One state of each kind, in [`DropState::rank`] order: what a legend lists.
    pub fn legend() -> Vec<DropState> {
        vec![
            DropState::Dropped,
            DropState::Scheduled,
            DropState::Failed,
            DropState::Late,
            DropState::Held("crew pause, stop signal, depth or boat stationary"),
            DropState::Spacing,
            DropState::Empty,
            DropState::Cancelled,
            DropState::NoDrop,
        ]
    }
}

/// `#rrggbb` of a colour.
pub fn hex(c: [u8; 3]) -> String {
    format!("#{:02x}{:02x}{:02x}", c[0], c[1], c[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    /// WCAG relative luminance contrast between two sRGB colours.
    fn contrast(a: [u8; 3], b: [u8; 3]) -> f64 {
        let lum = |c: [u8; 3]| {
            let ch = |v: u8| {
                let v = f64::from(v) / 255.0;
                if v <= 0.03928 {
                    v / 12.92
                } else {
                    ((v + 0.055) / 1.055).powf(2.4)
                }
            };
            0.2126 * ch(c[0]) + 0.7152 * ch(c[1]) + 0.0722 * ch(c[2])
        };
        let (x, y) = (lum(a), lum(b));
        (x.max(y) + 0.05) / (x.min(y) + 0.05)
    }

    #[test]
    fn every_outcome_has_a_word_and_readable_colours() {
        let words: Vec<String> = [
            "deployed",
            "scheduled",
            "late",
            "paused",
            "stopping",
            "depth",
            "stationary",
            "too-close",
            "empty",
            "sink-failed",
            "cancelled",
            "no-deploy",
            "something-new",
        ]
        .iter()
        .map(|o| DropState::from_outcome(o).label())
        .collect();
        assert_eq!(
            words,
            [
                "dropped",
                "scheduled",
                "late",
                "held (crew pause)",
                "held (stop signal)",
                "held (depth)",
                "held (boat stationary)",
                "spacing",
                "empty",
                "failed",
                "cancelled",
                "no drop",
                "something-new"
            ]
        );
        for s in DropState::legend()
            .into_iter()
            .chain([DropState::Other("x".into())])
        {
            let p = s.palette();
            // WCAG AA for large text is 3; these are held to 4.5 (AA for body text).
            assert!(contrast(p.bg, p.fg) >= 4.5, "{s:?}: {p:?}");
        }
        assert_eq!(DropState::Late.palette().fg, BLACK, "black on amber");
        assert_eq!(hex([255, 176, 0]), "#ffb000");
    }
}
