//! A reviewer's labels, kept crash-safe. The journal (`journal.jsonl`, one JSON entry a
//! line, each written and `fdatasync`ed before the page is answered) is the truth; after each
//! entry the label files are written again from it, each to a temporary file that is synced
//! and renamed over the old one, so a reader (or a crash) only ever sees a whole file:
//!
//! - `patch-labels.csv`: `image,row,col,label`, every cell the reviewer set;
//! - `image-labels.csv`: `image,label`, one label a photo;
//! - `points.csv`: `Name,Row,Column,Label`, CoralNet-style: the pixel (row, column of the
//!   photo) where the reviewer clicked each cell they set, with its class (`labelset.csv`
//!   beside it names the classes for `rgs eval patches --points --labelset`);
//! - `verdicts.csv`: `seq,images,decision,score,verdict,reviewer,time`, the reviewer's word on
//!   each decision.
//!
//! A later entry for the same thing (a set's verdict, a photo's label, a cell) overrides an
//! earlier one; a label of `null` takes it back. Restarted, the store reads the journal back;
//! a torn last line (the process killed mid-write) is cut off and reported, a complete line
//! that is not an entry is an error naming the line.

pub use crate::labels::{CellLabel, CellState, Entry, JOURNAL_FORMAT, Label, Labels, Verdict};
use crate::survey::Survey;
use crate::{ReviewError, time};
use std::fs::{File, OpenOptions};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};

/// Checks an entry against the survey: its set, camera, cells and classes exist.
pub fn check(survey: &Survey, label: &Label) -> Result<(), ReviewError> {
    let bad = |m: String| Err(ReviewError::Invalid(m));
    let seq = label.seq();
    let Some(item) = survey.item(seq) else {
        return bad(format!("frame set {seq} is not in the survey"));
    };
    let class_ok = |l: &Option<String>| l.as_ref().is_none_or(|l| survey.classes.contains(l));
    let camera = |id: &str| {
        item.camera(id)
            .ok_or_else(|| ReviewError::Invalid(format!("frame set {seq} has no camera `{id}`")))
    };
    match label {
        Label::Verdict { .. } => Ok(()),
        Label::Image {
            camera: id, label, ..
        } => {
            camera(id)?;
            if !class_ok(label) {
                return bad(format!(
                    "label {label:?} is none of the classes {:?}",
                    survey.classes
                ));
            }
            Ok(())
        }
        Label::Cells {
            camera: id, cells, ..
        } => {
            let cam = camera(id)?;
            for c in cells {
                if c.row >= cam.rows || c.col >= cam.cols {
                    return bad(format!(
                        "cell ({}, {}) is outside the {} x {} grid",
                        c.row, c.col, cam.rows, cam.cols
                    ));
                }
                if !class_ok(&c.label) {
                    return bad(format!(
                        "label {:?} is none of the classes {:?}",
                        c.label, survey.classes
                    ));
                }
            }
            Ok(())
        }
    }
}

/// A reviewer's store: the journal (held exclusively while open), the labels in force, the
/// label files.
#[derive(Debug)]
pub struct Store {
    dir: PathBuf,
    journal_path: PathBuf,
    journal: File,
    reviewer: String,
    labels: Labels,
    entries: usize,
    torn_bytes: u64,
}

/// The journal's file name in a reviewer's folder.
pub const JOURNAL: &str = "journal.jsonl";

/// The file in a reviewer's folder that names its survey, reviewer, images folder, classes.
pub const META: &str = "review.json";

/// The survey folder a reviewer's folder is of (its `review.json`).
pub fn survey_of(dir: &Path) -> Result<PathBuf, ReviewError> {
    let path = dir.join(META);
    let text = std::fs::read_to_string(&path).map_err(ReviewError::io(&path))?;
    let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| ReviewError::Survey {
        path: path.clone(),
        why: e.to_string(),
    })?;
    v["survey"]
        .as_str()
        .map(PathBuf::from)
        .ok_or_else(|| ReviewError::Survey {
            path,
            why: "no `survey` (the survey folder)".into(),
        })
}

/// A reviewer name: 1 to 64 letters, digits, `.`, `_` or `-` (it names a folder).
pub fn valid_reviewer(name: &str) -> bool {
    (1..=64).contains(&name.len())
        && name != "."
        && name != ".."
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'.' | b'_' | b'-'))
}

/// Reads a journal: every complete entry, in order, and the bytes of a torn last line.
pub fn read_journal(path: &Path) -> Result<(Vec<Entry>, u64, u64), ReviewError> {
    let mut bytes = Vec::new();
    match File::open(path) {
        Ok(mut f) => {
            f.read_to_end(&mut bytes).map_err(ReviewError::io(path))?;
        }
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok((Vec::new(), 0, 0)),
        Err(e) => return Err(ReviewError::io(path)(e)),
    }
    let complete = bytes.iter().rposition(|b| *b == b'\n').map_or(0, |i| i + 1);
    let mut out = Vec::new();
    for (i, line) in bytes[..complete].split(|b| *b == b'\n').enumerate() {
        if line.is_empty() {
            continue;
        }
        let e: Entry = serde_json::from_slice(line).map_err(|e| ReviewError::Journal {
            path: path.to_path_buf(),
            line: i + 1,
            why: e.to_string(),
        })?;
        if e.format != JOURNAL_FORMAT {
            return Err(ReviewError::Journal {
                path: path.to_path_buf(),
                line: i + 1,
                why: format!(
                    "journal format {} (this build reads {JOURNAL_FORMAT})",
                    e.format
                ),
            });
        }
        out.push(e);
    }
    Ok((out, complete as u64, (bytes.len() - complete) as u64))
}

impl Store {
    /// Opens (or starts) the reviewer's store in `dir`: takes the journal's lock, reads it
    /// back (cutting off a torn last line), checks every entry against the survey (an entry
    /// that does not fit is an error naming its line) and writes the label files again.
    pub fn open(dir: &Path, reviewer: &str, survey: &Survey) -> Result<Store, ReviewError> {
        if !valid_reviewer(reviewer) {
            return Err(ReviewError::Invalid(format!(
                "reviewer `{}`: 1 to 64 letters, digits, `.`, `_` or `-`",
                reviewer.escape_debug()
            )));
        }
        std::fs::create_dir_all(dir).map_err(ReviewError::io(dir))?;
        let journal_path = dir.join(JOURNAL);
        let journal = OpenOptions::new()
            .read(true)
            .append(true)
            .create(true)
            .open(&journal_path)
            .map_err(ReviewError::io(&journal_path))?;
        match journal.try_lock() {
            Ok(()) => {}
            Err(std::fs::TryLockError::WouldBlock) => {
                return Err(ReviewError::Locked { path: journal_path });
            }
            Err(std::fs::TryLockError::Error(e)) => return Err(ReviewError::io(&journal_path)(e)),
        }
        let (entries, complete, torn_bytes) = read_journal(&journal_path)?;
        if torn_bytes > 0 {
            journal
                .set_len(complete)
                .and_then(|()| journal.sync_data())
                .map_err(ReviewError::io(&journal_path))?;
            tracing::warn!(
                journal = %journal_path.display(),
                bytes = torn_bytes,
                "the journal's last line was torn (the review was killed mid-write): cut off; every whole entry is kept"
            );
        }
        let mut labels = Labels::default();
        for (i, e) in entries.iter().enumerate() {
            check(survey, &e.label).map_err(|why| ReviewError::Journal {
                path: journal_path.clone(),
                line: i + 1,
                why: format!("{why} (is this the journal of another survey?)"),
            })?;
            labels.apply(e);
        }
        let store = Store {
            dir: dir.to_path_buf(),
            journal_path,
            journal,
            reviewer: reviewer.to_string(),
            labels,
            entries: entries.len(),
            torn_bytes,
        };
        store.write_files(survey)?;
        let meta = serde_json::json!({
            "format": JOURNAL_FORMAT,
            "reviewer": reviewer,
            "survey": std::fs::canonicalize(&survey.dir).unwrap_or_else(|_| survey.dir.clone()),
            "images": survey.images_root,
            "classes": survey.classes,
        });
        write_atomic(&dir.join(META), format!("{meta:#}\n").as_bytes())?;
        sync_dir(dir)?;
        Ok(store)
    }

    /// The labels in force.
    pub fn labels(&self) -> &Labels {
        &self.labels
    }

    /// Entries in the journal.
    pub fn entries(&self) -> usize {
        self.entries
    }

    /// Bytes of a torn last line cut off when it was opened.
    pub fn torn_bytes(&self) -> u64 {
        self.torn_bytes
    }

    /// The journal.
    pub fn journal_path(&self) -> &Path {
        &self.journal_path
    }

    /// The reviewer.
    pub fn reviewer(&self) -> &str {
        &self.reviewer
    }

    /// Checks, journals (synced) and applies a label, then writes the label files again.
    pub fn give(&mut self, survey: &Survey, label: Label) -> Result<(), ReviewError> {
        check(survey, &label)?;
        let e = Entry {
            format: JOURNAL_FORMAT,
            at_ms: time::now_ms(),
            reviewer: self.reviewer.clone(),
            label,
        };
        let mut line = serde_json::to_vec(&e).map_err(|e| ReviewError::Invalid(e.to_string()))?;
        line.push(b'\n');
        self.journal
            .write_all(&line)
            .and_then(|()| self.journal.sync_data())
            .map_err(ReviewError::io(&self.journal_path))?;
        self.entries += 1;
        self.labels.apply(&e);
        self.write_files(survey)
    }

    /// Writes every label file from the labels in force.
    fn write_files(&self, survey: &Survey) -> Result<(), ReviewError> {
        let files = crate::store_files::render(survey, &self.labels, &self.reviewer);
        for (name, rows) in files {
            write_csv_atomic(&self.dir.join(name), &rows)?;
        }
        sync_dir(&self.dir)
    }
}

/// Writes `rows` (the header first) as CSV, atomically ([`write_atomic`]).
fn write_csv_atomic(path: &Path, rows: &[Vec<String>]) -> Result<(), ReviewError> {
    let mut w = csv::WriterBuilder::new()
        .terminator(csv::Terminator::Any(b'\n'))
        .from_writer(Vec::new());
    for r in rows {
        w.write_record(r).map_err(|source| ReviewError::Csv {
            path: path.to_path_buf(),
            source,
        })?;
    }
    let bytes = w
        .into_inner()
        .map_err(|e| ReviewError::io(path)(e.into_error()))?;
    write_atomic(path, &bytes)
}

/// Writes `bytes` to a temporary file beside `path`, syncs it and renames it over `path`:
/// a reader, or a crash, sees the old file or the new one, whole.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), ReviewError> {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default();
    let tmp = path.with_file_name(format!(".{name}.tmp"));
    let mut file = File::create(&tmp).map_err(ReviewError::io(&tmp))?;
    file.write_all(bytes)
        .and_then(|()| file.sync_all())
        .map_err(ReviewError::io(&tmp))?;
    std::fs::rename(&tmp, path).map_err(ReviewError::io(path))
}

/// Syncs a folder (the renames in it).
fn sync_dir(dir: &Path) -> Result<(), ReviewError> {
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(ReviewError::io(dir))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::survey::{Item, ItemCamera, Survey};

    fn survey(dir: &Path) -> Survey {
        let cam = ItemCamera {
            id: "down".into(),
            image: "frame-0000.jpg".into(),
            frame: None,
            overlay: None,
            has_overlay: false,
            has_frame: false,
            rows: 2,
            cols: 2,
            model: vec![0, 1, 2, 1],
            size: Some((200, 100)),
            cells: Vec::new(),
            side_deploy: true,
        };
        Survey {
            dir: dir.to_path_buf(),
            log: dir.join("decisions.jsonl"),
            classes: vec!["no_deploy".into(), "coral".into(), "deploy".into()],
            images_root: None,
            items: vec![Item {
                seq: 4,
                timestamp_ms: None,
                deploy: true,
                score: 0.5,
                reason: String::new(),
                fail_safe: false,
                alpha: Some(0.3),
                entropy: None,
                cameras: vec![cam],
            }],
            torn_log_bytes: 0,
            missing_frames: 0,
        }
    }

    fn cell(row: u32, col: u32, label: Option<&str>, at: Option<(f64, f64)>) -> Label {
        Label::Cells {
            seq: 4,
            camera: "down".into(),
            cells: vec![CellLabel {
                row,
                col,
                label: label.map(str::to_string),
                x: at.map(|p| p.0),
                y: at.map(|p| p.1),
            }],
        }
    }

    #[test]
    fn a_later_entry_overrides_and_a_torn_line_is_cut_off_on_reopening() {
        let tmp = tempfile::tempdir().expect("tmp");
        let s = survey(tmp.path());
        let dir = tmp.path().join("review").join("ana");
        {
            let mut st = Store::open(&dir, "ana", &s).expect("open");
            st.give(&s, cell(0, 1, Some("deploy"), Some((120.4, 20.6))))
                .expect("give");
            st.give(&s, cell(0, 1, Some("no_deploy"), Some((130.0, 30.0))))
                .expect("give");
            st.give(&s, cell(1, 1, Some("coral"), None)).expect("give");
            st.give(&s, cell(1, 1, None, None)).expect("give");
            let img = Label::Image {
                seq: 4,
                camera: "down".into(),
                label: Some("coral".into()),
            };
            st.give(&s, img).expect("give");
            st.give(
                &s,
                Label::Verdict {
                    seq: 4,
                    verdict: Verdict::Disagree,
                },
            )
            .expect("give");
            let bad = st.give(&s, cell(2, 0, Some("coral"), None));
            assert!(matches!(bad, Err(ReviewError::Invalid(_))), "{bad:?}");
            let bad = st.give(&s, cell(0, 0, Some("sand"), None));
            assert!(matches!(bad, Err(ReviewError::Invalid(_))), "{bad:?}");
            assert_eq!(st.entries(), 6);
        }
        let journal = dir.join(JOURNAL);
        let mut f = OpenOptions::new().append(true).open(&journal).expect("j");
        f.write_all(b"{\"format\":1,\"at_ms\":17").expect("torn");
        drop(f);
        let st = Store::open(&dir, "ana", &s).expect("reopen");
        assert_eq!((st.entries(), st.torn_bytes()), (6, 22));
        let text = std::fs::read_to_string(&journal).expect("journal");
        assert!(text.ends_with('\n') && text.lines().count() == 6, "{text}");
        let read = |n: &str| std::fs::read_to_string(dir.join(n)).expect(n);
        assert_eq!(
            read("patch-labels.csv"),
            "image,row,col,label\nframe-0000.jpg,0,1,no_deploy\n"
        );
        assert_eq!(
            read("points.csv"),
            "Name,Row,Column,Label\nframe-0000.jpg,30,130,no_deploy\n"
        );
        assert_eq!(
            read("image-labels.csv"),
            "image,label\nframe-0000.jpg,coral\n"
        );
        let v = read("verdicts.csv");
        assert!(
            v.starts_with(
                "seq,images,decision,score,verdict,reviewer,time\n4,frame-0000.jpg,deploy,0.5,disagree,ana,"
            ),
            "{v}"
        );
        // One page per reviewer: a second store on the same journal is refused.
        let second = Store::open(&dir, "ana", &s);
        assert!(
            matches!(second, Err(ReviewError::Locked { .. })),
            "{second:?}"
        );
        drop(st);
        // A complete line that is no entry names the file and line.
        std::fs::write(
            &journal,
            format!(
                "{}not json\n",
                text.lines().next().expect("line").to_string() + "\n"
            ),
        )
        .expect("write");
        let e = Store::open(&dir, "ana", &s).expect_err("refused");
        assert!(e.to_string().contains("journal.jsonl:2: "), "{e}");
    }
}
