//! File input and output.
//!
//! * Output is atomic: every result file is written to a temporary file `.NAME.PID.tmp` beside
//!   its target and renamed into place, so an interrupted run never leaves a half-written file.
//!   The temporary file is removed when writing fails; one left by a killed process is swept
//!   by the next run in that directory ([`sweep_temp_files`]) and by the next write of the same
//!   target.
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

/// Reads a user-supplied file, refusing one larger than `max_bytes` before reading it (a
/// regular file) or after reading `max_bytes + 1` bytes of it (a pipe or device).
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
    // Special files and pipes report no size: read at most one byte past the limit.
    let mut bytes = Vec::new();
    std::fs::File::open(path)
        .and_then(|f| {
            use std::io::Read;
            f.take(max_bytes.saturating_add(1)).read_to_end(&mut bytes)
        })
        .map_err(|e| Error::Input(format!("{}: {e}", path.display())))?;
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

/// An exclusive lock on an output directory: the file `DIR/.lock` holding the owner's process
/// id, created with `create_new` (atomic), removed when the lock is dropped. A lock whose
/// process no longer runs (a killed run) is taken over; one held by a running process is an
/// error naming the directory and the process, so two runs into one directory never
/// overwrite each other's results.
pub struct DirLock {
    path: std::path::PathBuf,
}

impl DirLock {
    pub fn acquire(dir: &Path) -> Result<DirLock> {
        check_output_dir(dir)?;
        std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        let path = dir.join(".lock");
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    f.write_all(format!("{}\n", std::process::id()).as_bytes())
                        .map_err(|e| Error::io(&path, e))?;
                    return Ok(DirLock { path });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let owner = std::fs::read_to_string(&path)
                        .ok()
                        .and_then(|t| t.trim().parse::<u32>().ok());
                    let alive = match owner {
                        Some(pid) => {
                            pid == std::process::id()
                                || !Path::new("/proc/self").exists()
                                || Path::new("/proc").join(pid.to_string()).exists()
                        }
                        // Being written this instant, or not a lock of ours: leave it.
                        None => true,
                    };
                    if alive {
                        return Err(Error::Input(format!(
                            "{}: another urlab run{} is writing this directory ({} exists); \
                             wait for it to finish or choose another --out",
                            dir.display(),
                            owner.map(|p| format!(" (process {p})")).unwrap_or_default(),
                            path.display()
                        )));
                    }
                    let _ = std::fs::remove_file(&path);
                }
                Err(e) => return Err(Error::io(&path, e)),
            }
        }
        Err(Error::Input(format!(
            "{}: could not take the lock (another run took it first)",
            path.display()
        )))
    }
}

impl Drop for DirLock {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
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
    // Temp files of this target left by a killed process go with this write.
    let dir = path
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    sweep_temps(dir, Some(&file_name.to_string_lossy()));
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
    sweep_temps(dir, None)
}

/// [`sweep_temp_files`] for the temp files of one target name only.
fn sweep_temps(dir: &Path, target: Option<&str>) -> usize {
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
        if let Some(t) = target
            && !name.starts_with(&format!(".{t}."))
        {
            continue;
        }
        let alive = pid == std::process::id() || proc_dir.join(pid.to_string()).exists();
        let regular = entry.file_type().is_ok_and(|t| t.is_file());
        if !alive && regular && std::fs::remove_file(entry.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// Builds a CSV file in memory and writes it atomically: the one CSV writer of urlab.
///
/// Fields are quoted only where CSV needs it (a comma, a quote or a line break), lines end in
/// `\n`, and every record must have as many fields as the first. Rows come either as text
/// fields ([`CsvWriter::record`]; numbers formatted by the caller, `{}` for the shortest
/// round-tripping decimal) or as serde structs ([`CsvWriter::serialize`]; the header is the
/// field names, written before the first row, and floats are formatted by the `csv` crate).
pub struct CsvWriter {
    inner: csv::Writer<Vec<u8>>,
}

impl Default for CsvWriter {
    fn default() -> Self {
        Self::new()
    }
}

fn csv_failed(e: impl std::fmt::Display) -> Error {
    Error::Failed(format!("csv: {e}"))
}

impl CsvWriter {
    pub fn new() -> Self {
        CsvWriter {
            inner: csv::WriterBuilder::new()
                .terminator(csv::Terminator::Any(b'\n'))
                .from_writer(Vec::new()),
        }
    }

    /// Appends one record of text fields.
    pub fn record<I, T>(&mut self, fields: I) -> Result<()>
    where
        I: IntoIterator<Item = T>,
        T: AsRef<[u8]>,
    {
        self.inner.write_record(fields).map_err(csv_failed)
    }

    /// Appends one serde row (the header first, from the field names, before the first row).
    pub fn serialize<T: serde::Serialize>(&mut self, row: &T) -> Result<()> {
        self.inner.serialize(row).map_err(csv_failed)
    }

    /// The CSV bytes written so far.
    pub fn into_bytes(self) -> Result<Vec<u8>> {
        self.inner.into_inner().map_err(csv_failed)
    }

    /// Writes the CSV to `path` atomically ([`write_atomic`]).
    pub fn write_to(self, path: &Path) -> Result<()> {
        write_atomic(path, &self.into_bytes()?)
    }
}

/// The CSV bytes of serde rows, header first (an empty slice gives an empty file).
pub fn csv_bytes<T: serde::Serialize>(rows: &[T]) -> Result<Vec<u8>> {
    let mut w = CsvWriter::new();
    for r in rows {
        w.serialize(r)?;
    }
    w.into_bytes()
}

/// Writes serde rows as CSV to `path` atomically.
pub fn write_csv<T: serde::Serialize>(path: &Path, rows: &[T]) -> Result<()> {
    write_atomic(path, &csv_bytes(rows)?)
}

/// One record read by [`CsvReader::rows`]: its fields, trimmed, and the line it starts on.
pub struct CsvRow {
    pub line: u64,
    pub record: csv::StringRecord,
}

impl CsvRow {
    pub fn fields(&self) -> Vec<&str> {
        self.record.iter().collect()
    }
    pub fn len(&self) -> usize {
        self.record.len()
    }
    pub fn is_empty(&self) -> bool {
        self.record.is_empty()
    }
}

/// The one CSV reader of urlab. `origin` (a file name) starts every error, followed by the
/// line and, where known, the field: `ORIGIN, line L, field F: what`.
///
/// A UTF-8 byte-order mark is dropped; quoted fields (with `""` escapes and line breaks) are
/// read as CSV defines them.
pub struct CsvReader<'a> {
    origin: &'a str,
    comment: Option<u8>,
}

impl<'a> CsvReader<'a> {
    pub fn new(origin: &'a str) -> Self {
        CsvReader {
            origin,
            comment: None,
        }
    }

    /// Lines whose first field starts with `c` are comments ([`CsvReader::rows`] skips them).
    pub fn comment(mut self, c: u8) -> Self {
        self.comment = Some(c);
        self
    }

    /// The origin, for the caller's own errors.
    pub fn origin(&self) -> &'a str {
        self.origin
    }

    /// An input error at `line` (and `field`, 1-based, when given) of this reader's origin.
    pub fn error(&self, line: u64, field: Option<usize>, what: impl std::fmt::Display) -> Error {
        match field {
            Some(f) => Error::Input(format!("{}, line {line}, field {f}: {what}", self.origin)),
            None => Error::Input(format!("{}, line {line}: {what}", self.origin)),
        }
    }

    fn wrap(&self, e: &csv::Error, bytes: &[u8]) -> Error {
        let line = e.position().map(|p| {
            let start = usize::try_from(p.byte()).unwrap_or(usize::MAX);
            LineCounter::default().line_of(bytes, start, self.comment)
        });
        Error::Input(format!("{}: {}", self.origin, describe_csv_error(e, line)))
    }

    /// Headerless records, any number of fields each, fields trimmed; blank lines (every
    /// field empty) and comments are skipped. The caller interprets the fields (a header
    /// included).
    pub fn rows<'b>(&'b self, bytes: &'b [u8]) -> impl Iterator<Item = Result<CsvRow>> + 'b {
        let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
        let reader = csv::ReaderBuilder::new()
            .has_headers(false)
            .flexible(true)
            .trim(csv::Trim::All)
            .comment(self.comment)
            .from_reader(bytes);
        let mut lines = LineCounter::default();
        reader.into_records().filter_map(move |rec| {
            let record = match rec {
                Ok(r) => r,
                Err(e) => return Some(Err(self.wrap(&e, bytes))),
            };
            if record.iter().all(str::is_empty) {
                return None;
            }
            if let (Some(c), Some(first)) = (self.comment, record.get(0))
                && first.as_bytes().first() == Some(&c)
            {
                return None;
            }
            let start = record.position().map_or(0, |p| p.byte() as usize);
            let line = lines.line_of(bytes, start, self.comment);
            Some(Ok(CsvRow { line, record }))
        })
    }

    /// Serde rows under a header line naming the fields (as [`CsvWriter::serialize`] writes
    /// them). Errors name the line and the field.
    pub fn deserialize<T: serde::de::DeserializeOwned>(&self, bytes: &[u8]) -> Result<Vec<T>> {
        let bytes = bytes.strip_prefix(b"\xEF\xBB\xBF").unwrap_or(bytes);
        let mut reader = csv::Reader::from_reader(bytes);
        let mut out = Vec::new();
        for rec in reader.deserialize() {
            out.push(rec.map_err(|e| self.wrap(&e, bytes))?);
        }
        Ok(out)
    }
}

/// Line numbers from byte offsets. The `csv` crate's own line count lags behind blank lines,
/// comment lines and CRLF line ends (a record's position is where the reader stood before
/// skipping them), so lines are counted here: from a record's start offset, skipped line ends
/// and comment lines are passed over, and the line is one more than the `\n` before that.
#[derive(Default)]
struct LineCounter {
    /// Offset up to which `\n` have been counted, and the line number there.
    offset: usize,
    line: u64,
}

impl LineCounter {
    /// The line on which the record read from `start` begins (offsets must not decrease
    /// from one call to the next).
    fn line_of(&mut self, bytes: &[u8], start: usize, comment: Option<u8>) -> u64 {
        let mut i = start.min(bytes.len());
        loop {
            match bytes.get(i) {
                Some(b'\r' | b'\n') => i += 1,
                Some(&b) if Some(b) == comment => {
                    i = bytes[i..]
                        .iter()
                        .position(|&b| b == b'\n')
                        .map_or(bytes.len(), |k| i + k + 1);
                }
                _ => break,
            }
        }
        if i < self.offset {
            *self = LineCounter::default();
        }
        let newlines = bytes[self.offset..i]
            .iter()
            .filter(|&&b| b == b'\n')
            .count();
        self.line += newlines as u64;
        self.offset = i;
        self.line + 1
    }
}

/// A csv error as "line L, field F: what", with the line counted by [`LineCounter`].
fn describe_csv_error(e: &csv::Error, line: Option<u64>) -> String {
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
    fn csv_writer_quotes_only_where_needed_and_the_reader_reads_it_back() {
        let mut w = CsvWriter::new();
        w.record(["name", "x", "y"]).unwrap();
        w.record(["a, \"b\"", "1", ""]).unwrap();
        w.record(["plain", "-0.5", "2"]).unwrap();
        let bytes = w.into_bytes().unwrap();
        assert_eq!(
            String::from_utf8_lossy(&bytes),
            "name,x,y\n\"a, \"\"b\"\"\",1,\n plain,-0.5,2\n".replace("\n ", "\n")
        );
        let reader = CsvReader::new("mem.csv");
        let rows: Vec<CsvRow> = reader.rows(&bytes).collect::<Result<_>>().unwrap();
        assert_eq!(rows.len(), 3);
        assert_eq!(rows[1].fields(), ["a, \"b\"", "1", ""]);
        assert_eq!((rows[1].line, rows[2].line), (2, 3));
        let mut w = CsvWriter::new();
        w.record(["a", "b"]).unwrap();
        assert!(
            w.record(["only one"]).is_err(),
            "records must have equal lengths"
        );
    }

    #[test]
    fn csv_reader_skips_blank_lines_bom_and_comments_and_keeps_line_numbers() {
        let text = "\u{feff}s, a\r\n\r\n  ,  \n# note, \"x\n 1 , 2 \n";
        let reader = CsvReader::new("f.csv").comment(b'#');
        let rows: Vec<CsvRow> = reader.rows(text.as_bytes()).collect::<Result<_>>().unwrap();
        let got: Vec<(u64, Vec<&str>)> = rows.iter().map(|r| (r.line, r.fields())).collect();
        assert_eq!(got, vec![(1, vec!["s", "a"]), (5, vec!["1", "2"])]);
        let e = reader.error(5, Some(2), "bad").to_string();
        assert!(e.ends_with("f.csv, line 5, field 2: bad"), "{e}");
    }

    #[test]
    fn csv_deserialize_errors_name_origin_line_and_field() {
        #[derive(serde::Deserialize, serde::Serialize, Debug, PartialEq)]
        struct Row {
            a: u32,
            b: f64,
        }
        let rows = vec![Row { a: 1, b: 0.5 }, Row { a: 2, b: 1.0 }];
        let bytes = csv_bytes(&rows).unwrap();
        assert_eq!(bytes, b"a,b\n1,0.5\n2,1.0\n");
        let reader = CsvReader::new("r.csv");
        assert_eq!(reader.deserialize::<Row>(&bytes).unwrap(), rows);
        let e = reader
            .deserialize::<Row>(b"a,b\n1,0.5\nx,1\n")
            .unwrap_err()
            .to_string();
        assert!(e.contains("r.csv: line 3, field 1"), "{e}");
    }

    #[test]
    fn temp_names_are_recognised() {
        assert_eq!(temp_owner(".table3.csv.123.tmp"), Some(123));
        assert_eq!(temp_owner(".x.tmp"), None);
        assert_eq!(temp_owner("table3.csv"), None);
    }
}
