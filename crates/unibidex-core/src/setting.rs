//! Valid ranges of numeric settings, and the error a value outside its range gives.
//!
//! Every numeric setting of the config file states the range it accepts; a value outside it (a
//! NaN and an infinity are outside every range) is refused with the setting's full dotted key, the
//! value and the range in one line, e.g.
//! `pipeline.safety.max_tool_speed_m_s = NaN is out of range: must be within (0, 10] m/s`.

/// An interval of valid values. A valid value is always finite, whatever the bounds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    /// Lower bound (`-inf` for none).
    pub min: f64,
    /// Whether the lower bound itself is valid.
    pub min_inclusive: bool,
    /// Upper bound (`inf` for none).
    pub max: f64,
    /// Whether the upper bound itself is valid.
    pub max_inclusive: bool,
    /// Unit shown after the range (may be empty).
    pub unit: &'static str,
}

impl Range {
    /// `[min, max]`.
    pub const fn closed(min: f64, max: f64) -> Self {
        Self {
            min,
            min_inclusive: true,
            max,
            max_inclusive: true,
            unit: "",
        }
    }

    /// `(min, max]`.
    pub const fn open_closed(min: f64, max: f64) -> Self {
        Self {
            min,
            min_inclusive: false,
            max,
            max_inclusive: true,
            unit: "",
        }
    }

    /// Any finite value.
    pub const fn finite() -> Self {
        Self::closed(f64::NEG_INFINITY, f64::INFINITY)
    }

    /// The same range with a unit shown after it.
    pub const fn unit(mut self, unit: &'static str) -> Self {
        self.unit = unit;
        self
    }

    /// Whether `v` is in the range (never for a NaN or an infinity).
    pub fn contains(&self, v: f64) -> bool {
        v.is_finite()
            && (v > self.min || (self.min_inclusive && v == self.min))
            && (v < self.max || (self.max_inclusive && v == self.max))
    }
}

impl std::fmt::Display for Range {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let lo = self.min.is_finite();
        let hi = self.max.is_finite();
        match (lo, hi) {
            (true, true) => write!(
                f,
                "within {}{}, {}{}",
                if self.min_inclusive { '[' } else { '(' },
                self.min,
                self.max,
                if self.max_inclusive { ']' } else { ')' },
            )?,
            (true, false) => write!(
                f,
                "a finite number {} {}",
                if self.min_inclusive { "≥" } else { ">" },
                self.min
            )?,
            (false, true) => write!(
                f,
                "a finite number {} {}",
                if self.max_inclusive { "≤" } else { "<" },
                self.max
            )?,
            (false, false) => f.write_str("a finite number")?,
        }
        if !self.unit.is_empty() {
            write!(f, " {}", self.unit)?;
        }
        Ok(())
    }
}

/// A setting whose value is not valid.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InvalidSetting {
    /// The value is outside the setting's range.
    #[error("{key} = {value} is out of range: must be {range}")]
    Range {
        /// Full dotted key, e.g. `pipeline.safety.max_tool_speed_m_s`.
        key: String,
        /// The value given.
        value: f64,
        /// The valid range.
        range: Range,
    },
    /// The value breaks a rule that involves another setting or the robot.
    #[error("{key} = {value}: {rule}")]
    Rule {
        /// Full dotted key.
        key: String,
        /// The value given.
        value: f64,
        /// What it must satisfy.
        rule: String,
    },
}

impl InvalidSetting {
    /// The setting's key.
    pub fn key(&self) -> &str {
        match self {
            InvalidSetting::Range { key, .. } | InvalidSetting::Rule { key, .. } => key,
        }
    }

    /// The same error with `table.` put in front of the key (validation of a nested table
    /// reports keys relative to it; the caller names the table).
    pub fn within(mut self, table: &str) -> Self {
        let key = match &mut self {
            InvalidSetting::Range { key, .. } | InvalidSetting::Rule { key, .. } => key,
        };
        *key = if key.starts_with('[') {
            format!("{table}{key}")
        } else {
            format!("{table}.{key}")
        };
        self
    }
}

/// Checks that `value` lies in `range`.
pub fn check(key: &str, value: f64, range: Range) -> Result<(), InvalidSetting> {
    if range.contains(value) {
        Ok(())
    } else {
        Err(InvalidSetting::Range {
            key: key.to_string(),
            value,
            range,
        })
    }
}

/// Checks every element of an array setting; the key of an element is `key[i]`.
pub fn check_each(key: &str, values: &[f64], range: Range) -> Result<(), InvalidSetting> {
    for (i, v) in values.iter().enumerate() {
        if !range.contains(*v) {
            return Err(InvalidSetting::Range {
                key: format!("{key}[{i}]"),
                value: *v,
                range,
            });
        }
    }
    Ok(())
}

/// A rule violation for `key`.
pub fn rule(key: &str, value: f64, rule: impl Into<String>) -> InvalidSetting {
    InvalidSetting::Rule {
        key: key.to_string(),
        value,
        rule: rule.into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ranges_refuse_nan_and_infinities_and_say_so_in_one_line() {
        let r = Range::open_closed(0.0, 10.0).unit("m/s");
        assert!(r.contains(1.0) && r.contains(10.0));
        assert!(!r.contains(0.0) && !r.contains(f64::NAN) && !r.contains(10.5));
        let e = check("max_tool_speed_m_s", f64::NAN, r)
            .unwrap_err()
            .within("safety")
            .within("pipeline");
        assert_eq!(
            e.to_string(),
            "pipeline.safety.max_tool_speed_m_s = NaN is out of range: must be within (0, 10] m/s"
        );
        let open = Range::closed(0.0, f64::INFINITY);
        assert!(!open.contains(f64::INFINITY));
        assert_eq!(open.to_string(), "a finite number ≥ 0");
        let e = check_each("kp", &[1.0, -1.0], open)
            .unwrap_err()
            .within("servo");
        assert_eq!(e.key(), "servo.kp[1]");
    }
}
