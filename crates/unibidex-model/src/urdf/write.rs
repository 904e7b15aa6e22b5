//! [`Model`] → URDF text.

use std::fmt::Write;

use crate::model::{JointKind, Model};

/// Shortest text that reads back as the same `f64`.
fn num(v: f64) -> String {
    format!("{v:?}")
}

fn vec3(v: &nalgebra::Vector3<f64>) -> String {
    format!("{} {} {}", num(v.x), num(v.y), num(v.z))
}

fn escape(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// Writes the model's links (with their own inertials) and joints as URDF.
pub(crate) fn write(model: &Model) -> String {
    let mut out = String::new();
    // Writing into a String cannot fail.
    let _ = writeln!(out, "<?xml version=\"1.0\"?>");
    let _ = writeln!(out, "<robot name=\"{}\">", escape(model.name()));
    // The model's tip, so that loading the file back without naming one gives the same model
    // (other URDF readers ignore the element).
    let _ = writeln!(
        out,
        "  <unibidex_default_tip link=\"{}\"/>",
        escape(model.tip_name())
    );
    for frame in model.frames() {
        let _ = writeln!(out, "  <link name=\"{}\">", escape(&frame.name));
        if let Some(i) = &frame.inertial {
            let t = &i.inertia;
            let _ = writeln!(out, "    <inertial>");
            let _ = writeln!(
                out,
                "      <origin xyz=\"{}\" rpy=\"0 0 0\"/>",
                vec3(&i.com)
            );
            let _ = writeln!(out, "      <mass value=\"{}\"/>", num(i.mass));
            let _ = writeln!(
                out,
                "      <inertia ixx=\"{}\" ixy=\"{}\" ixz=\"{}\" iyy=\"{}\" iyz=\"{}\" izz=\"{}\"/>",
                num(t[(0, 0)]),
                num(t[(0, 1)]),
                num(t[(0, 2)]),
                num(t[(1, 1)]),
                num(t[(1, 2)]),
                num(t[(2, 2)])
            );
            let _ = writeln!(out, "    </inertial>");
        }
        let _ = writeln!(out, "  </link>");
    }
    for frame in model.frames() {
        let (Some(parent), Some(joint_name)) = (frame.parent_link, frame.joint_name.as_ref())
        else {
            continue;
        };
        let parent_name = model
            .frames()
            .get(parent)
            .map(|f| f.name.as_str())
            .unwrap_or("");
        let joint = frame.movable.and_then(|j| model.joints().get(j));
        let kind = joint.map(|j| j.kind.urdf_name()).unwrap_or("fixed");
        let _ = writeln!(
            out,
            "  <joint name=\"{}\" type=\"{}\">",
            escape(joint_name),
            kind
        );
        let _ = writeln!(out, "    <parent link=\"{}\"/>", escape(parent_name));
        let _ = writeln!(out, "    <child link=\"{}\"/>", escape(&frame.name));
        let _ = writeln!(
            out,
            "    <origin xyz=\"{}\" rpy=\"{}\"/>",
            vec3(&frame.origin_xyz),
            vec3(&frame.origin_rpy)
        );
        if let Some(j) = joint {
            let _ = writeln!(out, "    <axis xyz=\"{}\"/>", vec3(&j.axis));
            let mut limit = String::new();
            if j.kind != JointKind::Continuous {
                let _ = write!(
                    limit,
                    " lower=\"{}\" upper=\"{}\"",
                    num(j.lower),
                    num(j.upper)
                );
            }
            if j.effort.is_finite() {
                let _ = write!(limit, " effort=\"{}\"", num(j.effort));
            }
            if j.velocity.is_finite() {
                let _ = write!(limit, " velocity=\"{}\"", num(j.velocity));
            }
            if !limit.is_empty() {
                let _ = writeln!(out, "    <limit{limit}/>");
            }
        }
        let _ = writeln!(out, "  </joint>");
    }
    let _ = writeln!(out, "</robot>");
    out
}
