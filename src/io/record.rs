//! Reading lines: the whole file as text, a line's tag, and a [`Record`] of named fields that parses numbers
//! and ids and turns every failure into a [`ReadError`] naming file, line and field.

use super::*;

/// The whole file as text; a non-UTF-8 byte is an error naming its line.
pub(crate) fn read_text(path: &Path) -> Result<String, ReadError> {
    let bytes = std::fs::read(path)
        .map_err(|e| ReadError::new(path, 0, "", format!("cannot read file: {e}")))?;
    String::from_utf8(bytes).map_err(|e| {
        let upto = e.utf8_error().valid_up_to();
        let line = e.as_bytes()[..upto].iter().filter(|&&b| b == b'\n').count() + 1;
        ReadError::new(path, line, "", "line is not valid UTF-8 text")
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
    pub tag: &'a str,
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
            tag,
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
                    rec.fields[k],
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
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            Ok(_) => Err(self.err(
                self.name(k),
                format!("'{s}' is not a finite number (NaN and infinity are refused)"),
            )),
            Err(_) => Err(self.err(self.name(k), format!("'{s}' is not a number"))),
        }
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
        s.parse::<i64>()
            .map_err(|_| self.err(self.name(k), format!("'{s}' is not an integer vertex id")))
    }

    /// Field `k` as an integer id that the file may write as a float (`5.0000000000000000e+000`).
    pub fn int_id(&self, k: usize) -> Result<i64, ReadError> {
        let s = self.fields[k];
        if let Ok(i) = s.parse::<i64>() {
            return Ok(i);
        }
        match s.parse::<f64>() {
            Ok(v) if v.is_finite() && v.fract() == 0.0 && v.abs() < 9.0e15 => Ok(v as i64),
            Ok(_) => Err(self.err(self.name(k), format!("'{s}' is not an integer id"))),
            Err(_) => Err(self.err(self.name(k), format!("'{s}' is not an integer id"))),
        }
    }

    /// An endpoint reference: the id in field `k`, remembered with its field name for later errors.
    pub fn end(&self, k: usize) -> Result<EndRef, ReadError> {
        Ok(EndRef {
            id: self.id(k)?,
            field: self.names.get(k).copied().unwrap_or("id"),
        })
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
