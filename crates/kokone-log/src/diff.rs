//! Comparing two recordings channel by channel and message by message.
//!
//! Messages of a channel are compared in order, as JSON: same keys, same strings and integers,
//! floats within a tolerance. Log times and fields that carry a wall clock (`timestamp`,
//! `port_time_s`) are ignored, and so is the session metadata (command line, paths).

use serde::Serialize;
use serde_json::Value;

use crate::reader::Recording;

/// JSON keys that carry a clock, not content.
pub const CLOCK_FIELDS: [&str; 2] = ["timestamp", "port_time_s"];

/// The first difference on a channel.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Divergence {
    /// Index of the message within its channel (0-based).
    pub index: usize,
    /// JSON pointer of the first differing value (empty: a message exists on one side only).
    pub path: String,
    /// The value in A (`null` if absent).
    pub a: Value,
    /// The value in B.
    pub b: Value,
    /// The whole message in A, for context.
    pub a_message: Value,
    /// The whole message in B.
    pub b_message: Value,
}

/// One channel's comparison.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ChannelDiff {
    /// The topic.
    pub topic: String,
    /// Messages in A.
    pub a_messages: usize,
    /// Messages in B.
    pub b_messages: usize,
    /// Messages that differ (beyond the tolerance), counting missing ones.
    pub differing: usize,
    /// The first difference.
    pub first: Option<Divergence>,
}

/// Two recordings compared.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DiffReport {
    /// Every channel of either recording, in topic order.
    pub channels: Vec<ChannelDiff>,
    /// The tolerance used for floats.
    pub tolerance: f64,
}

impl DiffReport {
    /// Whether the recordings are equal.
    pub fn equal(&self) -> bool {
        self.channels.iter().all(|c| c.differing == 0)
    }
}

/// Compares recordings `a` and `b`.
pub fn diff(a: &Recording, b: &Recording, tolerance: f64) -> DiffReport {
    let mut topics: Vec<String> = a.channels.values().chain(b.channels.values()).map(|c| c.0.clone()).collect();
    topics.sort();
    topics.dedup();
    let channels = topics
        .into_iter()
        .map(|topic| {
            let ma: Vec<Value> =
                a.messages.iter().filter(|m| m.topic == topic).map(|m| m.json().unwrap_or(Value::Null)).collect();
            let mb: Vec<Value> =
                b.messages.iter().filter(|m| m.topic == topic).map(|m| m.json().unwrap_or(Value::Null)).collect();
            let mut differing = 0;
            let mut first = None;
            for i in 0..ma.len().max(mb.len()) {
                let (x, y) = (ma.get(i), mb.get(i));
                let found = match (x, y) {
                    (Some(x), Some(y)) => first_difference(x, y, "", tolerance),
                    _ => Some((String::new(), x.cloned().unwrap_or(Value::Null), y.cloned().unwrap_or(Value::Null))),
                };
                if let Some((path, va, vb)) = found {
                    differing += 1;
                    if first.is_none() {
                        first = Some(Divergence {
                            index: i,
                            path,
                            a: va,
                            b: vb,
                            a_message: x.cloned().unwrap_or(Value::Null),
                            b_message: y.cloned().unwrap_or(Value::Null),
                        });
                    }
                }
            }
            ChannelDiff { topic, a_messages: ma.len(), b_messages: mb.len(), differing, first }
        })
        .collect();
    DiffReport { channels, tolerance }
}

/// The first place where `a` and `b` differ: (JSON pointer, value in a, value in b).
pub fn first_difference(a: &Value, b: &Value, path: &str, tolerance: f64) -> Option<(String, Value, Value)> {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            for k in keys {
                if CLOCK_FIELDS.contains(&k.as_str()) {
                    continue;
                }
                let p = format!("{path}/{k}");
                match (x.get(k), y.get(k)) {
                    (Some(u), Some(v)) => {
                        if let Some(d) = first_difference(u, v, &p, tolerance) {
                            return Some(d);
                        }
                    }
                    (u, v) => return Some((p, u.cloned().unwrap_or(Value::Null), v.cloned().unwrap_or(Value::Null))),
                }
            }
            None
        }
        (Value::Array(x), Value::Array(y)) => {
            for i in 0..x.len().max(y.len()) {
                let p = format!("{path}/{i}");
                match (x.get(i), y.get(i)) {
                    (Some(u), Some(v)) => {
                        if let Some(d) = first_difference(u, v, &p, tolerance) {
                            return Some(d);
                        }
                    }
                    (u, v) => return Some((p, u.cloned().unwrap_or(Value::Null), v.cloned().unwrap_or(Value::Null))),
                }
            }
            None
        }
        (Value::Number(x), Value::Number(y)) => {
            let same = match (x.as_i64(), y.as_i64(), x.as_u64(), y.as_u64()) {
                (Some(i), Some(j), _, _) => i == j,
                (_, _, Some(i), Some(j)) => i == j,
                _ => {
                    let (u, v) = (x.as_f64().unwrap_or(f64::NAN), y.as_f64().unwrap_or(f64::NAN));
                    u == v || (u - v).abs() <= tolerance
                }
            };
            (!same).then(|| (path.to_string(), a.clone(), b.clone()))
        }
        _ => (a != b).then(|| (path.to_string(), a.clone(), b.clone())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    #[test]
    fn floats_within_tolerance_and_clock_fields_are_equal() {
        let a = json!({"x": 1.0, "timestamp": {"sec": 1}, "v": [1, 2.5]});
        let b = json!({"x": 1.0 + 1e-12, "timestamp": {"sec": 9}, "v": [1, 2.5]});
        assert_eq!(first_difference(&a, &b, "", 1e-9), None);
        assert_eq!(first_difference(&a, &b, "", 0.0), Some(("/x".into(), json!(1.0), json!(1.0 + 1e-12))));
    }

    #[test]
    fn the_first_divergence_is_named_by_its_path() {
        let a = json!({"servos": [{"pulse": 1500}, {"pulse": 1600}]});
        let b = json!({"servos": [{"pulse": 1500}, {"pulse": 1601}]});
        assert_eq!(first_difference(&a, &b, "", 1e-9), Some(("/servos/1/pulse".into(), json!(1600), json!(1601))));
        let c = json!({"servos": [{"pulse": 1500}]});
        assert_eq!(first_difference(&a, &c, "", 1e-9).unwrap().0, "/servos/1");
        assert_eq!(first_difference(&json!("a"), &json!("b"), "", 1.0).unwrap().0, "");
    }
}
