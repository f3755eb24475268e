//! Frame files on disk: a folder, a list file, and what a watched folder (`rgs-sources`) takes.
//!
//! What a file source accepts, the same for all three:
//!
//! - An entry whose name does not end in `.jpg`, `.jpeg`, `.png`, `.tif` or `.tiff` (any
//!   case) is skipped, and named once in a warning (folders and watched folders; a list
//!   names its frames explicitly, so its entries are taken whatever their extension).
//! - Every other entry is looked at with `lstat` before a byte of it is read. A symbolic
//!   link (unless [`Symlinks::WithinFolder`] and its target stays inside the folder), a
//!   directory, FIFO, socket or device, a file over [`FolderOptions::max_bytes`], an empty
//!   or unreadable file is *refused*: it becomes a frame with [`Payload::Refused`], which
//!   the run records as a fail-safe decision naming the file and why. Nothing stops the run.
//! - An accepted file is opened without following a symbolic link (`O_NOFOLLOW`, and
//!   `O_NONBLOCK` so that a FIFO swapped in cannot block), checked again on the opened file
//!   (`fstat`), and only its first [`rgs_exif::PREFIX_BYTES`] are read, for its EXIF time and
//!   position. When the frame is analysed, [`read_frame`] opens it the same way again, so a
//!   link or a bigger file swapped in after listing is refused too, and reads at most
//!   `max_bytes`.

use crate::{Frame, Payload, SourceError};
use std::fs::{File, Metadata};
use std::io::Read;
use std::path::{Path, PathBuf};

/// How the file sources ([`folder`], [`list`], `rgs-sources`' watched folder) treat what they find.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FolderOptions {
    /// Most bytes a frame file may have: the profile's `classifier.frame_limits.max_bytes`.
    /// A larger file is refused on its `lstat` size, before a byte of it is read.
    pub max_bytes: u64,
    /// What to do with symbolic links.
    pub symlinks: Symlinks,
}

impl FolderOptions {
    /// Files up to `max_bytes`, symbolic links refused.
    pub fn new(max_bytes: u64) -> FolderOptions {
        FolderOptions {
            max_bytes,
            symlinks: Symlinks::Refuse,
        }
    }
}

/// What a file source does with a symbolic link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Symlinks {
    /// Refuse every symbolic link (the default): frames are regular files.
    #[default]
    Refuse,
    /// Take a link whose target, fully resolved, is a regular file inside the folder (for
    /// a list file: inside the list's folder); refuse the others. The frame is then read
    /// from the resolved target.
    WithinFolder,
}

/// Why a file entry was refused. The text names no path: records and logs put the entry's
/// path before it.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// A symbolic link, and links are refused.
    #[error("refused: a symbolic link (not followed; frames must be regular files)")]
    Symlink,
    /// A symbolic link whose target lies outside the folder.
    #[error("refused: a symbolic link to {target}, outside the folder {folder}")]
    SymlinkOutside {
        /// The resolved target.
        target: PathBuf,
        /// The folder (resolved).
        folder: PathBuf,
    },
    /// A symbolic link whose target does not exist or cannot be resolved.
    #[error("refused: a symbolic link that cannot be resolved ({reason})")]
    BrokenSymlink {
        /// Why.
        reason: String,
    },
    /// A directory, FIFO, socket or device.
    #[error("refused: a {kind}, not a regular file")]
    NotRegular {
        /// `directory`, `FIFO`, `socket`, `block device`, `character device`.
        kind: &'static str,
    },
    /// Larger than `max_bytes`.
    #[error(
        "refused: {bytes} bytes, more than the limit of {max} bytes (classifier.frame_limits.max_bytes); not read"
    )]
    TooLarge {
        /// The file's size.
        bytes: u64,
        /// The limit.
        max: u64,
    },
    /// An empty file.
    #[error("refused: the file is empty (0 bytes)")]
    Empty,
    /// `lstat`, `open` or `read` failed.
    #[error("cannot be read: {reason}")]
    Unreadable {
        /// The OS error.
        reason: String,
    },
}

fn unreadable(e: std::io::Error) -> Refusal {
    Refusal::Unreadable {
        reason: e.to_string(),
    }
}

const IMAGE_EXTENSIONS: [&str; 5] = ["jpg", "jpeg", "png", "tif", "tiff"];

/// Whether `p` has a frame file's extension (jpg, jpeg, png, tif, tiff; any case).
pub fn is_image(p: &Path) -> bool {
    p.extension()
        .and_then(|e| e.to_str())
        .map(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
        .unwrap_or(false)
}

/// Logs that `p` was skipped for its extension.
pub fn warn_skipped(camera: &str, p: &Path) {
    tracing::warn!(
        camera,
        entry = %p.display(),
        "skipped: not a frame file (the extension is not jpg, jpeg, png, tif or tiff)"
    );
}

/// Refuses what is not a regular, non-empty file of at most `max_bytes` (from `lstat` or
/// `fstat` facts: nothing is read).
fn check_regular(md: &Metadata, max_bytes: u64) -> Result<(), Refusal> {
    let ft = md.file_type();
    if ft.is_symlink() {
        return Err(Refusal::Symlink);
    }
    if !ft.is_file() {
        use std::os::unix::fs::FileTypeExt;
        let kind = if ft.is_dir() {
            "directory"
        } else if ft.is_fifo() {
            "FIFO"
        } else if ft.is_socket() {
            "socket"
        } else if ft.is_block_device() {
            "block device"
        } else if ft.is_char_device() {
            "character device"
        } else {
            "special file"
        };
        return Err(Refusal::NotRegular { kind });
    }
    if md.len() > max_bytes {
        return Err(Refusal::TooLarge {
            bytes: md.len(),
            max: max_bytes,
        });
    }
    if md.len() == 0 {
        return Err(Refusal::Empty);
    }
    Ok(())
}

/// Opens a frame file without following a symbolic link and without blocking on a FIFO,
/// and checks the opened file (`fstat`): a regular file of at most `max_bytes`.
fn open_frame(path: &Path, max_bytes: u64) -> Result<File, Refusal> {
    use std::os::unix::fs::OpenOptionsExt;
    let f = std::fs::OpenOptions::new()
        .read(true)
        .custom_flags(libc::O_NOFOLLOW | libc::O_NONBLOCK | libc::O_NOCTTY)
        .open(path)
        .map_err(|e| {
            if e.raw_os_error() == Some(libc::ELOOP) {
                Refusal::Symlink
            } else {
                unreadable(e)
            }
        })?;
    check_regular(&f.metadata().map_err(unreadable)?, max_bytes)?;
    Ok(f)
}

/// Reads a listed frame file into `buf` for analysis: opened without following a symbolic
/// link (a link swapped in after listing is refused), checked on the opened file, and read
/// for at most `max_bytes` (a file that grew past it is refused).
pub fn read_frame(path: &Path, max_bytes: u64, buf: &mut Vec<u8>) -> Result<(), Refusal> {
    let f = open_frame(path, max_bytes)?;
    let len = f.metadata().map_err(unreadable)?.len();
    buf.clear();
    buf.reserve(usize::try_from(len).unwrap_or(0));
    f.take(max_bytes.saturating_add(1))
        .read_to_end(buf)
        .map_err(unreadable)?;
    if buf.len() as u64 > max_bytes {
        let bytes = buf.len() as u64;
        buf.clear();
        return Err(Refusal::TooLarge {
            bytes,
            max: max_bytes,
        });
    }
    if buf.is_empty() {
        return Err(Refusal::Empty);
    }
    Ok(())
}

/// The path to read an entry from: the entry itself when it is a regular file, the resolved
/// target of a link that [`Symlinks::WithinFolder`] lets through; checked with `lstat`.
fn resolve(path: &Path, folder: &Path, opts: &FolderOptions) -> Result<PathBuf, Refusal> {
    let md = std::fs::symlink_metadata(path).map_err(unreadable)?;
    if !md.file_type().is_symlink() {
        check_regular(&md, opts.max_bytes)?;
        return Ok(path.to_path_buf());
    }
    if opts.symlinks == Symlinks::Refuse {
        return Err(Refusal::Symlink);
    }
    let target = std::fs::canonicalize(path).map_err(|e| Refusal::BrokenSymlink {
        reason: e.to_string(),
    })?;
    let folder = std::fs::canonicalize(folder).map_err(unreadable)?;
    if !target.starts_with(&folder) {
        return Err(Refusal::SymlinkOutside { target, folder });
    }
    check_regular(
        &std::fs::symlink_metadata(&target).map_err(unreadable)?,
        opts.max_bytes,
    )?;
    Ok(target)
}

/// Reads the entry `path` of `folder` (a list's or a manifest's folder) into `buf`, by the
/// rules a file source applies to its entries (see the module docs): `lstat` first, a
/// symbolic link refused unless [`Symlinks::WithinFolder`] and its target stays inside
/// `folder`, a regular file of at most `max_bytes`, then [`read_frame`] (opened without
/// following a link, checked again on the opened file). Returns the path read.
pub fn read_entry(
    path: &Path,
    folder: &Path,
    opts: &FolderOptions,
    buf: &mut Vec<u8>,
) -> Result<PathBuf, Refusal> {
    let target = resolve(path, folder, opts)?;
    read_frame(&target, opts.max_bytes, buf)?;
    Ok(target)
}

/// The folder to list for the entry `path` of `root` (an archive of survey folders, or a
/// survey's camera sub-folder): a directory as it is; a symbolic link refused (without
/// following it) unless `symlinks` is [`Symlinks::WithinFolder`] and its target, fully
/// resolved, lies inside `root` (then the resolved target is listed). `None`: not a
/// directory (nor a link to one inside `root`), so not a folder of frames.
pub fn resolve_folder(
    path: &Path,
    root: &Path,
    symlinks: Symlinks,
) -> Result<Option<PathBuf>, Refusal> {
    let md = std::fs::symlink_metadata(path).map_err(unreadable)?;
    if !md.file_type().is_symlink() {
        return Ok(md.is_dir().then(|| path.to_path_buf()));
    }
    if symlinks == Symlinks::Refuse {
        return Err(Refusal::Symlink);
    }
    let target = std::fs::canonicalize(path).map_err(|e| Refusal::BrokenSymlink {
        reason: e.to_string(),
    })?;
    let folder = std::fs::canonicalize(root).map_err(unreadable)?;
    if !target.starts_with(&folder) {
        return Err(Refusal::SymlinkOutside { target, folder });
    }
    let md = std::fs::symlink_metadata(&target).map_err(unreadable)?;
    Ok(md.is_dir().then_some(target))
}

/// A frame for the entry `path` of `folder`: EXIF time and position from the first bytes
/// of an accepted file, or the refusal.
pub fn file_frame(camera: &str, path: PathBuf, folder: &Path, opts: &FolderOptions) -> Frame {
    let accepted = resolve(&path, folder, opts).and_then(|target| {
        let f = open_frame(&target, opts.max_bytes)?;
        let exif = rgs_exif::read(f).map_err(unreadable)?;
        Ok((target, exif))
    });
    match accepted {
        Ok((target, exif)) => Frame {
            camera: camera.to_string(),
            source: path.display().to_string(),
            timestamp_ms: exif.timestamp_ms,
            gps: exif.gps,
            capture_basis: None,
            payload: Payload::File(target),
        },
        Err(reason) => Frame::refused(camera, &path, reason),
    }
}

/// Every frame file in a folder (not recursive), sorted by EXIF time, then name; refused
/// entries (see the module docs) are frames too, without a time, so they come last.
pub fn folder(camera: &str, dir: &Path, opts: &FolderOptions) -> Result<Vec<Frame>, SourceError> {
    let io = |source| SourceError::Io {
        path: dir.to_path_buf(),
        source,
    };
    let mut paths = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        paths.push(entry.map_err(io)?.path());
    }
    paths.sort();
    let mut frames = Vec::new();
    for p in paths {
        if is_image(&p) {
            frames.push(file_frame(camera, p, dir, opts));
        } else {
            warn_skipped(camera, &p);
        }
    }
    crate::sort_frames(&mut frames);
    Ok(frames)
}

/// The frames listed in a text file, one path per line (relative to the list's folder;
/// blank lines and `#` comments ignored), in the order listed. Every listed path is a
/// frame, or a refused one (see the module docs); links may stay inside the list's folder.
pub fn list(camera: &str, file: &Path, opts: &FolderOptions) -> Result<Vec<Frame>, SourceError> {
    let text = std::fs::read_to_string(file).map_err(|source| SourceError::Io {
        path: file.to_path_buf(),
        source,
    })?;
    let base = file.parent().unwrap_or(Path::new("."));
    let base = if base.as_os_str().is_empty() {
        Path::new(".")
    } else {
        base
    };
    Ok(text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .map(|l| {
            let p = Path::new(l);
            let p = if p.is_absolute() {
                p.to_path_buf()
            } else {
                base.join(p)
            };
            file_frame(camera, p, base, opts)
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refusals_name_no_path_and_no_content() {
        let dir = tempfile::tempdir().expect("tempdir");
        let secret = dir.path().join("secret.txt");
        std::fs::write(&secret, "root:x:0:0\n").expect("write");
        let link = dir.path().join("x.jpg");
        std::os::unix::fs::symlink(&secret, &link).expect("symlink");
        let opts = FolderOptions::new(1 << 20);
        let mut buf = Vec::new();
        assert_eq!(read_frame(&link, 1 << 20, &mut buf), Err(Refusal::Symlink));
        assert!(buf.is_empty());
        let f = file_frame("down", link.clone(), dir.path(), &opts);
        assert_eq!(
            f.payload,
            Payload::Refused {
                reason: Refusal::Symlink
            }
        );
        // inside the folder, and allowed: read from the target
        let within = FolderOptions {
            symlinks: Symlinks::WithinFolder,
            ..opts
        };
        let f = file_frame("down", link.clone(), dir.path(), &within);
        let target = std::fs::canonicalize(&secret).expect("canonical");
        assert_eq!(f.payload, Payload::File(target));
        assert_eq!(f.source, link.display().to_string());
        // outside the folder: refused even when allowed
        let other = tempfile::tempdir().expect("tempdir");
        let f = file_frame("down", link, other.path(), &within);
        assert!(
            matches!(
                &f.payload,
                Payload::Refused {
                    reason: Refusal::SymlinkOutside { .. }
                }
            ),
            "{f:?}"
        );
    }

    #[test]
    fn entries_and_folders_by_the_same_rules() {
        let archive = tempfile::tempdir().expect("tempdir");
        let outside = tempfile::tempdir().expect("tempdir");
        let frame = outside.path().join("f.jpg");
        std::fs::write(&frame, [0xFF, 0xD8, 0xFF, 0xD9]).expect("write");
        let a = archive.path();
        std::os::unix::fs::symlink(&frame, a.join("out.jpg")).expect("symlink");
        std::os::unix::fs::symlink(outside.path(), a.join("survey")).expect("symlink");
        std::fs::create_dir(a.join("real")).expect("mkdir");
        std::fs::write(a.join("real").join("in.jpg"), [0xFF, 0xD8, 0xFF, 0xD9]).expect("write");
        std::os::unix::fs::symlink(a.join("real"), a.join("inside")).expect("symlink");
        let mut opts = FolderOptions::new(1 << 20);
        let mut buf = Vec::new();
        assert_eq!(
            read_entry(&a.join("out.jpg"), a, &opts, &mut buf),
            Err(Refusal::Symlink)
        );
        assert!(buf.is_empty());
        assert_eq!(
            resolve_folder(&a.join("survey"), a, opts.symlinks),
            Err(Refusal::Symlink)
        );
        assert_eq!(
            resolve_folder(&a.join("real"), a, opts.symlinks),
            Ok(Some(a.join("real")))
        );
        assert_eq!(
            resolve_folder(&a.join("real").join("in.jpg"), a, opts.symlinks),
            Ok(None)
        );
        opts.symlinks = Symlinks::WithinFolder;
        assert!(matches!(
            read_entry(&a.join("out.jpg"), a, &opts, &mut buf),
            Err(Refusal::SymlinkOutside { .. })
        ));
        assert!(matches!(
            resolve_folder(&a.join("survey"), a, opts.symlinks),
            Err(Refusal::SymlinkOutside { .. })
        ));
        let real = std::fs::canonicalize(a.join("real")).expect("canonical");
        assert_eq!(
            resolve_folder(&a.join("inside"), a, opts.symlinks),
            Ok(Some(real.clone()))
        );
        let read = read_entry(&a.join("inside").join("in.jpg"), a, &opts, &mut buf);
        assert_eq!(read, Ok(a.join("inside").join("in.jpg")));
        assert_eq!(buf, [0xFF, 0xD8, 0xFF, 0xD9]);
    }

    #[test]
    fn read_frame_bounds() {
        let dir = tempfile::tempdir().expect("tempdir");
        let p = dir.path().join("a.jpg");
        std::fs::write(&p, [0xFF, 0xD8, 0xFF, 0xD9]).expect("write");
        let mut buf = Vec::new();
        read_frame(&p, 4, &mut buf).expect("read");
        assert_eq!(buf, [0xFF, 0xD8, 0xFF, 0xD9]);
        assert_eq!(
            read_frame(&p, 3, &mut buf),
            Err(Refusal::TooLarge { bytes: 4, max: 3 })
        );
        std::fs::write(&p, []).expect("write");
        assert_eq!(read_frame(&p, 3, &mut buf), Err(Refusal::Empty));
        assert_eq!(
            read_frame(dir.path(), 3, &mut buf),
            Err(Refusal::NotRegular { kind: "directory" })
        );
        assert!(matches!(
            read_frame(&dir.path().join("none.jpg"), 3, &mut buf),
            Err(Refusal::Unreadable { .. })
        ));
    }
}
