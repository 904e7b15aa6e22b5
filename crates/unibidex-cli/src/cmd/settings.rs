//! Validation of the config file as a whole and of numeric command-line flags.
//!
//! Every numeric setting has a stated range (documented on its field and in `config/sim.toml`);
//! [`FileConfig::validate`] runs the library crates' own checks with the full dotted key of each
//! table, and the checks that only make sense for the file as a whole (keys that another key or a
//! flag sets, the Q_ref joints against the follower's joint limits). It is called where the
//! config is resolved ([`FileConfig::load`]), before anything moves.

use super::common::FileConfig;
use anyhow::{Context, bail};
use unibidex_core::setting::{Range, check};
use unibidex_core::{Arm, InvalidSetting};
use unibidex_pipeline::ControllerKind;

/// Valid range of `engage_threshold_rad`.
pub const ENGAGE_THRESHOLD_RAD: Range = Range::open_closed(0.0, std::f64::consts::PI).unit("rad");

impl FileConfig {
    /// Checks every numeric setting of the file against its stated range. The error is one line
    /// with the full dotted key, the value and the range, e.g.
    /// `pipeline.safety.max_tool_speed_m_s = NaN is out of range: must be within (0, 10] m/s`.
    pub fn validate(&self) -> anyhow::Result<()> {
        let within = |t: &'static str| move |e: InvalidSetting| e.within(t);
        self.pipeline.validate().map_err(within("pipeline"))?;
        self.cell.validate().map_err(within("cell"))?;
        self.sim.validate().map_err(within("sim"))?;
        self.scripted.validate().map_err(within("scripted"))?;
        check(
            "engage_threshold_rad",
            self.engage_threshold_rad,
            ENGAGE_THRESHOLD_RAD,
        )?;
        self.leader_haptics.validate()?;
        self.check_vr()?;
        self.vr.validate().map_err(anyhow::Error::msg)?;
        check(
            "pedal.debounce_ms",
            self.pedal.debounce_ms as f64,
            Range::closed(0.0, 10_000.0).unit("ms"),
        )?;
        self.check_pedal_keys()?;
        // Keys that another key sets: refused rather than silently replaced.
        let defaults = unibidex_sim::SimConfig::default();
        if self.sim.mounts != defaults.mounts {
            bail!(
                "sim.mounts is not used: the arm bases are set in [cell] (left_base_xyz, \
                 left_base_yaw_deg, right_base_xyz, right_base_yaw_deg)"
            );
        }
        if self.sim.gripper.enabled != self.gripper {
            bail!(
                "sim.gripper.enabled = {} disagrees with gripper = {}: set the top-level \
                 `gripper` key only",
                self.sim.gripper.enabled,
                self.gripper
            );
        }
        // The start configuration and the Q_ref joints against the follower's joint limits.
        let model = self.follower_model();
        let joints = model.joints();
        for arm in Arm::BOTH {
            let q = &self.sim.home[arm];
            for (i, j) in joints.iter().enumerate().take(q.len()) {
                check(
                    &format!("sim.home.{}[{i}]", arm.name()),
                    q[i],
                    Range::closed(j.lower, j.upper).unit("rad"),
                )?;
            }
        }
        let qref = self.qref_set()?;
        let limits = unibidex_pipeline::pipeline::arm_limits(&model, 1.0)?;
        let file = match &self.qref {
            Some(p) => format!("the Q_ref file {}", p.display()),
            None => "the shipped Q_ref set".to_string(),
        };
        qref.check_limits(&limits)
            .with_context(|| format!("in {file}"))?;
        Ok(())
    }

    /// Each pedal key has one action: a key listed under two of `toggle`, `discard` and `next`
    /// would do whichever the recorder happens to check first.
    fn check_pedal_keys(&self) -> anyhow::Result<()> {
        let p = &self.pedal;
        let roles = [
            ("toggle", &p.toggle),
            ("discard", &p.discard),
            ("next", &p.next),
        ];
        for (i, (a, keys_a)) in roles.iter().enumerate() {
            for (b, keys_b) in &roles[i + 1..] {
                if let Some(k) = keys_a.iter().find(|k| keys_b.contains(k)) {
                    bail!(
                        "pedal.{a} and pedal.{b} both list {}: give each pedal key one action",
                        k.name()
                    );
                }
            }
        }
        Ok(())
    }

    /// The `[vr]` settings the server does not check itself.
    fn check_vr(&self) -> Result<(), InvalidSetting> {
        check(
            "vr.stale_ms",
            self.vr.stale_ms as f64,
            Range::closed(1.0, 10_000.0).unit("ms"),
        )?;
        let c = &self.vr.controls;
        let unit = Range::closed(0.0, 1.0);
        check(
            "vr.controls.engage_threshold",
            f64::from(c.engage_threshold),
            unit,
        )?;
        check(
            "vr.controls.release_threshold",
            f64::from(c.release_threshold),
            unit,
        )?;
        check(
            "vr.controls.trigger_deadzone",
            f64::from(c.trigger_deadzone),
            unit,
        )
    }

    /// The control law: the `--controller` flag if given, else the file's
    /// `pipeline.controller` (default `unibidex`).
    pub fn controller(&self, flag: Option<ControllerKind>) -> ControllerKind {
        flag.unwrap_or(self.pipeline.controller)
    }

    /// The random seed: the `--seed` flag if given, else the file's `sim.seed` (default 0).
    pub fn seed(&self, flag: Option<u64>) -> u64 {
        flag.unwrap_or(self.sim.seed)
    }
}

impl super::common::ScriptedSettings {
    /// Checks the rates and the noise against the scripted operator's stated ranges.
    pub fn validate(&self) -> Result<(), InvalidSetting> {
        use unibidex_runtime::scripted::{NOISE_M_RANGE, RATE_HZ_RANGE};
        check("vr_rate_hz", self.vr_rate_hz, RATE_HZ_RANGE)?;
        check("lf_rate_hz", self.lf_rate_hz, RATE_HZ_RANGE)?;
        check("noise_m", self.noise_m, NOISE_M_RANGE)
    }
}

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

/// A TOML parse error in one line: `line L, column C: what` (the parser's own text spans
/// several lines, with a drawing of the place).
/// Parses a TOML document into `T`; the error is one line with the line and column and, for a
/// key or value the document's types refuse, the full dotted key
/// (`line 2, column 1: pipeline.safety.max_tool_speed_mps: unknown field …`).
pub fn parse_toml<T: serde::de::DeserializeOwned>(text: &str) -> Result<T, String> {
    let de = toml::Deserializer::parse(text).map_err(|e| toml_error(text, &e))?;
    serde_path_to_error::deserialize(de).map_err(|e| {
        let path = e.path().to_string();
        let inner = e.into_inner();
        let line = toml_error(text, &inner);
        // `.` is the document itself: nothing to add.
        if path.is_empty() || path == "." {
            return line;
        }
        match line.split_once(": ") {
            Some((at, what)) if at.starts_with("line ") => format!("{at}: {path}: {what}"),
            _ => format!("{path}: {line}"),
        }
    })
}

/// One line for a TOML error: where (line and column, from the error's span) and what.
pub fn toml_error(text: &str, e: &toml::de::Error) -> String {
    let what = e.message().trim().replace('\n', " ");
    match e.span() {
        Some(span) => {
            let before = text.get(..span.start).unwrap_or(text);
            let line = before.matches('\n').count() + 1;
            let column = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
            format!("line {line}, column {column}: {what}")
        }
        None => what,
    }
}

/// Refuses flag combinations that cannot mean what they say: `naive-lf` (a leader-joint copy)
/// with VR input, and `--modality` (the scripted operator's) with any other input, whose
/// modality is the device's own.
pub fn check_input_combination(
    input: &super::common::InputSpec,
    controller: ControllerKind,
    modality: Option<super::sim::ModalityArg>,
) -> anyhow::Result<()> {
    use super::common::InputSpec;
    use super::sim::ModalityArg;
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

/// Refuses the same device for both arms (`--left-ip A --right-ip A`, `leader:P,P`).
pub fn check_distinct(what: &str, left: &str, right: &str) -> anyhow::Result<()> {
    if left == right {
        bail!("both arms are given the same {what} ({left}): each arm needs its own");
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
    fn the_default_config_is_valid() {
        FileConfig::default().validate().expect("defaults");
    }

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
