//! The checks every section shares: the magnitude and sign rules every number in the file
//! obeys ([`check_numbers`]), a key's value as written in messages ([`as_written`]), single
//! keys' checks ([`check`], [`check_opt`], [`offset_ns`]) and three-number vectors
//! ([`three_numbers`]).

use dgkf_core::units::s_to_ns;
use serde::{Deserialize, Serialize};

/// A vector of exactly three numbers (serde's arrays take the first three of a longer list).
pub(super) fn three_numbers<'de, D: serde::Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
    let v = Vec::<f64>::deserialize(d)?;
    <[f64; 3]>::try_from(v.as_slice()).map_err(|_| {
        let shown: Vec<f64> = v.iter().copied().take(6).collect();
        let more = if v.len() > 6 { ", …" } else { "" };
        serde::de::Error::custom(format!(
            "expected 3 numbers [x, y, z], got {} ({shown:?}{more})",
            v.len()
        ))
    })
}

/// As [`three_numbers`], for an optional key (a `default` field: absent is None).
pub(super) fn three_numbers_opt<'de, D: serde::Deserializer<'de>>(
    d: D,
) -> Result<Option<[f64; 3]>, D::Error> {
    three_numbers(d).map(Some)
}

/// A number as a person writes it: `2.5`, `0.001`, `1e308`, `-2e-9`.
pub(super) fn as_written(v: f64) -> String {
    if v == 0.0 || (1e-4..1e6).contains(&v.abs()) || !v.is_finite() {
        format!("{v}")
    } else {
        format!("{v:e}")
    }
}

/// Numbers every key must stay within, by magnitude: beyond them the model's noise and
/// discretisation overflow or underflow (the run would fail with a numerical error naming no
/// key). Zero is allowed where the key's own check allows it.
const MAGNITUDE: std::ops::RangeInclusive<f64> = 1e-9..=1e9;

/// Every number in `config` (walked by key, as written in the file): finite, 0 or of a
/// magnitude within [`MAGNITUDE`]; keys of sigmas and correlation times not negative, and
/// prior sigmas (`*sigma0*`, `[initial]`) and correlation times (`*_tau_s`) positive. The
/// message names the key and its value as written.
pub(super) fn check_numbers(config: &impl Serialize) -> Result<(), String> {
    let value = toml::Value::try_from(config).map_err(|e| e.to_string())?;
    let Some(sections) = value.as_table() else {
        return Ok(());
    };
    for (section, table) in sections {
        let Some(table) = table.as_table() else {
            continue;
        };
        for (key, v) in table {
            let numbers: Vec<f64> = match v {
                toml::Value::Float(f) => vec![*f],
                toml::Value::Integer(i) => vec![*i as f64],
                toml::Value::Array(a) => a.iter().filter_map(toml::Value::as_float).collect(),
                _ => continue,
            };
            let name = format!("[{section}] {key}");
            for x in numbers {
                let shown = as_written(x);
                if !x.is_finite() || (x != 0.0 && !MAGNITUDE.contains(&x.abs())) {
                    return Err(format!(
                        "{name} = {shown} is out of range: every number must be finite, and 0 or between 1e-9 and 1e9 in size"
                    ));
                }
                let sigma = key.contains("sigma") && key != "gate_sigma";
                let prior = key.contains("sigma0") || section == "initial";
                if (prior || key.ends_with("_tau_s")) && x <= 0.0 {
                    return Err(format!("{name} must be positive, got {shown}"));
                }
                if sigma && x < 0.0 {
                    return Err(format!("{name} must be 0 or positive, got {shown}"));
                }
            }
        }
    }
    Ok(())
}

/// An optional key checked by [`check`] (None stays None).
pub(super) fn check_opt(key: &str, v: Option<f64>, positive: bool) -> Result<Option<f64>, String> {
    v.map(|v| check(key, v, positive)).transpose()
}

/// A time offset in ns: finite and within ±1e9 s (a boot clock may be decades off UTC).
pub(super) fn offset_ns(key: &str, v: f64) -> Result<i64, String> {
    if v.is_finite() && v.abs() <= 1e9 {
        Ok(s_to_ns(v))
    } else {
        Err(format!("{key} must be within ±1e9 s, got {v}"))
    }
}

/// A finite value ≥ 0 (> 0 when `positive`), or a message naming `key`.
pub(super) fn check(key: &str, v: f64, positive: bool) -> Result<f64, String> {
    if v.is_finite() && (v > 0.0 || (!positive && v == 0.0)) {
        Ok(v)
    } else {
        let what = if positive {
            "positive"
        } else {
            "0 or positive"
        };
        Err(format!("{key} must be {what}, got {v}"))
    }
}
