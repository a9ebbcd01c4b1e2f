//! `--set section.key=value`: scene keys changed from the command line.
//!
//! Each override names a key by its dotted path (`quality.sg_lobes`,
//! `camera.fov_deg`, `objects[1].translate`: `[i]` indexes an array of
//! tables) and gives a TOML value (`64`, `[0, 1, 0]`, `"high"`; a bare word
//! that is not TOML is taken as a string). They are applied to the file's
//! TOML document, in order, and the result is loaded by the same code and
//! checked by the same rules as the file itself; an error about an
//! overridden key names the override.

use super::error::SceneError;

/// One `--set KEY=VALUE`.
#[derive(Clone, Debug, PartialEq)]
pub struct Override {
    /// The dotted key path as given.
    pub key: String,
    /// The value as given, for messages.
    pub text: String,
    /// The value parsed as TOML.
    pub value: toml::Value,
}

/// An override that cannot be parsed, or that names no place in the scene.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
pub enum OverrideError {
    /// No `=`.
    #[error("--set {0}: use KEY=VALUE, e.g. --set quality.sg_lobes=64 or --set objects[1].translate=[0,1,0]")]
    Syntax(String),
    /// The key is not a dotted path.
    #[error("--set {given}: `{key}` is not a key path (section.key, objects[1].key)")]
    NotAKeyPath {
        /// The override as given.
        given: String,
        /// Its key.
        key: String,
    },
    /// A segment that must be a table holds a value.
    #[error("`{0}` is a value, not a table")]
    NotATable(String),
    /// An index into an array the scene does not have.
    #[error("the scene has no array `{0}`")]
    NoArray(String),
    /// An index past the array's end.
    #[error("`{name}` has {len} entries (0 to {}), not {index}", len.saturating_sub(1))]
    Index {
        /// The array.
        name: String,
        /// Its length.
        len: usize,
        /// The index asked for.
        index: usize,
    },
}

impl Override {
    /// Parses `KEY=VALUE`.
    pub fn parse(s: &str) -> Result<Override, OverrideError> {
        let Some((key, text)) = s.split_once('=') else {
            return Err(OverrideError::Syntax(s.into()));
        };
        let (key, text) = (key.trim(), text.trim());
        if key.is_empty() || segments(key).is_err() {
            return Err(OverrideError::NotAKeyPath { given: s.into(), key: key.into() });
        }
        let value = match toml::from_str::<toml::Table>(&format!("v = {text}")) {
            Ok(mut t) => t.remove("v").expect("the key just parsed"),
            Err(_) => toml::Value::String(text.to_string()),
        };
        Ok(Override { key: key.into(), text: text.into(), value })
    }
}

/// A key path's segments: (name, optional index).
fn segments(key: &str) -> Result<Vec<(&str, Option<usize>)>, ()> {
    key.split('.')
        .map(|seg| match seg.find('[') {
            Some(p) if seg.ends_with(']') => {
                let i = seg[p + 1..seg.len() - 1].parse::<usize>().map_err(|_| ())?;
                if p == 0 { Err(()) } else { Ok((&seg[..p], Some(i))) }
            }
            Some(_) => Err(()),
            None if seg.is_empty() => Err(()),
            None => Ok((seg, None)),
        })
        .collect()
}

fn set(table: &mut toml::Table, o: &Override) -> Result<(), OverrideError> {
    let segs = segments(&o.key)
        .map_err(|_| OverrideError::NotAKeyPath { given: format!("{}={}", o.key, o.text), key: o.key.clone() })?;
    let mut here = table;
    for (k, (name, index)) in segs.iter().enumerate() {
        let last = k + 1 == segs.len();
        match (index, last) {
            (None, true) => {
                here.insert(name.to_string(), o.value.clone());
                return Ok(());
            }
            (None, false) => {
                let next = here.entry(name.to_string()).or_insert_with(|| toml::Value::Table(Default::default()));
                here = next.as_table_mut().ok_or_else(|| OverrideError::NotATable(name.to_string()))?;
            }
            (Some(i), _) => {
                let array = here
                    .get_mut(*name)
                    .and_then(toml::Value::as_array_mut)
                    .ok_or_else(|| OverrideError::NoArray(name.to_string()))?;
                let len = array.len();
                let item =
                    array.get_mut(*i).ok_or_else(|| OverrideError::Index { name: name.to_string(), len, index: *i })?;
                if last {
                    *item = o.value.clone();
                    return Ok(());
                }
                here = item.as_table_mut().ok_or_else(|| OverrideError::NotATable(format!("{name}[{i}]")))?;
            }
        }
    }
    Ok(())
}

/// `text` with `overrides` applied, as TOML text (the text itself without any).
pub fn apply(text: &str, file: &str, overrides: &[Override]) -> Result<String, SceneError> {
    if overrides.is_empty() {
        return Ok(text.to_string());
    }
    let mut table: toml::Table = toml::from_str(text).map_err(|e| {
        let line = e.span().map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
        SceneError { file: file.into(), line, key: None, message: e.message().trim().to_string() }
    })?;
    for o in overrides {
        set(&mut table, o).map_err(|m| SceneError {
            file: file.into(),
            line: None,
            key: Some(o.key.clone()),
            message: format!("--set {}={}: {m}", o.key, o.text),
        })?;
    }
    Ok(toml::to_string(&table).expect("a TOML table serialises"))
}

/// The override an error about `key` comes from, if any (the error's key
/// is the override's, or lies inside it).
pub fn blame<'a>(overrides: &'a [Override], key: Option<&str>) -> Option<&'a Override> {
    let key = key?;
    overrides
        .iter()
        .rev()
        .find(|o| key == o.key || key.starts_with(&format!("{}.", o.key)) || key.starts_with(&format!("{}[", o.key)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_arrays_and_new_tables() {
        let text = "[render]\nwidth = 8\n\n[[objects]]\nmesh = \"a.obj\"\n\n[[objects]]\nmesh = \"b.obj\"\n";
        let o = |s: &str| Override::parse(s).unwrap();
        let out = apply(
            text,
            "s.toml",
            &[
                o("render.width=64"),
                o("objects[1].translate=[0,1,0]"),
                o("quality.sg_lobes=32"),
                o("render.quality=high"),
            ],
        )
        .unwrap();
        let t: toml::Table = toml::from_str(&out).unwrap();
        assert_eq!(t["render"]["width"].as_integer(), Some(64));
        assert_eq!(t["render"]["quality"].as_str(), Some("high"), "a bare word is a string");
        assert_eq!(t["objects"][1]["translate"].as_array().unwrap().len(), 3);
        assert_eq!(t["objects"][0].get("translate"), None);
        assert_eq!(t["quality"]["sg_lobes"].as_integer(), Some(32));
        let e = apply(text, "s.toml", &[o("objects[5].scale=2")]).unwrap_err();
        assert!(e.to_string().contains("has 2 entries"), "{e}");
        let e = apply(text, "s.toml", &[o("render.width.x=2")]).unwrap_err();
        assert!(e.to_string().contains("not a table"), "{e}");
        assert!(Override::parse("render.width").is_err());
        assert!(Override::parse("a..b=1").is_err());
        assert!(Override::parse("[0]=1").is_err());
    }
}
