//! File helpers: read with messages naming the file, write atomically (temp file + rename) so
//! that no half-written output is ever left behind.

use super::Failure;
use std::fs::File;
use std::io::{BufWriter, Seek, SeekFrom, Write};
use std::path::Path;

/// Reads a text file; a missing or unreadable file is invalid input (exit 2).
pub fn read_text(path: &Path) -> Result<String, Failure> {
    std::fs::read_to_string(path)
        .map_err(|e| Failure::input(format!("{}: cannot read: {e}", path.display())))
}

/// Reads and validates a problem file (bytes, so that a non-UTF-8 file gets a message with
/// the line and column of the first bad byte); every failure is invalid input (exit 2).
pub fn read_problem(path: &Path) -> Result<flipsnap::Problem, Failure> {
    let bytes = std::fs::read(path)
        .map_err(|e| Failure::input(format!("{}: cannot read: {e}", path.display())))?;
    Ok(flipsnap::files::parse_problem_bytes(
        &bytes,
        &path.display().to_string(),
    )?)
}

/// Writes `contents` to `path` atomically.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), Failure> {
    write_atomic_streamed(path, |open| {
        let mut w = open()?;
        w.write_all(contents)?;
        w.flush()
    })
}

/// Writes `path` atomically from a streaming writer: `write` gets a function that opens the
/// temporary file afresh (truncated, buffered) each time it is called.
pub fn write_atomic_streamed(
    path: &Path,
    write: impl FnOnce(&mut dyn FnMut() -> std::io::Result<BufWriter<File>>) -> std::io::Result<()>,
) -> Result<(), Failure> {
    // A device or pipe (`-o /dev/null`, `/dev/stdout`) is written in place: renaming a
    // temporary file onto it would replace the device with a regular file.
    if std::fs::metadata(path).is_ok_and(|m| !m.is_file() && !m.is_dir()) {
        let file = std::fs::OpenOptions::new().write(true).open(path);
        return file
            .and_then(|file| {
                let mut once = Some(file);
                write(&mut || {
                    let f = once.take().ok_or_else(|| {
                        std::io::Error::other("a device cannot be rewritten from the start")
                    })?;
                    Ok(BufWriter::new(f))
                })
            })
            .map_err(|e| Failure::input(format!("{}: cannot write: {e}", path.display())));
    }
    let dir = path
        .parent()
        .filter(|p| !p.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_else(|| "out".into());
    let tmp = dir.join(format!(".{name}.tmp{}", std::process::id()));
    let written = File::create(&tmp).and_then(|file| {
        let mut open = || {
            let mut f = file.try_clone()?;
            f.set_len(0)?;
            f.seek(SeekFrom::Start(0))?;
            Ok(BufWriter::new(f))
        };
        write(&mut open)
    });
    written
        .and_then(|_| std::fs::rename(&tmp, path))
        .map_err(|e| {
            let _ = std::fs::remove_file(&tmp);
            Failure::input(format!("{}: cannot write: {e}", path.display()))
        })
}
