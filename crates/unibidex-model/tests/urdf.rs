//! URDF loading: structure, errors with positions, and no panic on any input.

use nalgebra::{SVector, Vector3};
use proptest::prelude::*;
use unibidex_model::{
    Data, JointKind, Model, ModelError, Xarm7Options, Xarm7Tip, fk_and_jacobian, gravity_torque,
    mass_matrix,
};

const TILT6: &str = include_str!("../../../assets/urdf/tilt6.urdf");

fn two_link(extra_links: &str, extra_joints: &str) -> String {
    format!(
        r#"<robot name="t">
  <link name="a"/>
  <link name="b"><inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial></link>
  {extra_links}
  <joint name="j" type="revolute">
    <parent link="a"/><child link="b"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/>
  </joint>
  {extra_joints}
</robot>"#
    )
}

#[test]
fn tilt6_structure() {
    let m = Model::from_urdf_str(TILT6, None).unwrap();
    assert_eq!(m.dof(), 6);
    assert_eq!(m.tip_name(), "tool0");
    let kinds: Vec<JointKind> = m.joints().iter().map(|j| j.kind).collect();
    assert_eq!(
        kinds,
        [
            JointKind::Revolute,
            JointKind::Revolute,
            JointKind::Prismatic,
            JointKind::Continuous,
            JointKind::Revolute,
            JointKind::Revolute
        ]
    );
    for j in m.joints() {
        assert!((j.axis.norm() - 1.0).abs() < 1e-15);
    }
    // Every link is kept as a frame, including the fixed side link.
    assert_eq!(m.frames().len(), 12);
    assert!(m.frame_index("camera").is_some());
    // Moving mass: everything but base_link and mount (fixed to the base).
    let total: f64 = [1.8, 1.4, 0.25, 0.9, 0.12, 0.8, 0.5, 0.1, 0.35]
        .iter()
        .sum();
    assert!((m.moving_mass() - total).abs() < 1e-12);
    assert!(m.check_dynamics().is_ok());
    assert!(m.joints()[3].lower.is_infinite());
}

#[test]
fn exported_xarm7_reloads_to_the_same_model() {
    for gripper in [false, true] {
        let builtin = Model::xarm7(&Xarm7Options {
            tip: Xarm7Tip::Tcp,
            gripper_payload: gripper,
        });
        let reloaded = Model::from_urdf_str(&builtin.to_urdf(), Some("tcp")).unwrap();
        assert_eq!(reloaded.joints(), builtin.joints());
        assert_eq!(reloaded.frames().len(), builtin.frames().len());
        let q = SVector::<f64, 7>::from([0.3, -0.4, 1.0, 0.8, -2.0, 0.5, 1.7]);
        let mut a = Data::<7>::new(&builtin).unwrap();
        let mut b = Data::<7>::new(&reloaded).unwrap();
        fk_and_jacobian(&builtin, &mut a, &q);
        fk_and_jacobian(&reloaded, &mut b, &q);
        assert_eq!(a.tip, b.tip);
        assert_eq!(a.jacobian, b.jacobian);
        assert_eq!(
            gravity_torque(&builtin, &mut a, &q),
            gravity_torque(&reloaded, &mut b, &q)
        );
        assert_eq!(
            mass_matrix(&builtin, &mut a, &q),
            mass_matrix(&reloaded, &mut b, &q)
        );
    }
}

#[test]
fn tilt6_round_trips_through_export() {
    let m = Model::from_urdf_str(TILT6, None).unwrap();
    let back = Model::from_urdf_str(&m.to_urdf(), Some("tool0")).unwrap();
    let q = SVector::<f64, 6>::from([0.3, -0.4, 0.1, 0.8, -2.0, 0.5]);
    let mut a = Data::<6>::new(&m).unwrap();
    let mut b = Data::<6>::new(&back).unwrap();
    fk_and_jacobian(&m, &mut a, &q);
    fk_and_jacobian(&back, &mut b, &q);
    assert!((a.tip.to_homogeneous() - b.tip.to_homogeneous()).amax() < 1e-15);
    let ga = *gravity_torque(&m, &mut a, &q);
    let gb = *gravity_torque(&back, &mut b, &q);
    assert!((ga - gb).amax() < 1e-13);
    let ma = *mass_matrix(&m, &mut a, &q);
    let mb = *mass_matrix(&back, &mut b, &q);
    assert!((ma - mb).amax() < 1e-13);
}

#[test]
fn fixed_links_fold_into_the_moving_body() {
    // b carries a fixed child c with 2 kg at 0.5 m along x: same as one body with both masses.
    let with_child = two_link(
        r#"<link name="c"><inertial><origin xyz="0.5 0 0"/><mass value="2"/><inertia ixx="0" ixy="0" ixz="0" iyy="0" iyz="0" izz="0"/></inertial></link>"#,
        r#"<joint name="f" type="fixed"><parent link="b"/><child link="c"/><origin xyz="0 0 0"/></joint>"#,
    );
    let m = Model::from_urdf_str(&with_child, Some("b")).unwrap();
    let body = m.bodies()[0];
    assert!((body.mass - 3.0).abs() < 1e-15);
    assert!((body.com - Vector3::new(1.0 / 3.0, 0.0, 0.0)).norm() < 1e-15);
    // izz = 1 + 1·(1/3)² + 2·(1/6)² = 1 + 1/9 + 1/18
    assert!((body.inertia[(2, 2)] - (1.0 + 1.0 / 9.0 + 1.0 / 18.0)).abs() < 1e-14);
}

fn err(xml: &str, tip: Option<&str>) -> ModelError {
    match Model::from_urdf_str(xml, tip) {
        Ok(_) => panic!("expected an error"),
        Err(e) => e,
    }
}

#[test]
fn errors_are_clear_and_located() {
    let e = err("<robot><link name='a'></robot>", None);
    assert!(matches!(e, ModelError::Xml(_)), "{e}");
    assert!(e.to_string().contains("1:"), "{e}");

    let e = err(
        &two_link(
            "",
            r#"<joint name="loop" type="fixed"><parent link="b"/><child link="a"/></joint>"#,
        ),
        None,
    );
    assert!(
        matches!(e, ModelError::NoRoot | ModelError::Loop { .. }),
        "{e}"
    );

    let e = err(
        &two_link(
            r#"<link name="c"/><link name="d"/>"#,
            r#"<joint name="x" type="fixed"><parent link="c"/><child link="b"/></joint>"#,
        ),
        None,
    );
    match &e {
        ModelError::Loop { link, joint, at } => {
            assert_eq!((link.as_str(), joint.as_str()), ("b", "x"));
            assert_eq!(at.line, 10);
        }
        other => panic!("{other}"),
    }

    let e = err(&two_link(r#"<link name="c"/>"#, ""), None);
    assert!(matches!(e, ModelError::SeveralRoots(_)), "{e}");

    let xml = two_link(
        r#"<link name="c"/><link name="d"/>"#,
        r#"<joint name="jc" type="revolute"><parent link="b"/><child link="c"/><limit effort="1" velocity="1"/></joint>
           <joint name="jd" type="revolute"><parent link="b"/><child link="d"/><limit effort="1" velocity="1"/></joint>"#,
    );
    let e = err(&xml, None);
    assert!(
        matches!(e, ModelError::AmbiguousTip(ref v) if v.len() == 2),
        "{e}"
    );
    // An explicit tip resolves it; the other branch is left out.
    let m = Model::from_urdf_str(&xml, Some("c")).unwrap();
    assert_eq!(m.dof(), 2);

    let e = err(&two_link("", ""), Some("nope"));
    assert!(matches!(e, ModelError::UnknownTip(_)), "{e}");

    let e = err(
        &two_link("", "").replace(
            r#"<limit lower="-1" upper="1" effort="1" velocity="1"/>"#,
            "",
        ),
        None,
    );
    assert!(
        matches!(e, ModelError::MissingElement { child: "limit", .. }),
        "{e}"
    );
    assert!(e.to_string().contains("line 5"), "{e}");

    let e = err(&two_link("", "").replace("0 0 1", "0 0 zero"), None);
    assert!(
        matches!(
            e,
            ModelError::InvalidValue {
                attribute: "xyz",
                ..
            }
        ),
        "{e}"
    );
    assert!(e.to_string().contains("line 7"), "{e}");

    let e = err(&two_link("", "").replace("0 0 1", "0 0 0"), None);
    assert!(matches!(e, ModelError::InvalidValue { .. }), "{e}");

    let e = err(&two_link("", "").replace("revolute", "floating"), None);
    assert!(matches!(e, ModelError::UnsupportedJoint { .. }), "{e}");

    let e = err(
        &two_link("", "").replace("<child link=\"b\"/>", "<child link=\"zz\"/>"),
        None,
    );
    assert!(matches!(e, ModelError::UnknownLink { .. }), "{e}");

    let e = err(&two_link(r#"<link name="a"/>"#, ""), None);
    assert!(
        matches!(e, ModelError::DuplicateName { kind: "link", .. }),
        "{e}"
    );

    let e = err(
        &two_link("", "").replace("value=\"1\"", "value=\"-1\""),
        None,
    );
    assert!(matches!(e, ModelError::InvalidValue { .. }), "{e}");

    let e = err(&two_link("", "").replace("ixx=\"1\" ", ""), None);
    assert!(
        matches!(
            e,
            ModelError::MissingAttribute {
                attribute: "ixx",
                ..
            }
        ),
        "{e}"
    );

    let e = err("<sdf/>", None);
    assert!(matches!(e, ModelError::NotARobot { .. }), "{e}");

    let e = err("<robot/>", None);
    assert!(matches!(e, ModelError::NoLinks), "{e}");

    let e =
        Model::from_urdf_file(std::path::Path::new("/nonexistent/robot.urdf"), None).unwrap_err();
    assert!(matches!(e, ModelError::Io { .. }), "{e}");
}

#[test]
fn missing_inertials_are_reported() {
    let xml = two_link("", "").replace(
        r#"<inertial><mass value="1"/><inertia ixx="1" ixy="0" ixz="0" iyy="1" iyz="0" izz="1"/></inertial>"#,
        "",
    );
    let m = Model::from_urdf_str(&xml, None).unwrap();
    let e = m.check_dynamics().unwrap_err();
    assert!(matches!(e, ModelError::MissingInertial { .. }), "{e}");
    assert!(e.to_string().contains("\"b\""), "{e}");
}

/// Runs every algorithm on a model of any small dof; must not panic.
fn exercise(model: &Model) {
    macro_rules! go {
        ($($n:literal),*) => {
            match model.dof() {
                $($n => {
                    let mut d = Data::<$n>::new(model).unwrap();
                    let q = SVector::<f64, $n>::from_element(0.3);
                    fk_and_jacobian(model, &mut d, &q);
                    let _ = gravity_torque(model, &mut d, &q);
                    let _ = mass_matrix(model, &mut d, &q);
                    let _ = model.to_urdf();
                })*
                _ => {}
            }
        };
    }
    go!(0, 1, 2, 3, 4, 5, 6, 7, 8);
}

fn mutate(base: &str, ops: &[(u8, usize, usize, String)]) -> String {
    let mut s: Vec<char> = base.chars().collect();
    for (op, a, b, text) in ops {
        if s.is_empty() {
            break;
        }
        let i = a % s.len();
        let j = (i + b % 64).min(s.len());
        match op % 4 {
            0 => {
                s.drain(i..j);
            }
            1 => {
                for (k, c) in text.chars().enumerate() {
                    s.insert((i + k).min(s.len()), c);
                }
            }
            2 => {
                let seg: Vec<char> = s[i..j].to_vec();
                let at = b % s.len();
                for (k, c) in seg.into_iter().enumerate() {
                    s.insert((at + k).min(s.len()), c);
                }
            }
            _ => {
                s.splice(i..j, text.chars());
            }
        }
    }
    s.into_iter().collect()
}

fn token() -> impl Strategy<Value = String> {
    prop_oneof![
        Just("NaN".to_string()),
        Just("inf".to_string()),
        Just("-1e308".to_string()),
        Just("1e999".to_string()),
        Just("\"".to_string()),
        Just("<".to_string()),
        Just("/>".to_string()),
        Just("<joint name=\"x\" type=\"fixed\"><parent link=\"tool0\"/><child link=\"base_link\"/></joint>".to_string()),
        Just("<link name=\"base_link\"/>".to_string()),
        Just("type=\"continuous\"".to_string()),
        Just("0 0 0".to_string()),
        "[ -~]{0,12}",
    ]
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(512))]

    #[test]
    fn random_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..512)) {
        let text = String::from_utf8_lossy(&bytes);
        if let Ok(m) = Model::from_urdf_str(&text, None) { exercise(&m); }
        let wrapped = format!("<robot>{text}</robot>");
        if let Ok(m) = Model::from_urdf_str(&wrapped, None) { exercise(&m); }
    }

    #[test]
    fn mutated_urdfs_never_panic(
        ops in proptest::collection::vec((any::<u8>(), any::<usize>(), any::<usize>(), token()), 1..6),
        tip in proptest::option::of(prop_oneof![Just("tool0"), Just("camera"), Just("slide"), Just("base_link"), Just("x")]),
    ) {
        let text = mutate(TILT6, &ops);
        if let Ok(m) = Model::from_urdf_str(&text, tip) {
            exercise(&m);
            let _ = m.check_dynamics();
        }
    }
}
