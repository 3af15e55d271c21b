//! Writing output files whole or not at all: a temporary file in the same folder, synced to
//! disk, then renamed over the target.

use crate::{Error, Result};
use std::io::Write as _;
use std::path::{Path, PathBuf};

/// The temporary name of `path` in its folder: hidden, unique to this process, with the real
/// extension last so that encoders that look at it (plotters' PNG writer) pick the right one.
pub fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let ext = path
        .extension()
        .map(|e| format!(".{}", e.to_string_lossy()))
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.{}.tmp{ext}", std::process::id()))
}

/// Writes `contents` to `path` atomically: to [`temp_path`], synced, then renamed.
pub fn write_atomic(path: &Path, contents: impl AsRef<[u8]>) -> Result<()> {
    if path.file_name().is_none() {
        return Err(Error::Input(format!("{}: not a file path", path.display())));
    }
    let tmp = temp_path(path);
    let written = std::fs::File::create(&tmp).and_then(|mut file| {
        file.write_all(contents.as_ref())?;
        file.sync_all()
    });
    if let Err(e) = written {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(&tmp, "cannot write", e));
    }
    persist(&tmp, path)
}

/// Moves a finished temporary file into place; removes it if that fails.
pub fn persist(tmp: &Path, path: &Path) -> Result<()> {
    std::fs::rename(tmp, path).map_err(|e| {
        let _ = std::fs::remove_file(tmp);
        Error::io(path, "cannot move the output into place", e)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn writes_whole_files_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("stance-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("a.json");
        write_atomic(&path, "first").unwrap();
        write_atomic(&path, "second").unwrap();
        assert_eq!(std::fs::read_to_string(&path).unwrap(), "second");
        let left: Vec<_> = std::fs::read_dir(&dir).unwrap().collect();
        assert_eq!(left.len(), 1, "{left:?}");
        assert!(temp_path(&path).to_string_lossy().ends_with(".tmp.json"));
        let missing = dir.join("no such folder").join("b.txt");
        let e = write_atomic(&missing, "x").unwrap_err();
        assert!(matches!(e, Error::Io { .. }), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
