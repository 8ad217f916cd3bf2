//! Output files written all-or-nothing: each file is staged under a temporary name in the target
//! directory and renamed into place only when every file of the run has been written, so a failed
//! run never leaves a half-written file and never replaces earlier output.
//!
//! The rooms: this file stages; `csv` writes `trajectory.csv` (its columns, the streamed writer
//! and the recorder thread); `float` holds the number formatter they use; `figure` draws the
//! paper's Figure 6.

mod csv;
mod figure;
mod float;

pub use csv::*;
pub use figure::{tracking_figure, tracking_figure_of};
pub use float::lower_exp;

use crate::io::plot::{self, Figure};
use std::fs;
use std::io;
use std::path::{Path, PathBuf};

/// Files staged for one run.
#[derive(Debug)]
pub struct Staged {
    dir: PathBuf,
    files: Vec<(PathBuf, PathBuf)>,
    family: Vec<String>,
}

/// Every staged temporary file not yet committed or dropped, process-wide, so that a signal
/// handler can remove them ([`remove_staged_files`]) before the process exits.
static LIVE: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

fn live() -> std::sync::MutexGuard<'static, Vec<PathBuf>> {
    LIVE.lock().unwrap_or_else(|e| e.into_inner())
}

/// Removes every staged file of the process that is neither committed nor dropped yet: for a
/// SIGINT or SIGTERM handler, which then exits without committing.
pub fn remove_staged_files() {
    for p in live().drain(..) {
        let _ = fs::remove_file(p);
    }
}

/// Checks that `dir` can hold a command's outputs before anything is computed, without creating
/// it: it is a writable directory, or the nearest existing ancestor is one (so that it can be
/// created). The error names `dir`.
pub fn check_dir(dir: &Path) -> Result<(), OutputError> {
    let not_dir = |p: &Path| OutputError::Io {
        path: dir.display().to_string(),
        cause: io::Error::new(
            io::ErrorKind::AlreadyExists,
            format!("{} is not a directory", p.display()),
        ),
    };
    let mut probe_dir = dir;
    while !probe_dir.exists() {
        match probe_dir.parent() {
            Some(p) if !p.as_os_str().is_empty() => probe_dir = p,
            _ => {
                probe_dir = Path::new(".");
                break;
            }
        }
    }
    if !probe_dir.is_dir() {
        return Err(not_dir(probe_dir));
    }
    let probe = probe_dir.join(format!(".madrc-tmp-{}-probe", std::process::id()));
    fs::write(&probe, b"").map_err(io_err(dir))?;
    let _ = fs::remove_file(&probe);
    Ok(())
}

/// Writing an output failed.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// File-system error.
    #[error("{path}: {cause}")]
    Io {
        /// File or directory.
        path: String,
        /// Cause (in the message, not chained again).
        cause: io::Error,
    },
    /// A plot could not be drawn.
    #[error(transparent)]
    Plot(#[from] plot::PlotError),
    /// A JSON document could not be formed.
    #[error("JSON: {0}")]
    Json(#[from] serde_json::Error),
}

pub(crate) fn io_err(path: &Path) -> impl FnOnce(io::Error) -> OutputError + '_ {
    move |cause| OutputError::Io {
        path: path.display().to_string(),
        cause,
    }
}

impl Staged {
    /// Stages into `dir`, creating it if needed.
    pub fn new(dir: &Path) -> Result<Self, OutputError> {
        fs::create_dir_all(dir).map_err(io_err(dir))?;
        Ok(Staged {
            dir: dir.to_path_buf(),
            files: Vec::new(),
            family: Vec::new(),
        })
    }

    /// Declares every file name the command can write (`family`): on commit, any of them left in
    /// the directory by an earlier run and not written by this one is removed, so that the
    /// directory always holds the files of one run.
    pub fn declare_family(&mut self, family: &[&str]) {
        self.family.extend(family.iter().map(|s| s.to_string()));
    }

    /// The temporary path under which `name` is staged; the caller writes it.
    pub fn path(&mut self, name: &str) -> PathBuf {
        let tmp = self
            .dir
            .join(format!(".madrc-tmp-{}-{name}", std::process::id()));
        live().push(tmp.clone());
        self.files.push((tmp.clone(), self.dir.join(name)));
        tmp
    }

    /// Stages a file with the given contents.
    pub fn write(&mut self, name: &str, contents: &[u8]) -> Result<(), OutputError> {
        let p = self.path(name);
        fs::write(&p, contents).map_err(io_err(&p))
    }

    /// Stages `stem.svg` and `stem.png` of a figure.
    pub fn figure(&mut self, stem: &str, fig: &Figure) -> Result<(), OutputError> {
        let svg = self.path(&format!("{stem}.svg"));
        let png = self.path(&format!("{stem}.png"));
        // Independent files: drawn side by side on the rayon pool.
        let (a, b) = rayon::join(|| plot::write_svg(fig, &svg), || plot::write_png(fig, &png));
        a?;
        b?;
        Ok(())
    }

    /// Renames every staged file into place; returns the final paths.
    pub fn commit(mut self) -> Result<Vec<PathBuf>, OutputError> {
        let files = std::mem::take(&mut self.files);
        let mut done = Vec::new();
        for (tmp, dst) in &files {
            fs::rename(tmp, dst).map_err(io_err(dst))?;
            live().retain(|p| p != tmp);
            done.push(dst.clone());
        }
        for name in &self.family {
            let p = self.dir.join(name);
            if !done.contains(&p) && p.is_file() {
                fs::remove_file(&p).map_err(io_err(&p))?;
            }
        }
        Ok(done)
    }
}

impl Drop for Staged {
    fn drop(&mut self) {
        // Not committed: remove whatever was staged.
        let mut l = live();
        for (tmp, _) in &self.files {
            let _ = fs::remove_file(tmp);
            l.retain(|p| p != tmp);
        }
    }
}
