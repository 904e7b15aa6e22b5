//! `unibidex model`: query the robot model.

use std::io::{BufRead, Write};
use std::path::PathBuf;

use anyhow::Context;
use clap::{Args, Subcommand, ValueEnum};
use nalgebra::SVector;
use serde_json::{Value, json};
use unibidex_model::{
    Data, JointKind, Model, Xarm7Options, Xarm7Tip, coriolis_matrix, fk_and_jacobian,
    gravity_torque, mass_matrix, momentum_terms, rnea,
};

/// Model subcommands.
#[derive(Debug, Subcommand)]
pub enum ModelCmd {
    /// Print joints, limits, masses and frames.
    Info(InfoArgs),
    /// Evaluate kinematics and dynamics for JSON lines `{"q":[...]}` read on stdin; with `"v"`
    /// (and optionally `"a"`, default zero) also the momentum, `C(q, v)`, `C(q, v)ᵀ v` and RNEA.
    Eval(RobotArgs),
    /// Print the model as URDF.
    Urdf(RobotArgs),
}

/// Built-in robots.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ValueEnum)]
pub enum Robot {
    /// UFACTORY xArm-7.
    Xarm7,
}

/// Which robot model to use.
#[derive(Debug, Args)]
pub struct RobotArgs {
    /// Built-in robot model (ignored when `--urdf` is given).
    #[arg(long, value_enum, default_value_t = Robot::Xarm7)]
    pub robot: Robot,
    /// Load the robot from this URDF file instead.
    #[arg(long, value_name = "FILE")]
    pub urdf: Option<PathBuf>,
    /// Tip link: any link name; for the xArm-7 also `flange` (= link7) and `tcp`.
    #[arg(long, value_name = "LINK")]
    pub tip: Option<String>,
    /// Mount the xArm Gripper as a payload on the flange (built-in xArm-7 only).
    #[arg(long)]
    pub gripper: bool,
}

/// Arguments of `unibidex model info`.
#[derive(Debug, Args)]
pub struct InfoArgs {
    #[command(flatten)]
    robot: RobotArgs,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
}

/// Runs a model subcommand.
pub fn run(cmd: ModelCmd) -> anyhow::Result<()> {
    match cmd {
        ModelCmd::Info(a) => info(&load(&a.robot)?, a.json),
        ModelCmd::Eval(a) => eval(&load(&a)?),
        ModelCmd::Urdf(a) => {
            let text = load(&a)?.to_urdf();
            write_stdout(text.as_bytes())
        }
    }
}

/// Builds the model the arguments describe.
pub fn load(args: &RobotArgs) -> anyhow::Result<Model> {
    if let Some(path) = &args.urdf {
        if args.gripper {
            anyhow::bail!("--gripper applies to the built-in xArm-7 only");
        }
        return Model::from_urdf_file(path, args.tip.as_deref())
            .with_context(|| format!("loading {}", path.display()));
    }
    match args.robot {
        Robot::Xarm7 => {
            let (tip, other) = match args.tip.as_deref() {
                None | Some("link7") | Some("flange") => (Xarm7Tip::Flange, None),
                Some("tcp") => (Xarm7Tip::Tcp, None),
                Some(name) => (Xarm7Tip::Flange, Some(name)),
            };
            let model = Model::xarm7(&Xarm7Options {
                tip,
                gripper_payload: args.gripper,
            });
            match other {
                None => Ok(model),
                Some(name) => Ok(model.with_tip(name)?),
            }
        }
    }
}

fn write_stdout(bytes: &[u8]) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_all(bytes).and_then(|()| out.flush()) {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => Ok(other?),
    }
}

fn limit_json(v: f64) -> Value {
    if v.is_finite() { json!(v) } else { Value::Null }
}

fn info_json(model: &Model) -> Value {
    let joints: Vec<Value> = model
        .joints()
        .iter()
        .zip(model.bodies())
        .map(|(j, b)| {
            json!({
                "name": j.name,
                "kind": j.kind.urdf_name(),
                "axis": [j.axis.x, j.axis.y, j.axis.z],
                "lower": limit_json(j.lower),
                "upper": limit_json(j.upper),
                "velocity": limit_json(j.velocity),
                "effort": limit_json(j.effort),
                "parent_link": j.parent_link,
                "child_link": j.child_link,
                "moved_mass": b.mass,
                "moved_com": [b.com.x, b.com.y, b.com.z],
            })
        })
        .collect();
    let frames: Vec<Value> = model
        .frames()
        .iter()
        .map(|f| {
            let t = f.offset.translation.vector;
            let r = f.offset.rotation.quaternion();
            json!({
                "name": f.name,
                "parent_joint": f.parent_joint.and_then(|j| model.joints().get(j)).map(|j| j.name.clone()),
                "offset_xyz": [t.x, t.y, t.z],
                "offset_quaternion_wxyz": [r.w, r.i, r.j, r.k],
                "mass": f.inertial.map(|i| i.mass),
            })
        })
        .collect();
    json!({
        "name": model.name(),
        "dof": model.dof(),
        "tip": model.tip_name(),
        "moving_mass": model.moving_mass(),
        "gravity": [model.gravity().x, model.gravity().y, model.gravity().z],
        "dynamics_ok": model.check_dynamics().is_ok(),
        "joints": joints,
        "frames": frames,
    })
}

fn info(model: &Model, as_json: bool) -> anyhow::Result<()> {
    if as_json {
        let mut text = serde_json::to_string_pretty(&info_json(model))?;
        text.push('\n');
        return write_stdout(text.as_bytes());
    }
    use std::fmt::Write as _;
    let mut s = String::new();
    writeln!(
        s,
        "robot {}: {} dof, tip {}",
        model.name(),
        model.dof(),
        model.tip_name()
    )?;
    writeln!(s, "moving mass {:.5} kg", model.moving_mass())?;
    if let Err(e) = model.check_dynamics() {
        writeln!(s, "warning: {e}")?;
    }
    writeln!(s, "\njoints:")?;
    writeln!(
        s,
        "  {:<16} {:<10} {:>24} {:>10} {:>10} {:>8} {:>8} {:>9}",
        "name", "kind", "axis", "lower", "upper", "vel", "effort", "body kg"
    )?;
    for (j, b) in model.joints().iter().zip(model.bodies()) {
        // Units of lower/upper, vel and effort.
        let unit = if j.kind == JointKind::Prismatic {
            "m, m/s, N"
        } else {
            "rad, rad/s, N·m"
        };
        let axis = format!("({:.3}, {:.3}, {:.3})", j.axis.x, j.axis.y, j.axis.z);
        writeln!(
            s,
            "  {:<16} {:<10} {:>24} {:>10.5} {:>10.5} {:>8.3} {:>8.3} {:>9.5}  [{unit}]",
            j.name,
            j.kind.urdf_name(),
            axis,
            j.lower,
            j.upper,
            j.velocity,
            j.effort,
            b.mass
        )?;
    }
    writeln!(s, "\nframes:")?;
    for f in model.frames() {
        let parent = f
            .parent_joint
            .and_then(|j| model.joints().get(j))
            .map(|j| j.name.as_str())
            .unwrap_or("base");
        let t = f.offset.translation.vector;
        let mass = f
            .inertial
            .map(|i| format!("{:.5} kg", i.mass))
            .unwrap_or_else(|| "-".to_string());
        writeln!(
            s,
            "  {:<24} on {:<12} at ({:.4}, {:.4}, {:.4}) m  {mass}",
            f.name, parent, t.x, t.y, t.z
        )?;
    }
    write_stdout(s.as_bytes())
}

/// Evaluation for one fixed number of joints.
trait Evaluate {
    fn evaluate(&mut self, model: &Model, s: &State) -> Value;
}

/// One input line: a configuration, optionally a velocity and an acceleration.
struct State {
    q: Vec<f64>,
    v: Option<Vec<f64>>,
    a: Option<Vec<f64>>,
}

struct Fixed<const N: usize> {
    data: Data<N>,
}

fn rows<const R: usize, const C: usize>(m: &nalgebra::SMatrix<f64, R, C>) -> Vec<Vec<f64>> {
    (0..R)
        .map(|r| (0..C).map(|c| m[(r, c)]).collect())
        .collect()
}

impl<const N: usize> Evaluate for Fixed<N> {
    fn evaluate(&mut self, model: &Model, s: &State) -> Value {
        let q = SVector::<f64, N>::from_iterator(s.q.iter().copied());
        fk_and_jacobian(model, &mut self.data, &q);
        let tip = self.data.tip;
        let jacobian = self.data.jacobian;
        let gravity = *gravity_torque(model, &mut self.data, &q);
        let mass = *mass_matrix(model, &mut self.data, &q);
        let p = tip.translation.vector;
        let mut quat = *tip.rotation.quaternion();
        if quat.w < 0.0 {
            quat = -quat;
        }
        let rot = tip.rotation.to_rotation_matrix().into_inner();
        let vec = |v: &SVector<f64, N>| v.iter().copied().collect::<Vec<f64>>();
        let mut out = json!({
            "position": [p.x, p.y, p.z],
            "quaternion_wxyz": [quat.w, quat.i, quat.j, quat.k],
            "rotation": rows(&rot),
            "jacobian": rows(&jacobian),
            "gravity": gravity.iter().copied().collect::<Vec<f64>>(),
            "mass_matrix": rows(&mass),
        });
        if let (Some(v), Some(o)) = (&s.v, out.as_object_mut()) {
            let v = SVector::<f64, N>::from_iterator(v.iter().copied());
            let a =
                s.a.as_ref()
                    .map(|a| SVector::<f64, N>::from_iterator(a.iter().copied()))
                    .unwrap_or_else(SVector::zeros);
            let tau = *rnea(model, &mut self.data, &q, &v, &a);
            let c = *coriolis_matrix(model, &mut self.data, &q, &v);
            momentum_terms(model, &mut self.data, &q, &v);
            o.insert("rnea".into(), json!(vec(&tau)));
            o.insert("coriolis".into(), json!(rows(&c)));
            o.insert("coriolis_t_v".into(), json!(vec(&self.data.coriolis_t_v)));
            o.insert("momentum".into(), json!(vec(&self.data.momentum)));
        }
        out
    }
}

macro_rules! evaluator {
    ($model:expr, $($n:literal),*) => {
        match $model.dof() {
            $($n => Box::new(Fixed::<$n> { data: Data::<$n>::new($model)? }) as Box<dyn Evaluate>,)*
            other => anyhow::bail!("`model eval` supports 1 to 12 joints, the model has {other}"),
        }
    };
}

#[cfg(test)]
fn parse_q(line: &str, dof: usize) -> Result<Vec<f64>, String> {
    parse_state(line, dof).map(|s| s.q)
}

fn parse_state(line: &str, dof: usize) -> Result<State, String> {
    let value: Value = serde_json::from_str(line).map_err(|e| format!("not JSON: {e}"))?;
    let q = match value.get("q") {
        Some(q) => joint_array("q", q, dof)?,
        None => return Err("expected an object with an array \"q\"".to_string()),
    };
    let v = value
        .get("v")
        .map(|v| joint_array("v", v, dof))
        .transpose()?;
    let a = value
        .get("a")
        .map(|a| joint_array("a", a, dof))
        .transpose()?;
    if a.is_some() && v.is_none() {
        return Err("\"a\" needs \"v\"".to_string());
    }
    Ok(State { q, v, a })
}

fn joint_array(key: &str, value: &Value, dof: usize) -> Result<Vec<f64>, String> {
    let arr = value
        .as_array()
        .ok_or_else(|| format!("expected an object with an array \"{key}\""))?;
    if arr.len() != dof {
        return Err(format!(
            "{key} has {} entries, the model has {dof} joints",
            arr.len()
        ));
    }
    arr.iter()
        .enumerate()
        .map(|(i, v)| match v.as_f64() {
            Some(x) if x.is_finite() => Ok(x),
            _ => Err(format!("{key}[{i}] is not a finite number")),
        })
        .collect()
}

fn eval(model: &Model) -> anyhow::Result<()> {
    if let Err(e) = model.check_dynamics() {
        tracing::warn!("{e}");
        eprintln!("warning: {e}");
    }
    let mut evaluator: Box<dyn Evaluate> = evaluator!(model, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12);
    let stdin = std::io::stdin().lock();
    let mut out = std::io::BufWriter::new(std::io::stdout().lock());
    for (n, line) in stdin.lines().enumerate() {
        let line = match line {
            Ok(l) => l,
            Err(e) if e.kind() == std::io::ErrorKind::InvalidData => {
                // Not UTF-8: report it for this line and go on.
                let v = json!({"error": format!("line {}: not UTF-8", n + 1), "line": n + 1});
                if emit(&mut out, &v)? {
                    return Ok(());
                }
                continue;
            }
            Err(e) => return Err(e).context("reading stdin"),
        };
        if line.trim().is_empty() {
            continue;
        }
        let v = match parse_state(&line, model.dof()) {
            Ok(s) => evaluator.evaluate(model, &s),
            Err(msg) => json!({"error": format!("line {}: {msg}", n + 1), "line": n + 1}),
        };
        if emit(&mut out, &v)? {
            return Ok(());
        }
    }
    match out.flush() {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => Ok(other?),
    }
}

/// Writes one JSON line; `Ok(true)` when the reader has gone away.
fn emit(out: &mut impl Write, v: &Value) -> anyhow::Result<bool> {
    let r = serde_json::to_writer(&mut *out, v)
        .map_err(std::io::Error::from)
        .and_then(|()| out.write_all(b"\n"))
        .and_then(|()| out.flush());
    match r {
        Ok(()) => Ok(false),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(true),
        Err(e) => Err(e.into()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parse_q_rejects_bad_lines() {
        assert!(parse_q("{\"q\":[1,2]}", 2).is_ok());
        assert!(parse_q("{\"q\":[1]}", 2).is_err());
        assert!(parse_q("{\"q\":[1,\"a\"]}", 2).is_err());
        assert!(parse_q("{\"q\":[1,NaN]}", 2).is_err());
        assert!(parse_q("[1,2]", 2).is_err());
        assert!(parse_q("{\"q\":[1e999,0]}", 2).is_err());
        assert!(parse_q("garbage", 2).is_err());
        let s = parse_state("{\"q\":[1,2],\"v\":[0,1],\"a\":[3,4]}", 2).unwrap();
        assert_eq!((s.v, s.a), (Some(vec![0.0, 1.0]), Some(vec![3.0, 4.0])));
        assert!(parse_state("{\"q\":[1,2],\"a\":[3,4]}", 2).is_err());
        assert!(parse_state("{\"q\":[1,2],\"v\":[0]}", 2).is_err());
        assert!(parse_state("{\"q\":[1,2],\"v\":[0,NaN]}", 2).is_err());
    }
}
