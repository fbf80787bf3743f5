//! Writing files without losing data. Every file the library and the CLI write (checkpoints,
//! g2o, graph files, trajectories, covariances, statistics, plots) goes through
//! [`write_atomically`]: the bytes go to a temporary file in the target's directory, are flushed to
//! disk, and the temporary file is renamed over the target, so a crash leaves the old file or the
//! new one, never a mix. A symbolic link is written through (its target is replaced, the link
//! stays), and a path that exists but is not a regular file (a directory, a device such as
//! `/dev/null`, a FIFO) is refused rather than replaced. [`check_writable`] checks an output
//! before any work, and [`same_file`] tells whether two paths name the same file (so that an
//! output never overwrites an input).

use crate::error::{Error, Result};
use std::io::Write;
use std::path::{Path, PathBuf};

fn io_error(path: &Path) -> impl Fn(std::io::Error) -> Error + '_ {
    move |source| Error::Io { path: path.to_path_buf(), source }
}

/// The file a write to `path` replaces: `path` itself, or the target of a symbolic link (followed
/// through chains; a dangling link's target is created).
pub fn write_target(path: &Path) -> Result<PathBuf> {
    let mut target = path.to_path_buf();
    for _ in 0..40 {
        match std::fs::symlink_metadata(&target) {
            Ok(m) if m.file_type().is_symlink() => {
                let link = std::fs::read_link(&target).map_err(io_error(&target))?;
                target = match target.parent() {
                    Some(dir) if link.is_relative() => dir.join(link),
                    _ => link,
                };
            }
            _ => return Ok(target),
        }
    }
    Err(Error::InvalidInput(format!("{}: too many levels of symbolic links", path.display())))
}

/// Whether an output may be written at `path`: its (link-resolved) target is absent or a regular
/// file, and its directory exists and accepts a new file. Checked before a run, so that a bad
/// output path fails before any work and leaves nothing behind.
pub fn check_writable(path: &Path) -> Result<()> {
    let target = write_target(path)?;
    refuse_non_regular(path, &target)?;
    let dir = directory_of(&target);
    match std::fs::metadata(&dir) {
        Ok(m) if m.is_dir() => {}
        Ok(_) => return Err(Error::InvalidInput(format!("{}: {} is not a directory", path.display(), dir.display()))),
        Err(_) => return Err(Error::InvalidInput(format!("{}: the directory {} does not exist", path.display(), dir.display()))),
    }
    // writable: create (and remove) a probe file beside the target
    let probe = temporary_path(&target, ".probe");
    std::fs::File::create(&probe).map_err(|source| Error::Io { path: dir.clone(), source })?;
    let _ = std::fs::remove_file(&probe);
    Ok(())
}

/// Write `bytes` to `path` atomically (see the module docs).
pub fn write_atomically(path: &Path, bytes: &[u8]) -> Result<()> {
    let target = write_target(path)?;
    refuse_non_regular(path, &target)?;
    let tmp = temporary_path(&target, ".tmp");
    let written = (|| {
        let mut file = std::fs::File::create(&tmp).map_err(io_error(&tmp))?;
        file.write_all(bytes).map_err(io_error(&tmp))?;
        file.sync_all().map_err(io_error(&tmp))?;
        std::fs::rename(&tmp, &target).map_err(io_error(&target))
    })();
    if written.is_err() {
        let _ = std::fs::remove_file(&tmp);
        return written;
    }
    // Make the rename durable. Opening a directory for fsync is not possible on every platform.
    if let Ok(d) = std::fs::File::open(directory_of(&target)) {
        let _ = d.sync_all();
    }
    Ok(())
}

/// Whether `a` and `b` name the same file: the same device and inode when both exist (links and
/// different spellings included), else the same link-resolved absolute path.
pub fn same_file(a: &Path, b: &Path) -> bool {
    if let (Ok(ma), Ok(mb)) = (std::fs::metadata(a), std::fs::metadata(b)) {
        #[cfg(unix)]
        {
            use std::os::unix::fs::MetadataExt;
            return ma.dev() == mb.dev() && ma.ino() == mb.ino();
        }
        #[cfg(not(unix))]
        {
            let _ = (ma, mb);
        }
    }
    let absolute = |p: &Path| -> Option<PathBuf> {
        let t = write_target(p).ok()?;
        let dir = std::fs::canonicalize(directory_of(&t)).ok()?;
        Some(dir.join(t.file_name()?))
    };
    match (absolute(a), absolute(b)) {
        (Some(x), Some(y)) => x == y,
        _ => false,
    }
}

/// An error if `target` (what a write to `path` replaces) exists and is not a regular file.
fn refuse_non_regular(path: &Path, target: &Path) -> Result<()> {
    match std::fs::metadata(target) {
        Ok(m) if !m.is_file() => Err(Error::InvalidInput(format!(
            "{}: exists and is not a regular file (a directory, a device or a FIFO): refusing to replace it",
            path.display()
        ))),
        _ => Ok(()),
    }
}

fn directory_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

/// `DIR/.NAME.SUFFIX.PID` beside `path` (hidden, unique to this process).
fn temporary_path(path: &Path, suffix: &str) -> PathBuf {
    let mut name = std::ffi::OsString::from(".");
    name.push(path.file_name().unwrap_or_default());
    name.push(format!("{suffix}.{}", std::process::id()));
    path.with_file_name(name)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("isam-files-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn writes_replace_atomically_and_follow_symlinks() {
        let d = dir("atomic");
        let target = d.join("t.txt");
        write_atomically(&target, b"one").unwrap();
        write_atomically(&target, b"two").unwrap();
        assert_eq!(std::fs::read(&target).unwrap(), b"two");
        #[cfg(unix)]
        {
            let link = d.join("link.txt");
            std::os::unix::fs::symlink("t.txt", &link).unwrap();
            write_atomically(&link, b"three").unwrap();
            assert!(std::fs::symlink_metadata(&link).unwrap().file_type().is_symlink(), "the link stays a link");
            assert_eq!(std::fs::read(&target).unwrap(), b"three");
            assert!(same_file(&link, &target));
        }
        // no temporary file is left behind
        let names: Vec<_> = std::fs::read_dir(&d).unwrap().map(|e| e.unwrap().file_name()).collect();
        assert!(names.iter().all(|n| !n.to_string_lossy().contains(".tmp")), "{names:?}");
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn non_regular_files_and_missing_directories_are_refused() {
        let d = dir("refuse");
        let e = write_atomically(&d, b"x").unwrap_err();
        assert!(e.to_string().contains("not a regular file"), "{e}");
        assert!(check_writable(&d).is_err());
        #[cfg(unix)]
        {
            let e = check_writable(Path::new("/dev/null")).unwrap_err();
            assert!(e.to_string().contains("not a regular file"), "{e}");
        }
        let e = check_writable(&d.join("missing").join("o.g2o")).unwrap_err();
        assert!(e.to_string().contains("does not exist"), "{e}");
        check_writable(&d.join("new.g2o")).unwrap();
        assert!(!d.join("new.g2o").exists());
        assert!(same_file(&d.join("a"), &d.join(".").join("a")));
        assert!(!same_file(&d.join("a"), &d.join("b")));
        std::fs::remove_dir_all(&d).unwrap();
    }
}
