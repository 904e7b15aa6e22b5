//! The state message a viewer receives: one JSON object per update, written by hand into a
//! reused buffer (numbers rounded to what the page can show; non-finite numbers as `null`).
//!
//! ```json
//! {"seq":12,"tick":3000,"t":12.0,"viewers":2,"ended":false,"watchdog":false,"trips":0,
//!  "inter_arm_m":0.41,"recording":false,"qref":3,
//!  "arms":[{"q":[7 rad],"gripper":0.8,"tool":[x,y,z,qx,qy,qz,qw],"target":[…],"engaged":true,
//!           "err_m":0.0012,"err_rad":0.004,"hits":[0,0,0],"pull":0.42,"force":[fx,fy,fz]},
//!          {…right…}],
//!  "poses":[x,y,z,qx,qy,qz,qw, …one per scene body…]}
//! ```
//!
//! `qref` is the nearest Q_ref pair's index into the scene's `qref` ghosts (`null`: none);
//! `pull` the joint-space distance to that pair's arm, rad; `force` the estimated external force
//! at the tool, world frame, N (`null` without a robot model).

use crate::slot::Snapshot;
use std::fmt::Write;
use unibidex_core::Arm;

fn num(out: &mut String, v: f64, decimals: usize) {
    if v.is_finite() {
        let _ = write!(out, "{v:.decimals$}");
    } else {
        out.push_str("null");
    }
}

fn list(out: &mut String, vs: impl IntoIterator<Item = f64>, decimals: usize) {
    out.push('[');
    for (i, v) in vs.into_iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        num(out, v, decimals);
    }
    out.push(']');
}

/// Writes the message for `s` into `out` (cleared first).
pub fn encode(s: &Snapshot, viewers: usize, ended: bool, out: &mut String) {
    out.clear();
    let _ = write!(out, "{{\"seq\":{},\"tick\":{},\"t\":", s.seq, s.tick);
    num(out, s.stamp_ns as f64 * 1e-9, 3);
    let _ = write!(
        out,
        ",\"viewers\":{viewers},\"ended\":{ended},\"watchdog\":{},\"trips\":{},\"inter_arm_m\":",
        s.watchdog, s.watchdog_trips
    );
    num(out, s.inter_arm_distance_m, 4);
    let _ = write!(out, ",\"recording\":{},\"qref\":", s.recording);
    match s.qref_index {
        Some(k) => {
            let _ = write!(out, "{k}");
        }
        None => out.push_str("null"),
    }
    out.push_str(",\"arms\":[");
    for (i, arm) in Arm::BOTH.into_iter().enumerate() {
        let a = &s.arms[arm];
        if i > 0 {
            out.push(',');
        }
        out.push_str("{\"q\":");
        list(out, a.q, 4);
        out.push_str(",\"gripper\":");
        num(out, a.gripper, 3);
        out.push_str(",\"tool\":");
        list(out, a.tool.map(f64::from), 4);
        out.push_str(",\"target\":");
        list(out, a.target.map(f64::from), 4);
        let _ = write!(out, ",\"engaged\":{},\"err_m\":", a.engaged);
        num(out, a.tracking_error_m, 5);
        out.push_str(",\"err_rad\":");
        num(out, a.tracking_error_rad, 4);
        let [j, v, c] = a.limit_hits;
        let _ = write!(out, ",\"hits\":[{j},{v},{c}],\"pull\":");
        num(out, a.qref_pull_rad, 4);
        out.push_str(",\"force\":");
        match a.tool_force_n {
            Some(f) => list(out, f.map(f64::from), 2),
            None => out.push_str("null"),
        }
        out.push('}');
    }
    out.push_str("],\"poses\":[");
    for (i, p) in s.scene.bodies().iter().enumerate() {
        if i > 0 {
            out.push(',');
        }
        let vs = [p.t[0], p.t[1], p.t[2], p.q[0], p.q[1], p.q[2], p.q[3]];
        for (k, v) in vs.into_iter().enumerate() {
            if k > 0 {
                out.push(',');
            }
            num(out, f64::from(v), 4);
        }
    }
    out.push(']');
    if s.has_chain {
        out.push_str(",\"chain\":[");
        for (i, arm) in Arm::BOTH.into_iter().enumerate() {
            if i > 0 {
                out.push(',');
            }
            list(out, s.chain[arm].iter().flatten().map(|&v| f64::from(v)), 4);
        }
        out.push(']');
    }
    out.push('}');
}

#[cfg(test)]
mod tests {
    use super::*;
    use unibidex_core::ScenePose;

    #[test]
    fn the_message_is_json_with_every_field() {
        let mut s = Snapshot {
            seq: 3,
            tick: 7,
            stamp_ns: 1_500_000_000,
            ..Snapshot::default()
        };
        s.scene.len = 2;
        s.scene.poses[1] = ScenePose {
            t: [0.1, f32::NAN, 0.3],
            q: [0.0, 0.0, 0.0, 1.0],
        };
        s.arms.left.engaged = true;
        s.arms.right.tracking_error_m = f64::INFINITY;
        let mut out = String::new();
        encode(&s, 4, false, &mut out);
        let v: serde_json::Value = match serde_json::from_str(&out) {
            Ok(v) => v,
            Err(e) => panic!("not JSON ({e}): {out}"),
        };
        assert_eq!(v["tick"], 7);
        assert_eq!(v["t"], 1.5);
        assert_eq!(v["viewers"], 4);
        assert!(v["inter_arm_m"].is_null(), "infinite distance is null");
        assert_eq!(v["arms"][0]["engaged"], true);
        assert!(v["arms"][1]["err_m"].is_null());
        assert_eq!(v["arms"][0]["q"].as_array().map(Vec::len), Some(7));
        assert_eq!(v["poses"].as_array().map(Vec::len), Some(14));
        assert!(v["poses"][8].is_null(), "NaN is null");
        assert!(v["qref"].is_null());
        assert!(v["arms"][0]["pull"].is_null(), "no pair: no pull");
        assert!(v["arms"][0]["force"].is_null());
        s.qref_index = Some(4);
        s.arms.right.qref_pull_rad = 0.25;
        s.arms.right.tool_force_n = Some([1.0, -2.5, 12.0]);
        encode(&s, 1, false, &mut out);
        let v: serde_json::Value = serde_json::from_str(&out).unwrap_or_default();
        assert_eq!(v["qref"], 4);
        assert_eq!(v["arms"][1]["pull"], 0.25);
        assert_eq!(v["arms"][1]["force"], serde_json::json!([1.0, -2.5, 12.0]));
    }
}
