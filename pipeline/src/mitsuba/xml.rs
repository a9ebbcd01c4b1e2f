//! A minimal XML writer for Mitsuba's scene format: nested elements with
//! attributes, indented, attribute values escaped.

use std::fmt::Write as _;

/// An XML document being written.
#[derive(Default)]
pub(super) struct Doc {
    /// The text so far.
    pub text: String,
    open: Vec<&'static str>,
}

/// `s` with the five XML special characters escaped.
pub(super) fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            // "--" cannot appear in a comment; no attribute needs it either way.
            '-' if out.ends_with('-') => out.push_str("&#45;"),
            c => out.push(c),
        }
    }
    out
}

impl Doc {
    /// The current indentation.
    pub fn indent(&self) -> String {
        "    ".repeat(self.open.len())
    }

    fn tag(&mut self, name: &str, attrs: &[(&str, &str)], close: bool) {
        let _ = write!(self.text, "{}<{name}", self.indent());
        for (k, v) in attrs {
            let _ = write!(self.text, " {k}=\"{}\"", escape(v));
        }
        self.text.push_str(if close { "/>\n" } else { ">\n" });
    }

    /// Opens `<name …>`.
    pub fn open(&mut self, name: &'static str, attrs: &[(&str, &str)]) {
        self.tag(name, attrs, false);
        self.open.push(name);
    }

    /// Writes `<name …/>`.
    pub fn empty(&mut self, name: &str, attrs: &[(&str, &str)]) {
        self.tag(name, attrs, true);
    }

    /// Writes `<kind name="name" value="value"/>` (a Mitsuba property).
    pub fn value(&mut self, kind: &str, name: &str, value: &str) {
        self.empty(kind, &[("name", name), ("value", value)]);
    }

    /// Closes the innermost element, which must be `name`.
    pub fn close(&mut self, name: &'static str) {
        let top = self.open.pop();
        debug_assert_eq!(top, Some(name), "elements close in order");
        let _ = writeln!(self.text, "{}</{name}>", self.indent());
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn elements_nest_and_attributes_are_escaped() {
        let mut d = Doc::default();
        d.open("scene", &[("version", "3.0.0")]);
        d.value("string", "filename", "a&b\"<c>.ply");
        d.close("scene");
        assert_eq!(
            d.text,
            "<scene version=\"3.0.0\">\n    <string name=\"filename\" value=\"a&amp;b&quot;&lt;c&gt;.ply\"/>\n</scene>\n"
        );
        assert_eq!(escape("a--b"), "a-&#45;b");
    }
}
