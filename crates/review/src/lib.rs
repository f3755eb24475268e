//! `rgs review`: a person goes through a recorded survey, frame set by frame set, and says
//! whether each drop decision was right (agree, disagree, skip), corrects the class of grid
//! cells and gives each photo an image-level label.
//!
//! - [`survey`] reads the survey folder: its decision log, overlays and frames, the grid
//!   cells of each camera's frame (as the model cut them), the model's classes.
//! - [`order`] puts the frame sets in the order they are shown: by time, or those that
//!   teach the model most first (decision score nearest α, or highest patch entropy).
//! - [`store`] keeps a reviewer's labels: an append-only journal (JSON lines, synced per
//!   entry) is the truth, and the label files are rewritten from it after each entry
//!   (temporary file, then rename): `patch-labels.csv` (`image,row,col,label`, what
//!   `rgs eval patches` and `rgs-train --labels` read), `image-labels.csv` (`image,label`,
//!   `rgs eval decisions --log` and `rgs-train --image-labels`), `points.csv`
//!   (`Name,Row,Column,Label`, CoralNet-style, where the reviewer clicked) with its
//!   `labelset.csv`, and `verdicts.csv`.
//! - [`agree`] measures two reviewers against each other and each against the model
//!   (Cohen's kappa and the confusion matrix).
//! - [`server`] serves the review page, in the live console's style and with its Host
//!   allow-list.

pub mod agree;
pub mod labels;
pub mod order;
pub mod server;
pub mod store;
mod store_files;
pub mod survey;
mod time;

use std::path::PathBuf;

/// Review errors: each names the file (and the line, for a journal entry).
#[derive(Debug, thiserror::Error)]
pub enum ReviewError {
    /// A file could not be read or written.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The survey's decision log could not be read.
    #[error(transparent)]
    Log(#[from] rgs_log::LogError),
    /// The survey folder is not one.
    #[error("{}: {why}", path.display())]
    Survey {
        /// The folder or file.
        path: PathBuf,
        /// Why.
        why: String,
    },
    /// A complete journal line that is not a valid entry.
    #[error("{}:{line}: {why}", path.display())]
    Journal {
        /// The journal.
        path: PathBuf,
        /// Its line, from 1.
        line: usize,
        /// Why.
        why: String,
    },
    /// Another `rgs review` of the same reviewer holds the journal.
    #[error(
        "{}: another `rgs review` of this reviewer is running on it (one page per reviewer and survey)",
        path.display()
    )]
    Locked {
        /// The journal.
        path: PathBuf,
    },
    /// A label the page sent that does not fit the survey (seq, camera, cell or class).
    #[error("{0}")]
    Invalid(String),
    /// A CSV label file could not be written.
    #[error("{}: {source}", path.display())]
    Csv {
        /// The file.
        path: PathBuf,
        /// Why.
        #[source]
        source: csv::Error,
    },
    /// The server could not start.
    #[error("review page: cannot listen on {addr}: {source}")]
    Bind {
        /// The address.
        addr: std::net::SocketAddr,
        /// Why.
        #[source]
        source: std::io::Error,
    },
    /// The server's runtime or Host allow-list could not be set up.
    #[error("review page: {0}")]
    Server(String),
}

impl ReviewError {
    fn io(path: impl Into<PathBuf>) -> impl FnOnce(std::io::Error) -> ReviewError {
        let path = path.into();
        move |source| ReviewError::Io { path, source }
    }
}
