//! Numeric command-line flags with a stated range, the flag combinations that cannot mean what
//! they say, and errors in one line for the user. (The config file's own validation is
//! `unibidex_station::validate`.)

use anyhow::bail;
use unibidex_core::setting::Range;
use unibidex_pipeline::ControllerKind;

/// A clap value parser for a floating-point flag with a stated range: the message names the
/// value and the range (`NaN is out of range: must be within (0, 10000] Hz`).
pub fn f64_in(
    range: Range,
) -> impl Fn(&str) -> Result<f64, String> + Clone + Send + Sync + 'static {
    move |s: &str| {
        let v: f64 = s
            .trim()
            .parse()
            .map_err(|_| format!("`{s}` is not a number: must be {range}"))?;
        if range.contains(v) {
            Ok(v)
        } else {
            Err(format!("{v} is out of range: must be {range}"))
        }
    }
}

/// A clap value parser for an integer flag within `[min, max]`.
pub fn int_in<T>(
    min: u64,
    max: u64,
    unit: &'static str,
) -> impl Fn(&str) -> Result<T, String> + Clone + Send + Sync + 'static
where
    T: TryFrom<u64>,
{
    move |s: &str| {
        let range = || {
            let u = if unit.is_empty() {
                String::new()
            } else {
                format!(" {unit}")
            };
            format!("must be a whole number within [{min}, {max}]{u}")
        };
        let v: u64 = s
            .trim()
            .parse()
            .map_err(|_| format!("`{s}` is not a whole number: {}", range()))?;
        if v < min || v > max {
            return Err(format!("{v} is out of range: {}", range()));
        }
        T::try_from(v).map_err(|_| format!("{v} is out of range: {}", range()))
    }
}

/// Refuses flag combinations that cannot mean what they say: `naive-lf` (a leader-joint copy)
/// with VR input, and `--modality` (the scripted operator's) with any other input, whose
/// modality is the device's own.
pub fn check_input_combination(
    input: &unibidex_station::InputSpec,
    controller: ControllerKind,
    modality: Option<super::sim::ModalityArg>,
) -> anyhow::Result<()> {
    use super::sim::ModalityArg;
    use unibidex_station::InputSpec;
    let name = match input {
        InputSpec::Scripted => None,
        InputSpec::Replay(_) => Some("a replayed log takes its modality from the log"),
        InputSpec::Vr => Some("VR input is always vr"),
        InputSpec::Leader(_) => Some("leader input is always lf"),
    };
    if let (Some(why), Some(m)) = (name, modality) {
        let m = match m {
            ModalityArg::Vr => "vr",
            ModalityArg::Lf => "lf",
        };
        bail!("--modality {m} only applies to the scripted operator ({why}): leave it out");
    }
    let vr = match input {
        InputSpec::Vr => true,
        InputSpec::Scripted => matches!(modality, Some(ModalityArg::Vr)),
        _ => false,
    };
    if vr && controller == ControllerKind::NaiveLf {
        bail!(
            "the naive-lf controller copies leader-arm joints, which VR input does not have: use \
             --controller unibidex or naive-vr, or leader-arm input"
        );
    }
    Ok(())
}

/// [`f64_in`] for a single-precision flag.
pub fn f32_in(
    range: Range,
) -> impl Fn(&str) -> Result<f32, String> + Clone + Send + Sync + 'static {
    let p = f64_in(range);
    move |s: &str| p(s).map(|v| v as f32)
}

/// An error and its causes in one line, `what: why: …`, for the user: a cause whose text the
/// line already holds is left out (many errors repeat their source's message, which would print
/// an OS error twice), and line breaks are folded.
pub fn error_line(e: &anyhow::Error) -> String {
    let mut line = String::new();
    for cause in e.chain() {
        let text = cause
            .to_string()
            .lines()
            .map(str::trim)
            .filter(|l| !l.is_empty())
            .collect::<Vec<_>>()
            .join(" ");
        if text.is_empty() || line.contains(&text) {
            continue;
        }
        if !line.is_empty() {
            line.push_str(": ");
        }
        line.push_str(&text);
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn flag_parsers_refuse_nan_and_out_of_range_values() {
        let p = f64_in(Range::open_closed(0.0, 10.0).unit("Hz"));
        assert_eq!(p("5"), Ok(5.0));
        assert!(p("nan").unwrap_err().contains("must be within (0, 10] Hz"));
        assert!(p("x").unwrap_err().contains("not a number"));
        let n = int_in::<u32>(1, 100, "");
        assert_eq!(n("7"), Ok(7));
        assert!(n("0").unwrap_err().contains("[1, 100]"));
        assert!(n("-1").unwrap_err().contains("not a whole number"));
    }
}
