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
    /// The last line returned lies in the reader's buffer, this many bytes with its break: consumed at
    /// the next call, so that a line within one buffer is not copied.
    pending: usize,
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
            pending: 0,
            line: 0,
            after_cr: false,
            done: false,
        }
    }

    /// The reader, positioned after the last line returned.
    pub fn into_inner(mut self) -> R {
        self.reader.consume(std::mem::take(&mut self.pending));
        self.reader
    }

    /// The next line and its 1-based number, `None` at the end.
    pub fn next_line(&mut self) -> Result<Option<(usize, &str)>, ReadError> {
        self.reader.consume(std::mem::take(&mut self.pending));
        if self.done {
            return Ok(None);
        }
        // A line whole in the reader's buffer is returned from there, and consumed at the next call.
        if let Some((skip, e)) = self.line_in_buffer() {
            self.line += 1;
            let (file, line) = (self.file, self.line);
            // The buffer is not empty, so this returns it again without reading.
            let chunk = self.reader.fill_buf().unwrap_or_default();
            let bytes = chunk.get(skip..skip + e).ok_or_else(|| {
                ReadError::new(file, line, "", "cannot read file: its buffer changed")
            })?;
            return Self::text(file, line, bytes);
        }
        // Across buffers (or at an error, which `fill_line` reports): copied into `buf`.
        self.buf.clear();
        let ended = self.fill_line()?;
        if !ended && self.buf.is_empty() {
            self.done = true;
            return Ok(None);
        }
        self.line += 1;
        Self::text(self.file, self.line, &self.buf)
    }

    /// Where the next line lies whole in the reader's buffer: the bytes to skip first (a `\n` after an
    /// earlier `\r`) and the line's length; `pending` then covers the line and its break.
    fn line_in_buffer(&mut self) -> Option<(usize, usize)> {
        let chunk = self.reader.fill_buf().ok()?;
        let skip = usize::from(self.after_cr && chunk.first() == Some(&b'\n'));
        let rest = &chunk[skip..];
        let e = memchr::memchr2(b'\n', b'\r', rest).filter(|&e| e <= MAX_LINE)?;
        // A `\r` last in the buffer may have its `\n` in the next fill: `after_cr` skips it there.
        self.after_cr = rest[e] == b'\r';
        self.pending = skip + e + 1;
        Some((skip, e))
    }

    /// Line `line`'s bytes as text, counted in [`BYTES_READ`].
    fn text<'b>(
        file: &Path,
        line: usize,
        bytes: &'b [u8],
    ) -> Result<Option<(usize, &'b str)>, ReadError> {
        BYTES_READ.fetch_add(bytes.len() as u64 + 1, std::sync::atomic::Ordering::Relaxed);
        std::str::from_utf8(bytes)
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
            let end = memchr::memchr2(b'\n', b'\r', rest);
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

/// The whitespace-separated fields of a line, as [`str::split_whitespace`] gives them. An ASCII line (in
/// practice every line of the formats graphslam reads) is split on its bytes: the same six ASCII whitespace characters (space, tab,
/// line feed, vertical tab, form feed, carriage return) without decoding characters, which made the split
/// the reader's largest cost (13 % of reading a 10⁵-pose g2o file).
pub(crate) fn fields(line: &str) -> impl Iterator<Item = &str> {
    let ascii = line.is_ascii();
    let (mut bytes, mut unicode) = if ascii {
        (Some(line), None)
    } else {
        (None, Some(line.split_whitespace()))
    };
    std::iter::from_fn(move || {
        if let Some(u) = unicode.as_mut() {
            return u.next();
        }
        let rest = bytes?;
        let b = rest.as_bytes();
        let Some(start) = b.iter().position(|&c| !is_space(c)) else {
            bytes = None;
            return None;
        };
        let end = b[start..]
            .iter()
            .position(|&c| is_space(c))
            .map_or(b.len(), |e| start + e);
        // Both ends are at ASCII bytes of an ASCII line, so at character boundaries.
        bytes = Some(&rest[end..]);
        Some(&rest[start..end])
    })
}

/// Whether an ASCII byte is whitespace to [`char::is_whitespace`] (which, unlike
/// [`u8::is_ascii_whitespace`], counts the vertical tab).
#[inline]
fn is_space(c: u8) -> bool {
    matches!(c, b' ' | b'\t' | b'\n' | 0x0b | 0x0c | b'\r')
}

/// The tag of a line, `None` for blank and comment lines.
pub(crate) fn first_token(line: &str) -> Option<&str> {
    let t = fields(line).next()?;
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
        let mut it = fields(text);
        let tag = it.next().unwrap_or("");
        // One more than the tag has, so that an extra field is seen without growing the vector.
        let mut found = Vec::with_capacity(names.len() + 1);
        found.extend(it);
        Self::with_fields(file, line, tag, found, names)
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
        // fast_float2: the same correctly rounded values and the same accepted forms as `str::parse`
        // (Lemire's algorithm with less overhead per call): numbers are a fifth of reading a g2o file.
        match fast_float2::parse::<f64, _>(s) {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(self.err(
                self.name(k),
                format!(
                    "'{}' is not a finite number (NaN and infinity are refused)",
                    clip(s)
                ),
            )),
            Err(_) => Err(self.err(self.name(k), format!("'{}' is not a number", clip(s)))),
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

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    /// Characters a line's text is drawn from: the six ASCII whitespace characters, Unicode ones, a
    /// control character that is not whitespace, and field text.
    const ALPHABET: &[char] = &[
        ' ', '\t', '\u{0b}', '\u{0c}', '\u{1}', 'a', '7', '.', '-', '\u{a0}', '\u{2003}', 'é', '#',
    ];

    /// Characters a number's text is drawn from, `inf` and `nan` among them.
    const NUMBER_ALPHABET: &[char] = &[
        '0', '1', '5', '9', '.', 'e', 'E', '+', '-', 'i', 'n', 'f', 'a', 'N', 'x', ' ',
    ];

    #[test]
    fn special_numbers_parse_as_the_standard_library_parses_them() {
        for t in [
            "1.",
            ".5",
            "+1.5",
            "-0",
            "1E+05",
            "inf",
            "-inf",
            "+infinity",
            "NaN",
            "nan",
            "1e",
            "e5",
            "1.5.2",
            " 1",
            "1 ",
            "",
            "-",
            "+",
            "0x10",
            "1_0",
            "1e400",
            "1e-400",
            "4.9e-324",
            "00012",
            "1,5",
            "+.e1",
            "1.7976931348623157e308",
            "2.2250738585072011e-308",
        ] {
            assert!(parses_alike(t), "{t:?}");
        }
    }

    /// Whether `fast_float2` and `str::parse::<f64>` agree on `t`: both refuse it, or both read the same
    /// bits (any NaN alike).
    fn parses_alike(t: &str) -> bool {
        match (fast_float2::parse::<f64, _>(t), t.parse::<f64>()) {
            (Ok(a), Ok(b)) => a.to_bits() == b.to_bits() || a.is_nan() && b.is_nan(),
            (Err(_), Err(_)) => true,
            _ => false,
        }
    }

    proptest! {
        /// The byte splitter gives exactly `split_whitespace`'s fields, on ASCII and non-ASCII lines.
        #[test]
        fn fields_split_as_split_whitespace(
            picks in proptest::collection::vec(0..ALPHABET.len(), 0..40)
        ) {
            let line: String = picks.iter().map(|&i| ALPHABET[i]).collect();
            let ours: Vec<&str> = fields(&line).collect();
            let std: Vec<&str> = line.split_whitespace().collect();
            prop_assert_eq!(ours, std);
        }

        /// `Record::num`'s parser reads what `str::parse::<f64>` reads, to the same bits, and refuses what
        /// it refuses: strings of number characters in any arrangement, and every double written
        /// shortest, in scientific notation and to 17 digits.
        #[test]
        fn numbers_parse_as_the_standard_library_parses_them(
            picks in proptest::collection::vec(0..NUMBER_ALPHABET.len(), 0..24),
            bits in any::<u64>(),
        ) {
            let x = f64::from_bits(bits);
            let texts = [
                picks.iter().map(|&i| NUMBER_ALPHABET[i]).collect::<String>(),
                format!("{x}"),
                format!("{x:e}"),
                format!("{x:.17e}"),
            ];
            for t in &texts {
                prop_assert!(parses_alike(t), "{:?}: {:?} against {:?}", t, fast_float2::parse::<f64, _>(t.as_str()), t.parse::<f64>());
            }
        }

        /// Lines read through a buffer of any size, with `\n`, `\r\n` and lone `\r` breaks falling on the
        /// buffer's edges, are the lines of the whole text with their numbers.
        #[test]
        fn lines_across_buffer_edges_are_the_texts_lines(
            parts in proptest::collection::vec((0usize..4, 0usize..3), 0..30),
            capacity in 1usize..12,
        ) {
            let breaks = ["\n", "\r\n", "\r"];
            let words = ["", "a", "VERTEX_SE2 1 2 3 4", "é x"];
            let text: String = parts
                .iter()
                .map(|&(w, b)| format!("{}{}", words[w], breaks[b]))
                .collect();
            let want: Vec<(usize, String)> = lines(&text).map(|(n, l)| (n, l.to_string())).collect();
            let reader = std::io::BufReader::with_capacity(capacity, text.as_bytes());
            let mut got = Vec::new();
            let mut it = Lines::new(reader, Path::new("t.g2o"));
            while let Some((n, l)) = it.next_line().unwrap() {
                got.push((n, l.to_string()));
            }
            prop_assert_eq!(got, want);
        }
    }

    #[test]
    fn a_line_that_is_not_utf8_names_its_number() {
        let text = b"VERTEX_SE2 0 0 0 0\nVERTEX_SE2 1 \xff 0 0\n";
        let mut it = Lines::new(&text[..], Path::new("t.g2o"));
        assert!(it.next_line().unwrap().is_some());
        let e = it.next_line().unwrap_err();
        assert_eq!(e.line, 2);
        assert!(e.message.contains("UTF-8"), "{}", e.message);
    }

    #[test]
    fn into_inner_is_after_the_last_line_returned() {
        use std::io::Read;
        let text = "first\nsecond\nrest";
        let mut it = Lines::new(text.as_bytes(), Path::new("t"));
        assert_eq!(it.next_line().unwrap(), Some((1, "first")));
        let mut rest = String::new();
        it.into_inner().read_to_string(&mut rest).unwrap();
        assert_eq!(rest, "second\nrest");
    }
}
