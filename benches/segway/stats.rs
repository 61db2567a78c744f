//! Medians and spreads of repeated timings, and the bits of JSON the report is made from.

use std::fmt::Write;
use std::time::Instant;

/// Repeated measurements of one quantity.
#[derive(Clone, Debug, Default)]
pub struct Samples(pub Vec<f64>);

impl Samples {
    pub fn push(&mut self, x: f64) {
        self.0.push(x);
    }

    fn sorted(&self) -> Vec<f64> {
        let mut v = self.0.clone();
        v.sort_by(f64::total_cmp);
        v
    }

    /// The `q`-quantile by linear interpolation between order statistics.
    pub fn quantile(&self, q: f64) -> f64 {
        let v = self.sorted();
        if v.is_empty() {
            return f64::NAN;
        }
        let at = q * (v.len() - 1) as f64;
        let (lo, hi) = (at.floor() as usize, at.ceil() as usize);
        v[lo] + (v[hi] - v[lo]) * (at - lo as f64)
    }

    pub fn median(&self) -> f64 {
        self.quantile(0.5)
    }

    /// Median with the interquartile range, as JSON.
    pub fn json(&self) -> String {
        format!(
            "{{\"median\": {}, \"q1\": {}, \"q3\": {}, \"min\": {}, \"max\": {}, \"n\": {}}}",
            num(self.median()),
            num(self.quantile(0.25)),
            num(self.quantile(0.75)),
            num(self.quantile(0.0)),
            num(self.quantile(1.0)),
            self.0.len()
        )
    }

    /// "median [q1, q3]" for the console.
    pub fn show(&self, digits: usize) -> String {
        format!(
            "{:.d$} [{:.d$}, {:.d$}]",
            self.median(),
            self.quantile(0.25),
            self.quantile(0.75),
            d = digits
        )
    }
}

/// Seconds taken by `f`.
#[inline]
pub fn seconds(f: impl FnOnce()) -> f64 {
    let start = Instant::now();
    f();
    start.elapsed().as_secs_f64()
}

/// A JSON number (non-finite values become null).
pub fn num(x: f64) -> String {
    if x.is_finite() {
        format!("{x:e}")
    } else {
        "null".into()
    }
}

/// A JSON object from `(key, already-encoded value)` pairs.
pub fn object(fields: &[(&str, String)]) -> String {
    let mut out = String::from("{");
    for (i, (k, v)) in fields.iter().enumerate() {
        let _ = write!(out, "{}\"{k}\": {v}", if i > 0 { ", " } else { "" });
    }
    out.push('}');
    out
}

/// A JSON array of already-encoded values.
pub fn array(items: impl IntoIterator<Item = String>) -> String {
    format!("[{}]", items.into_iter().collect::<Vec<_>>().join(", "))
}

/// A JSON string (the benchmark's own labels: no quotes or control characters to escape).
pub fn text(s: &str) -> String {
    format!("\"{s}\"")
}
