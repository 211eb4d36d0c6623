//! `--set path=value` overrides: the value is RON, converted to the JSON
//! shape serde expects and set at the dot-separated path of the case's JSON
//! tree, which is then deserialised again.

use super::{Case, ConfigError};

impl Case {
    /// Apply one `path=value` override (value in RON syntax).
    pub fn with_override(&self, spec: &str) -> Result<Case, ConfigError> {
        let (path, value) = spec.split_once('=').ok_or_else(|| ConfigError::Override {
            path: spec.to_string(),
            msg: "expected PATH=VALUE, e.g. --set reynolds=400".into(),
        })?;
        let path = path.trim();
        let err = |msg: String| ConfigError::Override {
            path: path.to_string(),
            msg,
        };
        let new = ron_to_json(value.trim())
            .map_err(|m| err(format!("cannot parse value `{}`: {m}", value.trim())))?;
        let tree = serde_json::to_value(self).map_err(|e| err(e.to_string()))?;
        let mut t1 = tree.clone();
        set_path(&mut t1, path, new).map_err(err)?;
        match serde_json::from_value::<Case>(t1) {
            Ok(c) => Ok(c),
            // `None` is both Option::None and the unit variant of enums such as `analysis`
            Err(_) if value.trim() == "None" => {
                let mut t2 = tree;
                set_path(&mut t2, path, serde_json::Value::String("None".into())).map_err(err)?;
                serde_json::from_value::<Case>(t2).map_err(|e| err(format!("wrong type: {e}")))
            }
            Err(e) => Err(err(format!("wrong type: {e}"))),
        }
    }
}

/// Convert a RON value (number, bool, string, bare identifier, list, tuple,
/// `Some(..)`/`None`, or `Variant(args)`) to the JSON shape serde expects.
fn ron_to_json(s: &str) -> Result<serde_json::Value, String> {
    let ident = |s: &str| {
        let mut c = s.chars();
        c.next().is_some_and(|c| c.is_ascii_uppercase())
            && c.all(|c| c.is_ascii_alphanumeric() || c == '_')
    };
    if ident(s) && s != "None" {
        return Ok(serde_json::Value::String(s.to_string()));
    }
    // Variant(args): externally tagged enum with a newtype/tuple payload
    if let Some(open) = s.find('(') {
        let name = &s[..open];
        if ident(name) && name != "Some" && s.ends_with(')') {
            let inner = ron_to_json(&s[open + 1..s.len() - 1])?;
            return Ok(serde_json::json!({ name: inner }));
        }
    }
    let v: ron::Value = ron::from_str(s).map_err(|e| e.to_string())?;
    fn conv(v: ron::Value) -> Result<serde_json::Value, String> {
        use ron::Value as R;
        Ok(match v {
            R::Bool(b) => serde_json::Value::Bool(b),
            R::Char(c) => serde_json::Value::String(c.to_string()),
            R::String(s) => serde_json::Value::String(s),
            R::Number(n) => match n {
                ron::Number::Integer(i) => serde_json::json!(i),
                ron::Number::Float(f) => {
                    let f = f.get();
                    if !f.is_finite() {
                        return Err(format!("{f} is not a finite number"));
                    }
                    serde_json::json!(f)
                }
            },
            R::Option(None) | R::Unit => serde_json::Value::Null,
            R::Option(Some(b)) => conv(*b)?,
            R::Seq(s) => {
                serde_json::Value::Array(s.into_iter().map(conv).collect::<Result<_, _>>()?)
            }
            R::Map(m) => {
                let mut o = serde_json::Map::new();
                for (k, v) in m {
                    let k = match k {
                        R::String(s) => s,
                        other => return Err(format!("map key {other:?} must be a string")),
                    };
                    o.insert(k, conv(v)?);
                }
                serde_json::Value::Object(o)
            }
        })
    }
    conv(v)
}

/// Set `path` (dot-separated) in a JSON tree; enum wrappers `{"Variant": {...}}`
/// are entered implicitly.
fn set_path(
    tree: &mut serde_json::Value,
    path: &str,
    new: serde_json::Value,
) -> Result<(), String> {
    let mut node = tree;
    let parts: Vec<&str> = path.split('.').collect();
    for (i, part) in parts.iter().enumerate() {
        let last = i + 1 == parts.len();
        // step into an enum wrapper that is not itself named by the path
        let wrapper = match &*node {
            serde_json::Value::Object(m) if m.len() == 1 && !m.contains_key(*part) => m
                .keys()
                .next()
                .filter(|k| k.chars().next().is_some_and(|c| c.is_ascii_uppercase()))
                .cloned(),
            _ => None,
        };
        if let Some(key) = wrapper {
            node = node
                .get_mut(&key)
                .ok_or("internal: enum wrapper vanished")?;
        }
        let here = parts[..i].join(".");
        match node {
            serde_json::Value::Object(m) => {
                if !m.contains_key(*part) {
                    let mut fields: Vec<&String> = m.keys().collect();
                    fields.sort();
                    let fields: Vec<&str> = fields.iter().map(|s| s.as_str()).collect();
                    return Err(format!(
                        "no field `{part}`{} (fields: {})",
                        if here.is_empty() {
                            String::new()
                        } else {
                            format!(" in `{here}`")
                        },
                        fields.join(", ")
                    ));
                }
                if last {
                    m.insert(part.to_string(), new);
                    return Ok(());
                }
                node = m.get_mut(*part).ok_or("internal: key vanished")?;
            }
            serde_json::Value::Array(a) => {
                let idx: usize = part.parse().map_err(|_| {
                    format!("`{here}` is a list: index with a number, not `{part}`")
                })?;
                let len = a.len();
                let slot = a.get_mut(idx).ok_or(format!(
                    "index {idx} out of range for `{here}` (length {len})"
                ))?;
                if last {
                    *slot = new;
                    return Ok(());
                }
                node = slot;
            }
            _ => return Err(format!("`{here}` is a value, it has no field `{part}`")),
        }
    }
    Ok(())
}
