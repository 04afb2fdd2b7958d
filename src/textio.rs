//! Plain-text number tables (particle files, point lists): one record a line,
//! fields separated by whitespace or commas, `#` starts a comment, blank lines
//! skipped, and a first line of non-numbers (a header) skipped. And the one
//! way every output file is written: atomically.

/// One data line: its 1-based number, the trimmed text and the fields
/// (parsed where they are numbers).
pub struct Record<'a> {
    pub line: usize,
    pub text: &'a str,
    pub fields: Vec<&'a str>,
    pub numbers: Vec<Option<f64>>,
}

impl Record<'_> {
    /// All fields as finite numbers, or None.
    pub fn finite(&self) -> Option<Vec<f64>> {
        self.numbers
            .iter()
            .map(|v| v.filter(|x| x.is_finite()))
            .collect()
    }
}

/// The data records of `text`.
pub fn records(text: &str) -> impl Iterator<Item = Record<'_>> {
    let mut seen_data = false;
    text.lines().enumerate().filter_map(move |(i, raw)| {
        let line = raw.split('#').next().unwrap_or("").trim();
        if line.is_empty() {
            return None;
        }
        let fields: Vec<&str> = line
            .split(|c: char| c == ',' || c.is_whitespace())
            .filter(|s| !s.is_empty())
            .collect();
        let numbers: Vec<Option<f64>> = fields.iter().map(|s| s.parse::<f64>().ok()).collect();
        if !seen_data && numbers.iter().all(|v| v.is_none()) {
            return None; // header
        }
        seen_data = true;
        Some(Record {
            line: i + 1,
            text: line,
            fields,
            numbers,
        })
    })
}

/// Writes `contents` to `path` atomically: a temporary file beside it, then
/// renamed into place, so an interrupted run leaves the old file or the new
/// one, never a truncated one.
pub fn write_atomic(
    path: impl AsRef<std::path::Path>,
    contents: &[u8],
) -> crate::error::Result<()> {
    use crate::error::Error;
    let path = path.as_ref();
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, contents).map_err(|e| Error::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}
