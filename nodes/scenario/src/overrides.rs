//! `--set FIELD=VALUE`: a dotted path into the scenario's TOML table and a
//! value read as TOML (a bare word that is not TOML is a string).

use crate::ScenarioError;

/// Set `a.b.c = value` in a TOML table. The value is read as TOML (number,
/// boolean, string, array); a bare word that is not TOML is taken as a string.
pub(crate) fn apply_override(table: &mut toml::Table, text: &str) -> Result<(), ScenarioError> {
    let (path, raw) = text
        .split_once('=')
        .ok_or_else(|| ScenarioError::OverrideSyntax(text.to_string()))?;
    let path = path.trim();
    let raw = raw.trim();
    if path.is_empty() {
        return Err(ScenarioError::OverrideSyntax(text.to_string()));
    }
    let value = parse_override_value(raw);
    let keys: Vec<&str> = path.split('.').collect();
    let mut cur = table;
    for (i, key) in keys.iter().enumerate() {
        if i + 1 == keys.len() {
            if !cur.contains_key(*key) {
                return Err(ScenarioError::OverridePath {
                    field: path.to_string(),
                    reason: format!(
                        "no field `{key}` here; known: {}",
                        cur.keys().cloned().collect::<Vec<_>>().join(", ")
                    ),
                });
            }
            // Keep the type of the field: an integer field given 2.0 stays refused by serde,
            // but a float field given 200 becomes 200.0.
            let value = match (&cur[*key], value) {
                (toml::Value::Float(_), toml::Value::Integer(i)) => toml::Value::Float(i as f64),
                (toml::Value::String(_), toml::Value::Integer(i)) => {
                    toml::Value::String(i.to_string())
                }
                (_, v) => v,
            };
            cur.insert(key.to_string(), value);
            return Ok(());
        }
        match cur.get_mut(*key) {
            Some(toml::Value::Table(t)) => cur = t,
            _ => {
                return Err(ScenarioError::OverridePath {
                    field: path.to_string(),
                    reason: format!("`{key}` is not a section of the scenario"),
                })
            }
        }
    }
    unreachable!("loop returns at the last key")
}

fn parse_override_value(raw: &str) -> toml::Value {
    // Non-finite numbers as Rust and users write them (`--dt nan`), which
    // TOML spells nan/inf: a number, refused by validation naming the field.
    match raw.to_ascii_lowercase().as_str() {
        "nan" | "+nan" | "-nan" => return toml::Value::Float(f64::NAN),
        "inf" | "+inf" | "infinity" | "+infinity" => return toml::Value::Float(f64::INFINITY),
        "-inf" | "-infinity" => return toml::Value::Float(f64::NEG_INFINITY),
        _ => {}
    }
    let doc = format!("v = {raw}");
    match toml::from_str::<toml::Table>(&doc) {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or(toml::Value::String(raw.to_string())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}
