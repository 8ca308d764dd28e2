//! File input and output.
//!
//! * Output is atomic: every result file is written to a temporary file `.NAME.PID.tmp` beside
//!   its target and renamed into place, so an interrupted run never leaves a half-written file.
//!   The temporary file is removed when writing fails; one left by a killed process is swept
//!   by the next run in that directory ([`sweep_temp_files`]).
//! * An output path that exists and is not a regular file (a directory, FIFO, device node or
//!   symlink) is refused: renaming over it would replace it.
//! * Input files are read whole, after checking their size against a limit named in the error;
//!   a UTF-8 byte-order mark is dropped. Read faults on user input are input errors (exit 2),
//!   naming the file.

use crate::error::{Error, Result};
use std::io::Write;
use std::path::Path;

/// Largest input file read (map, task suite, policy, raw results): 256 MiB.
pub const MAX_INPUT_BYTES: u64 = 256 << 20;

/// Reads a user-supplied file, refusing one larger than `max_bytes` before reading it.
pub fn read_input(path: &Path, max_bytes: u64) -> Result<Vec<u8>> {
    let meta =
        std::fs::metadata(path).map_err(|e| Error::Input(format!("{}: {e}", path.display())))?;
    if meta.is_dir() {
        return Err(Error::Input(format!(
            "{}: is a directory, expected a file",
            path.display()
        )));
    }
    if meta.len() > max_bytes {
        return Err(Error::Input(format!(
            "{}: {} bytes, larger than the limit of {max_bytes} bytes",
            path.display(),
            meta.len()
        )));
    }
    let mut bytes =
        std::fs::read(path).map_err(|e| Error::Input(format!("{}: {e}", path.display())))?;
    if bytes.len() as u64 > max_bytes {
        return Err(Error::Input(format!(
            "{}: larger than the limit of {max_bytes} bytes",
            path.display()
        )));
    }
    if bytes.starts_with(b"\xEF\xBB\xBF") {
        bytes.drain(..3);
    }
    Ok(bytes)
}

/// Reads a user-supplied text file (UTF-8, BOM dropped) under [`MAX_INPUT_BYTES`].
pub fn read_text(path: &Path) -> Result<String> {
    let bytes = read_input(path, MAX_INPUT_BYTES)?;
    String::from_utf8(bytes).map_err(|e| {
        Error::Input(format!(
            "{}: not UTF-8 text (invalid byte at offset {})",
            path.display(),
            e.utf8_error().valid_up_to()
        ))
    })
}

/// Ok when `path` does not exist or is a regular file (one that an atomic write may replace).
pub fn check_output(path: &Path) -> Result<()> {
    match std::fs::symlink_metadata(path) {
        Err(_) => Ok(()),
        Ok(meta) if meta.file_type().is_file() => Ok(()),
        Ok(meta) => {
            let what = if meta.is_dir() {
                "a directory"
            } else if meta.file_type().is_symlink() {
                "a symbolic link"
            } else {
                "a special file (FIFO, socket or device)"
            };
            Err(Error::Input(format!(
                "{}: exists and is {what}, not a regular file; refusing to replace it (choose another --out)",
                path.display()
            )))
        }
    }
}

/// Ok when `dir` does not exist or is a directory.
pub fn check_output_dir(dir: &Path) -> Result<()> {
    match std::fs::metadata(dir) {
        Ok(meta) if !meta.is_dir() => Err(Error::Input(format!(
            "{}: exists and is not a directory (choose another --out)",
            dir.display()
        ))),
        _ => Ok(()),
    }
}

fn temp_path(path: &Path, file_name: &std::ffi::OsStr) -> std::path::PathBuf {
    path.with_file_name(format!(
        ".{}.{}.tmp",
        file_name.to_string_lossy(),
        std::process::id()
    ))
}

/// Writes `bytes` to `path` atomically (temp file in the same directory, fsync, rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    check_output(path)?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    }
    let file_name = path
        .file_name()
        .ok_or_else(|| Error::Input(format!("{}: not a file path", path.display())))?;
    let tmp = temp_path(path, file_name);
    let result = (|| -> std::io::Result<()> {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(Error::io(path, e));
    }
    Ok(())
}

/// The process id in a temp-file name `.NAME.PID.tmp`, if it is one.
fn temp_owner(file_name: &str) -> Option<u32> {
    let rest = file_name.strip_prefix('.')?.strip_suffix(".tmp")?;
    let (_, pid) = rest.rsplit_once('.')?;
    pid.parse().ok()
}

/// Removes the temp files in `dir` (not recursive) left by processes that no longer run.
/// Returns how many were removed. Where process liveness cannot be checked (no `/proc`),
/// nothing is removed: a concurrent run's temp file must survive.
pub fn sweep_temp_files(dir: &Path) -> usize {
    let proc_dir = Path::new("/proc");
    if !proc_dir.join("self").exists() {
        return 0;
    }
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for entry in entries.flatten() {
        let name = entry.file_name().to_string_lossy().to_string();
        let Some(pid) = temp_owner(&name) else {
            continue;
        };
        let alive = pid == std::process::id() || proc_dir.join(pid.to_string()).exists();
        let regular = entry.file_type().is_ok_and(|t| t.is_file());
        if !alive && regular && std::fs::remove_file(entry.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// A csv error as "line L, field F: what".
pub fn csv_error(e: &csv::Error) -> String {
    let line = e.position().map(|p| p.line());
    match (e.kind(), line) {
        (csv::ErrorKind::Deserialize { err, .. }, Some(line)) => match err.field() {
            Some(f) => format!("line {line}, field {}: {}", f + 1, err.kind()),
            None => format!("line {line}: {}", err.kind()),
        },
        (_, Some(line)) => format!("line {line}: {e}"),
        (_, None) => e.to_string(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inputs_above_the_size_limit_are_refused_with_the_limit() {
        let path = std::env::temp_dir().join(format!("urlab-io-{}.txt", std::process::id()));
        std::fs::write(&path, "\u{feff}abcdef").unwrap();
        let e = read_input(&path, 4).unwrap_err().to_string();
        assert!(
            e.contains("limit of 4 bytes") && e.contains("urlab-io-"),
            "{e}"
        );
        assert_eq!(read_text(&path).unwrap(), "abcdef", "the BOM is dropped");
        let _ = std::fs::remove_file(&path);
    }

    #[test]
    fn temp_names_are_recognised() {
        assert_eq!(temp_owner(".table3.csv.123.tmp"), Some(123));
        assert_eq!(temp_owner(".x.tmp"), None);
        assert_eq!(temp_owner("table3.csv"), None);
    }
}
