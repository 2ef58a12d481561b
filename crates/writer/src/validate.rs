//! A small JSON-schema checker for the keywords our schemas use (`type`, `properties`,
//! `required`, `items`, `minItems`, `maxItems`, `minimum`, `maximum`, `oneOf`, `const`).
//! Any other keyword (other than annotations) is an error, so a schema can never pass a
//! message by using something this checker ignores. Used by tests.

use serde_json::Value;

const ANNOTATIONS: [&str; 4] = ["title", "description", "$comment", "$schema"];

/// Checks `value` against `schema`; the error names the JSON path that failed.
pub fn validate(schema: &Value, value: &Value) -> Result<(), String> {
    check(schema, value, "$")
}

fn check(schema: &Value, value: &Value, path: &str) -> Result<(), String> {
    let obj = schema
        .as_object()
        .ok_or_else(|| format!("{path}: schema is not an object"))?;
    for (k, s) in obj {
        match k.as_str() {
            k if ANNOTATIONS.contains(&k) => {}
            "type" => check_type(s, value, path)?,
            "properties" => check_properties(s, value, path)?,
            "required" => check_required(s, value, path)?,
            "items" => {
                if let Some(a) = value.as_array() {
                    for (i, x) in a.iter().enumerate() {
                        check(s, x, &format!("{path}[{i}]"))?;
                    }
                }
            }
            "minItems" | "maxItems" => check_item_count(k, s, value, path)?,
            "minimum" | "maximum" => check_bound(k, s, value, path)?,
            "oneOf" => check_one_of(s, value, path)?,
            "const" => check_const(s, value, path)?,
            other => return Err(format!("{path}: schema keyword {other} is not supported")),
        }
    }
    Ok(())
}

/// `type`: one of the JSON types (`integer` for whole numbers only).
fn check_type(s: &Value, value: &Value, path: &str) -> Result<(), String> {
    if let Some(types) = s.as_array() {
        // `["number", "null"]`: any one of them.
        return match types.iter().any(|t| check_type(t, value, path).is_ok()) {
            true => Ok(()),
            false => Err(format!("{path}: expected one of {s}, got {value}")),
        };
    }
    let t = s
        .as_str()
        .ok_or("type must be a string or an array of strings")?;
    let ok = match t {
        "null" => value.is_null(),
        "object" => value.is_object(),
        "array" => value.is_array(),
        "string" => value.is_string(),
        "boolean" => value.is_boolean(),
        "number" => value.is_number(),
        "integer" => value.is_i64() || value.is_u64(),
        other => return Err(format!("{path}: unsupported type {other}")),
    };
    if !ok {
        return Err(format!("{path}: expected {t}, got {value}"));
    }
    Ok(())
}

/// `properties`: each present field checked by its schema, and no field outside them.
fn check_properties(s: &Value, value: &Value, path: &str) -> Result<(), String> {
    let props = s.as_object().ok_or("properties must be an object")?;
    if let Some(v) = value.as_object() {
        for (name, sub) in props {
            if let Some(x) = v.get(name) {
                check(sub, x, &format!("{path}.{name}"))?;
            }
        }
        for name in v.keys() {
            if !props.contains_key(name) {
                return Err(format!("{path}: field {name} is not in the schema"));
            }
        }
    }
    Ok(())
}

/// `required`: the fields an object must have.
fn check_required(s: &Value, value: &Value, path: &str) -> Result<(), String> {
    if let Some(v) = value.as_object() {
        for r in s.as_array().ok_or("required must be an array")? {
            let r = r.as_str().ok_or("required entries must be strings")?;
            if !v.contains_key(r) {
                return Err(format!("{path}: missing required field {r}"));
            }
        }
    }
    Ok(())
}

/// `minItems` or `maxItems` (`k`): bounds on an array's length.
fn check_item_count(k: &str, s: &Value, value: &Value, path: &str) -> Result<(), String> {
    if let Some(a) = value.as_array() {
        let n = s.as_u64().ok_or("minItems/maxItems must be integers")? as usize;
        let bad = if k == "minItems" {
            a.len() < n
        } else {
            a.len() > n
        };
        if bad {
            return Err(format!("{path}: {} items violates {k} {n}", a.len()));
        }
    }
    Ok(())
}

/// `minimum` or `maximum` (`k`): bounds on a number.
fn check_bound(k: &str, s: &Value, value: &Value, path: &str) -> Result<(), String> {
    if let (Some(x), Some(lim)) = (value.as_f64(), s.as_f64()) {
        let bad = if k == "minimum" { x < lim } else { x > lim };
        if bad {
            return Err(format!("{path}: {x} violates {k} {lim}"));
        }
    }
    Ok(())
}

/// `oneOf`: exactly one of the alternatives matches.
fn check_one_of(s: &Value, value: &Value, path: &str) -> Result<(), String> {
    let alts = s.as_array().ok_or("oneOf must be an array")?;
    let n = alts
        .iter()
        .filter(|a| check(a, value, path).is_ok())
        .count();
    if n != 1 {
        return Err(format!(
            "{path}: {value} matches {n} of the oneOf alternatives"
        ));
    }
    Ok(())
}

/// `const`: the one allowed value (numbers compared as numbers).
fn check_const(s: &Value, value: &Value, path: &str) -> Result<(), String> {
    let same = match (s.as_f64(), value.as_f64()) {
        (Some(a), Some(b)) => a == b,
        _ => s == value,
    };
    if !same {
        return Err(format!("{path}: expected {s}, got {value}"));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::messages::*;
    use crate::schemas;

    fn location_fix() -> Value {
        serde_json::to_value(LocationFix {
            timestamp: Time { sec: 1, nsec: 2 },
            frame_id: "gnss",
            latitude: 50.0,
            longitude: 30.0,
            altitude: 1.0,
            position_covariance: [0.0; 9],
            position_covariance_type: 0,
            heading: 1.0,
            velocity: Vector3 {
                x: 1.0,
                y: 2.0,
                z: 0.0,
            },
        })
        .unwrap()
    }

    fn schema(text: &str) -> Value {
        serde_json::from_str(text).unwrap()
    }

    #[test]
    fn our_foxglove_messages_satisfy_foxglove_schemas() {
        let t = Time { sec: 1, nsec: 2 };
        let v = location_fix();
        validate(&schema(schemas::LOCATION_FIX), &v).unwrap();
        let pose = PoseInFrame {
            timestamp: t,
            frame_id: "enu",
            pose: Pose {
                position: Vector3 {
                    x: 0.0,
                    y: 0.0,
                    z: 0.0,
                },
                orientation: enu_orientation(0.3),
            },
        };
        validate(
            &schema(schemas::POSE_IN_FRAME),
            &serde_json::to_value(&pose).unwrap(),
        )
        .unwrap();
        let log = Log {
            timestamp: t,
            level: 3,
            message: "m",
            name: "dgkf",
            file: "f",
            line: 0,
        };
        validate(&schema(schemas::LOG), &serde_json::to_value(&log).unwrap()).unwrap();
    }

    #[test]
    fn checker_fails_on_wrong_messages() {
        let s = schema(schemas::LOCATION_FIX);
        let mut v = location_fix();
        v["position_covariance_type"] = 7.into();
        assert!(validate(&s, &v).is_err());
        v["position_covariance_type"] = 2.into();
        v["timestamp"]["nsec"] = 1_000_000_000u64.into();
        assert!(validate(&s, &v).is_err());
        v["timestamp"]["nsec"] = 0.into();
        v.as_object_mut().unwrap().remove("frame_id");
        assert!(validate(&s, &v).unwrap_err().contains("frame_id"));
        let h = schema(schemas::HEADING);
        let bad = serde_json::json!({"timestamp": {"sec": 1, "nsec": 0}, "heading_deg": "x"});
        assert!(validate(&h, &bad).is_err());
    }
}
