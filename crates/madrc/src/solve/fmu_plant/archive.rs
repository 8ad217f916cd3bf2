//! A plant FMU's archive, unpacked safely: into a folder this process creates (a random name,
//! mode 0700, by the `tempfile` crate: never a path another user can prepare), only the entries
//! the run needs (the platform's binary and `resources/`), regular files only (a symbolic link
//! is refused), within [`ENTRY_LIMIT`] and [`TOTAL_LIMIT`] uncompressed bytes (counted as they
//! are written: an entry's declared size may lie).
//!
//! The folder holds a lock file, locked for the process's life. A process that ends without
//! removing its folder (killed, or ended by the FMU's own `abort`, fault or `exit`) leaves it
//! unlocked; the next madrc that unpacks an FMU removes such folders of the same user
//! ([`sweep`]).

use std::fs::File;
use std::io::{Read, Write};
use std::os::unix::fs::{MetadataExt, OpenOptionsExt};
use std::path::{Path, PathBuf};

/// Largest uncompressed entry unpacked [bytes].
pub const ENTRY_LIMIT: u64 = 512 << 20;
/// Largest sum of the uncompressed entries unpacked [bytes].
pub const TOTAL_LIMIT: u64 = 1 << 30;
/// Most entries an archive may list.
pub const ENTRIES_LIMIT: usize = 100_000;
/// The name of the folders, under the system's temporary folder.
const PREFIX: &str = "madrc-fmu-";
/// The lock file inside each.
const LOCK: &str = ".madrc-lock";

/// An unpacked FMU: its folder, and the lock that marks the folder as in use.
pub struct Unpacked {
    /// The folder (absolute).
    pub dir: PathBuf,
    /// Held until the process ends.
    pub lock: File,
}

fn mib(n: u64) -> String {
    format!("{} MiB", n >> 20)
}

/// Reads `modelDescription.xml` (at most [`super::description::DESCRIPTION_LIMIT`] bytes).
pub fn description<R: Read + std::io::Seek>(
    zip: &mut zip::ZipArchive<R>,
) -> Result<String, String> {
    let limit = super::description::DESCRIPTION_LIMIT;
    let f = zip
        .by_name("modelDescription.xml")
        .map_err(|_| "no modelDescription.xml at the archive's root: not an FMU".to_string())?;
    if f.size() > limit {
        return Err(format!(
            "modelDescription.xml is {} bytes uncompressed: allowed at most {} ({} bytes)",
            f.size(),
            mib(limit),
            limit
        ));
    }
    let mut s = String::new();
    f.take(limit + 1)
        .read_to_string(&mut s)
        .map_err(|e| format!("modelDescription.xml: {e}"))?;
    if s.len() as u64 > limit {
        return Err(format!(
            "modelDescription.xml is over {} uncompressed (its declared size was smaller): allowed at most {limit} bytes",
            mib(limit)
        ));
    }
    Ok(s)
}

/// Unpacks `binary` (a path inside the archive) and every entry under `resources/` into a new
/// folder; returns it, locked.
pub fn unpack<R: Read + std::io::Seek>(
    zip: &mut zip::ZipArchive<R>,
    binary: &str,
) -> Result<Unpacked, String> {
    if zip.len() > ENTRIES_LIMIT {
        return Err(format!(
            "the archive lists {} entries: allowed at most {ENTRIES_LIMIT}",
            zip.len()
        ));
    }
    use std::os::unix::fs::PermissionsExt;
    let tmp = tempfile::Builder::new()
        .prefix(PREFIX)
        .permissions(std::fs::Permissions::from_mode(0o700))
        .tempdir()
        .map_err(|e| {
            format!(
                "cannot create a folder to unpack into under {}: {e}",
                std::env::temp_dir().display()
            )
        })?;
    let lock = File::create(tmp.path().join(LOCK))
        .map_err(|e| format!("cannot create a lock file in {}: {e}", tmp.path().display()))?;
    lock.try_lock()
        .map_err(|e| format!("cannot lock {}: {e}", tmp.path().display()))?;
    sweep(tmp.path());
    let mut total = 0u64;
    let mut found = false;
    for i in 0..zip.len() {
        let mut f = zip
            .by_index(i)
            .map_err(|e| format!("archive entry {i}: {e}"))?;
        let raw = super::description::clip(f.name());
        let wanted = f.name() == binary || f.name().starts_with("resources/");
        if !wanted {
            continue;
        }
        let Some(rel) = f.enclosed_name() else {
            return Err(format!(
                "archive entry `{raw}`: a path that leaves the archive's folder"
            ));
        };
        if f.is_symlink() {
            return Err(format!(
                "archive entry `{raw}` is a symbolic link: refused (an FMU's binary and resources are regular files)"
            ));
        }
        let path = tmp.path().join(&rel);
        if f.is_dir() {
            std::fs::create_dir_all(&path)
                .map_err(|e| format!("cannot create {}: {e}", path.display()))?;
            continue;
        }
        if f.size() > ENTRY_LIMIT {
            return Err(format!(
                "archive entry `{raw}` is {} bytes uncompressed: allowed at most {} ({ENTRY_LIMIT} bytes) an entry",
                f.size(),
                mib(ENTRY_LIMIT)
            ));
        }
        if let Some(parent) = path.parent() {
            std::fs::create_dir_all(parent)
                .map_err(|e| format!("cannot create {}: {e}", parent.display()))?;
        }
        // create_new: an entry listed twice, or a path made by a link, is refused.
        let mut out = std::fs::OpenOptions::new()
            .write(true)
            .create_new(true)
            .mode(0o600)
            .custom_flags(0x20000) // O_NOFOLLOW
            .open(&path)
            .map_err(|e| {
                format!(
                    "archive entry `{raw}`: cannot create {}: {e}",
                    path.display()
                )
            })?;
        let mut buf = vec![0u8; 64 << 10];
        let mut n = 0u64;
        loop {
            let k = f
                .read(&mut buf)
                .map_err(|e| format!("archive entry `{raw}`: {e}"))?;
            if k == 0 {
                break;
            }
            n += k as u64;
            total += k as u64;
            if n > ENTRY_LIMIT {
                return Err(format!(
                    "archive entry `{raw}` is over {} uncompressed (its declared size was {} bytes): allowed at most {ENTRY_LIMIT} bytes an entry",
                    mib(ENTRY_LIMIT),
                    f.size()
                ));
            }
            if total > TOTAL_LIMIT {
                return Err(format!(
                    "the FMU's binary and resources are over {} uncompressed: allowed at most {TOTAL_LIMIT} bytes in all",
                    mib(TOTAL_LIMIT)
                ));
            }
            out.write_all(&buf[..k])
                .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        }
        found |= f.name() == binary;
    }
    if !found {
        return Err(format!("{binary} is not a regular file in the archive"));
    }
    Ok(Unpacked {
        dir: tmp.keep(),
        lock,
    })
}

/// Removes the folders that madrc processes of this user left unlocked under the folder that
/// holds `mine` (processes that ended without removing them). A folder of another user, a link,
/// a folder without a lock file younger than an hour (being created) and a locked one (in use)
/// are left alone.
pub fn sweep(mine: &Path) {
    let (Some(parent), Ok(me)) = (mine.parent(), std::fs::symlink_metadata(mine)) else {
        return;
    };
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    for e in entries.flatten() {
        let path = e.path();
        let named = e
            .file_name()
            .to_str()
            .is_some_and(|n| n.starts_with(PREFIX));
        if !named || path == mine {
            continue;
        }
        let Ok(m) = std::fs::symlink_metadata(&path) else {
            continue;
        };
        if !m.is_dir() || m.uid() != me.uid() {
            continue;
        }
        let lock = match std::fs::OpenOptions::new()
            .read(true)
            .custom_flags(0x20000) // O_NOFOLLOW
            .open(path.join(LOCK))
        {
            Ok(f) => f,
            Err(_) => {
                let old = m
                    .modified()
                    .ok()
                    .and_then(|t| t.elapsed().ok())
                    .is_some_and(|age| age.as_secs() > 3600);
                if old {
                    let _ = std::fs::remove_dir_all(&path);
                }
                continue;
            }
        };
        if lock.try_lock().is_ok() {
            let _ = std::fs::remove_dir_all(&path);
        }
    }
}
