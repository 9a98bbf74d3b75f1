//! Reading lines: the whole file as text, a line's tag, and a [`Record`] of named fields that parses numbers
//! and ids and turns every failure into a [`ReadError`] naming file, line and field.

use std::io::BufRead;

use super::*;

/// The longest line a reader accepts (bytes, without its line break).
pub const MAX_LINE: usize = 1 << 20;

/// Lines streamed from a reader: `\n`, `\r\n` and a lone `\r` end a line; a line longer than [`MAX_LINE`]
/// or not valid UTF-8 is an error naming its number. Memory stays at one line, whatever the input's size.
/// Bytes of lines read so far by every reader of this process (line breaks counted as one byte), for a
/// progress display: the caller compares it with the file's size. Only ever added to.
pub(crate) static BYTES_READ: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(0);

pub(crate) struct Lines<'p, R> {
    reader: R,
    file: &'p Path,
    buf: Vec<u8>,
    line: usize,
    /// The last line ended with `\r`: a `\n` right after it belongs to that break.
    after_cr: bool,
    done: bool,
}

impl<'p, R: BufRead> Lines<'p, R> {
    pub fn new(reader: R, file: &'p Path) -> Self {
        Self {
            reader,
            file,
            buf: Vec::new(),
            line: 0,
            after_cr: false,
            done: false,
        }
    }

    /// The reader, positioned after the last line returned.
    pub fn into_inner(self) -> R {
        self.reader
    }

    /// The next line and its 1-based number, `None` at the end.
    pub fn next_line(&mut self) -> Result<Option<(usize, &str)>, ReadError> {
        if self.done {
            return Ok(None);
        }
        self.buf.clear();
        let ended = self.fill_line()?;
        if !ended && self.buf.is_empty() {
            self.done = true;
            return Ok(None);
        }
        self.line += 1;
        BYTES_READ.fetch_add(
            self.buf.len() as u64 + 1,
            std::sync::atomic::Ordering::Relaxed,
        );
        let (file, line) = (self.file, self.line);
        std::str::from_utf8(&self.buf)
            .map(|s| Some((line, s)))
            .map_err(|_| ReadError::new(file, line, "", "line is not valid UTF-8 text"))
    }

    /// Append the next line's bytes to `buf`; whether a line break ended it.
    fn fill_line(&mut self) -> Result<bool, ReadError> {
        loop {
            let line = self.line + 1;
            let chunk = match self.reader.fill_buf() {
                Ok(c) => c,
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => {
                    return Err(ReadError::new(
                        self.file,
                        line,
                        "",
                        format!("cannot read file: {e}"),
                    ));
                }
            };
            if chunk.is_empty() {
                return Ok(false);
            }
            let skip = usize::from(self.after_cr && chunk[0] == b'\n');
            self.after_cr = false;
            let rest = &chunk[skip..];
            let end = rest.iter().position(|&c| c == b'\n' || c == b'\r');
            let take = end.unwrap_or(rest.len());
            if self.buf.len() + take > MAX_LINE {
                return Err(ReadError::new(
                    self.file,
                    line,
                    "",
                    format!(
                        "line is longer than {} MiB, the longest line graphslam reads",
                        MAX_LINE >> 20
                    ),
                ));
            }
            self.buf.extend_from_slice(&rest[..take]);
            if let Some(e) = end {
                self.after_cr = rest[e] == b'\r';
                self.reader.consume(skip + e + 1);
                return Ok(true);
            }
            let n = skip + take;
            self.reader.consume(n);
        }
    }
}

/// Open `path` for streaming.
pub(crate) fn open(path: &Path) -> Result<std::io::BufReader<std::fs::File>, ReadError> {
    let f = std::fs::File::open(path)
        .map_err(|e| ReadError::new(path, 0, "", format!("cannot read file: {e}")))?;
    Ok(std::io::BufReader::with_capacity(1 << 16, f))
}

/// The whole (small, companion) file as text, its lines checked as [`Lines`] checks them and joined by `\n`.
pub(crate) fn read_text(path: &Path) -> Result<String, ReadError> {
    let mut lines = Lines::new(open(path)?, path);
    let mut text = String::new();
    while let Some((_, line)) = lines.next_line()? {
        text.push_str(line);
        text.push('\n');
    }
    Ok(text)
}

/// The largest magnitude a coordinate or measurement may have (m, rad, s): 10⁹ m is beyond the Moon, far
/// beyond any map a 2D graph models, and keeps every product a solver forms finite (docs/FORMAT.md).
pub const MAX_COORDINATE: f64 = 1e9;
/// The largest magnitude an information-matrix entry may have: σ = 1 µm (or µrad) gives 10¹².
pub const MAX_INFORMATION: f64 = 1e12;
/// How many characters of a field an error message quotes.
const QUOTE_CHARS: usize = 80;

/// `s` as quoted in an error message: at most [`QUOTE_CHARS`] characters, then an ellipsis.
pub(crate) fn clip(s: &str) -> std::borrow::Cow<'_, str> {
    match s.char_indices().nth(QUOTE_CHARS) {
        None => s.into(),
        Some((end, _)) => format!("{}… ({} bytes)", &s[..end], s.len()).into(),
    }
}

/// The lines of `text` with their 1-based numbers; `\n`, `\r\n` and a lone `\r` each end a line.
pub(crate) fn lines(text: &str) -> impl Iterator<Item = (usize, &str)> {
    let mut rest = text;
    let mut n = 0;
    std::iter::from_fn(move || {
        if rest.is_empty() {
            return None;
        }
        n += 1;
        let end = rest.find(['\n', '\r']).unwrap_or(rest.len());
        let line = &rest[..end];
        let skip = match rest.as_bytes().get(end) {
            Some(b'\r') if rest.as_bytes().get(end + 1) == Some(&b'\n') => 2,
            Some(_) => 1,
            None => 0,
        };
        rest = &rest[end + skip..];
        Some((n, line))
    })
}

/// The tag of a line, `None` for blank and comment lines.
pub(crate) fn first_token(line: &str) -> Option<&str> {
    let t = line.split_whitespace().next()?;
    if t.starts_with('#') { None } else { Some(t) }
}

/// One data line: its tag and fields, with the field names its tag defines.
pub(crate) struct Record<'a> {
    pub file: &'a Path,
    pub line: usize,
    pub fields: Vec<&'a str>,
    pub names: &'static [&'static str],
}

impl<'a> Record<'a> {
    /// Split a line whose tag has a fixed list of fields; a missing or extra field is an error.
    pub fn fixed(
        file: &'a Path,
        line: usize,
        text: &'a str,
        names: &'static [&'static str],
    ) -> Result<Self, ReadError> {
        let mut it = text.split_whitespace();
        let tag = it.next().unwrap_or("");
        Self::with_fields(file, line, tag, it.collect(), names)
    }

    /// A record from fields already split (CSV rows, tagless number columns); `tag` names the kind of line in
    /// messages. A missing or extra field is an error.
    pub fn with_fields(
        file: &'a Path,
        line: usize,
        tag: &'a str,
        fields: Vec<&'a str>,
        names: &'static [&'static str],
    ) -> Result<Self, ReadError> {
        let rec = Record {
            file,
            line,
            fields,
            names,
        };
        if rec.fields.len() < names.len() {
            let missing = names[rec.fields.len()];
            return Err(rec.err(
                missing,
                format!(
                    "truncated line: field '{missing}' is missing ({tag} has {} fields: {}; found {})",
                    names.len(),
                    names.join(" "),
                    rec.fields.len()
                ),
            ));
        }
        if rec.fields.len() > names.len() {
            let k = names.len();
            return Err(rec.err(
                "extra",
                format!(
                    "extra field {} ('{}'): {tag} has {} fields ({}), this line has {}",
                    k + 1,
                    clip(rec.fields[k]),
                    names.len(),
                    names.join(" "),
                    rec.fields.len()
                ),
            ));
        }
        Ok(rec)
    }

    pub fn err(&self, field: impl Into<String>, message: impl Into<String>) -> ReadError {
        ReadError::new(self.file, self.line, field, message)
    }

    fn name(&self, k: usize) -> String {
        match self.names.get(k) {
            Some(n) => (*n).to_string(),
            None => format!("field {}", k + 1),
        }
    }

    /// Field `k` as a finite number.
    pub fn num(&self, k: usize) -> Result<f64, ReadError> {
        let s = self.fields[k];
        let q = clip(s);
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(self.err(
                self.name(k),
                format!("'{q}' is not a finite number (NaN and infinity are refused)"),
            )),
            Err(_) => Err(self.err(self.name(k), format!("'{q}' is not a number"))),
        }
    }

    /// Field `k` as a coordinate or measurement: finite and at most [`MAX_COORDINATE`] in magnitude.
    pub fn coordinate(&self, k: usize) -> Result<f64, ReadError> {
        self.bounded(k, MAX_COORDINATE, "coordinates and measurements")
    }

    /// Field `k` as an information-matrix entry: at most [`MAX_INFORMATION`] in magnitude.
    pub fn information_entry(&self, k: usize) -> Result<f64, ReadError> {
        self.bounded(k, MAX_INFORMATION, "information entries")
    }

    fn bounded(&self, k: usize, bound: f64, what: &str) -> Result<f64, ReadError> {
        let v = self.num(k)?;
        if v.abs() > bound {
            return Err(self.err(
                self.name(k),
                format!(
                    "{v:e} is beyond the physical bound ±{bound:e} for {what} (docs/FORMAT.md)"
                ),
            ));
        }
        Ok(v)
    }

    /// `N` coordinates starting at field `k`.
    pub fn coordinates<const N: usize>(&self, k: usize) -> Result<[f64; N], ReadError> {
        let mut out = [0.0; N];
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.coordinate(k + i)?;
        }
        Ok(out)
    }

    /// `N` numbers starting at field `k`.
    pub fn nums<const N: usize>(&self, k: usize) -> Result<[f64; N], ReadError> {
        let mut out = [0.0; N];
        for (i, o) in out.iter_mut().enumerate() {
            *o = self.num(k + i)?;
        }
        Ok(out)
    }

    /// Field `k` as an integer vertex id.
    pub fn id(&self, k: usize) -> Result<i64, ReadError> {
        let s = self.fields[k];
        s.parse::<i64>().map_err(|_| {
            let q = clip(s);
            self.err(self.name(k), format!("'{q}' is not an integer vertex id"))
        })
    }

    /// Field `k` as an integer id that the file may write as a float (`5.0000000000000000e+000`).
    pub fn int_id(&self, k: usize) -> Result<i64, ReadError> {
        let s = self.fields[k];
        if let Ok(i) = s.parse::<i64>() {
            return Ok(i);
        }
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() && v.fract() == 0.0 && v.abs() < 9.0e15 => Ok(v as i64),
            _ => Err(self.err(self.name(k), format!("'{}' is not an integer id", clip(s)))),
        }
    }

    /// An information matrix computed from the line (e.g. a covariance's inverse), checked against
    /// [`MAX_INFORMATION`].
    pub fn bounded_info(&self, info: Information, field: &str) -> Result<Information, ReadError> {
        let big = info
            .m()
            .iter()
            .flatten()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        if big > MAX_INFORMATION {
            return Err(self.err(
                field,
                format!(
                    "the information (inverse covariance) has an entry {big:e}, beyond the physical bound \
                     ±{MAX_INFORMATION:e} (docs/FORMAT.md)"
                ),
            ));
        }
        Ok(info)
    }

    /// Wrap an information-matrix error; `order` says which entries the file gave, in which order.
    pub fn info(
        &self,
        r: Result<Information, NoiseError>,
        order: &str,
    ) -> Result<Information, ReadError> {
        r.map_err(|e| self.err("information", format!("{e}; entries are {order}")))
    }
}
