//! Comparing two recordings channel by channel and message by message.
//!
//! Messages of a channel are compared in order, as JSON: same keys, same strings and integers,
//! floats within a tolerance; a payload that is not JSON is compared byte for byte. Log times and fields that carry a wall clock (`timestamp`,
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
    /// Messages (of either side) whose payload is not valid JSON: compared byte for byte.
    pub not_json: usize,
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

    /// The report as text: a line per channel and its first divergence, `a` and `b` naming the
    /// recordings.
    pub fn text(&self, a: &str, b: &str) -> String {
        let differing = self.channels.iter().filter(|c| c.differing > 0).count();
        let verdict = if self.equal() { "equal" } else { "DIFFERENT" };
        let mut text = format!(
            "{a} vs {b}: {verdict} ({} channels, {differing} differ; floats within {})\n",
            self.channels.len(),
            self.tolerance
        );
        for c in &self.channels {
            let state = if c.differing == 0 { "equal".to_string() } else { format!("{} differ", c.differing) };
            text += &format!("  {:<22} {:>7} vs {:<7} {state}\n", c.topic, c.a_messages, c.b_messages);
            if c.not_json > 0 {
                text += &format!("    {} payloads are not JSON: compared byte for byte\n", c.not_json);
            }
            if let Some(d) = &c.first {
                text += &format!("    first divergence: message {} at {:?}: {} vs {}\n", d.index, d.path, d.a, d.b);
                text += &format!("      a: {}\n      b: {}\n", shorten(&d.a_message), shorten(&d.b_message));
            }
        }
        text
    }
}

/// A JSON value in at most 240 characters.
fn shorten(v: &Value) -> String {
    let s = v.to_string();
    match s.char_indices().nth(240) {
        Some((i, _)) => format!("{}…", &s[..i]),
        None => s,
    }
}

/// A message's payload: JSON, or the raw bytes of one that does not parse.
enum Payload<'a> {
    Json(Value),
    Raw(&'a [u8]),
}

impl Payload<'_> {
    /// The payload for a report: its JSON, or a string saying it is not JSON.
    fn shown(&self) -> Value {
        match self {
            Payload::Json(v) => v.clone(),
            Payload::Raw(b) => {
                let text = String::from_utf8_lossy(&b[..b.len().min(120)]).into_owned();
                Value::String(format!("<not JSON, {} bytes: {text:?}>", b.len()))
            }
        }
    }
}

fn payloads<'a>(rec: &'a Recording, topic: &str) -> Vec<Payload<'a>> {
    rec.messages
        .iter()
        .filter(|m| m.topic == topic)
        .map(|m| serde_json::from_slice(&m.data).map_or(Payload::Raw(&m.data), Payload::Json))
        .collect()
}

/// Compares recordings `a` and `b`. Payloads that are not valid JSON are compared byte for
/// byte (and counted in [`ChannelDiff::not_json`]).
pub fn diff(a: &Recording, b: &Recording, tolerance: f64) -> DiffReport {
    let mut topics: Vec<String> = a.channels.values().chain(b.channels.values()).map(|c| c.topic.clone()).collect();
    topics.sort();
    topics.dedup();
    let channels = topics
        .into_iter()
        .map(|topic| {
            let ma = payloads(a, &topic);
            let mb = payloads(b, &topic);
            let not_json = ma.iter().chain(&mb).filter(|p| matches!(p, Payload::Raw(_))).count();
            let mut differing = 0;
            let mut first = None;
            for i in 0..ma.len().max(mb.len()) {
                let (x, y) = (ma.get(i), mb.get(i));
                let found = match (x, y) {
                    (Some(Payload::Json(x)), Some(Payload::Json(y))) => first_difference(x, y, "", tolerance),
                    (Some(Payload::Raw(x)), Some(Payload::Raw(y))) if x == y => None,
                    _ => Some((
                        String::new(),
                        x.map_or(Value::Null, Payload::shown),
                        y.map_or(Value::Null, Payload::shown),
                    )),
                };
                if let Some((path, va, vb)) = found {
                    differing += 1;
                    if first.is_none() {
                        first = Some(Divergence {
                            index: i,
                            path,
                            a: va,
                            b: vb,
                            a_message: x.map_or(Value::Null, Payload::shown),
                            b_message: y.map_or(Value::Null, Payload::shown),
                        });
                    }
                }
            }
            ChannelDiff { topic, a_messages: ma.len(), b_messages: mb.len(), differing, not_json, first }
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

#[cfg(test)]
mod raw_tests {
    use super::*;
    use crate::reader::{ChannelInfo, RecordedMessage};

    fn recording(payloads: &[&[u8]]) -> Recording {
        let mut rec = Recording::default();
        rec.channels
            .insert(1, ChannelInfo { topic: "/x".into(), schema_name: String::new(), message_encoding: "json".into() });
        for (i, p) in payloads.iter().enumerate() {
            rec.messages.push(RecordedMessage {
                topic: "/x".into(),
                schema_name: String::new(),
                sequence: i as u32,
                log_time_ns: 0,
                data: p.to_vec(),
            });
        }
        rec
    }

    #[test]
    fn payloads_that_are_not_json_are_compared_byte_for_byte() {
        let a = recording(&[b"{\"a\":1}", b"{not json"]);
        let same = diff(&a, &recording(&[b"{\"a\":1}", b"{not json"]), 1e-9);
        assert!(same.equal());
        assert_eq!(same.channels[0].not_json, 2);
        let other = diff(&a, &recording(&[b"{\"a\":1}", b"{not jsoN"]), 1e-9);
        assert!(!other.equal(), "two different broken payloads are not equal");
        let d = other.channels[0].first.as_ref().unwrap();
        assert_eq!(d.index, 1);
        assert!(d.a.as_str().unwrap().contains("not JSON"), "{d:?}");
        let half = diff(&a, &recording(&[b"{\"a\":1}", b"null"]), 1e-9);
        assert!(!half.equal(), "a broken payload is not equal to null");
    }
}
