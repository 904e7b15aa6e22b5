//! URDF text → [`Model`], with positions in every error.

use nalgebra::Vector3;
use roxmltree::{Document, Node};

use crate::error::{Location, ModelError};
use crate::inertia::Inertia;
use crate::model::{JointKind, Model, RawJoint, RawKind, RawLink, build, origin_pose};
use crate::xarm7::inertia_tensor;

fn location(doc: &Document<'_>, node: &Node<'_, '_>) -> Location {
    let pos = doc.text_pos_at(node.range().start);
    Location {
        line: pos.row,
        col: pos.col,
    }
}

/// Reading context of one element.
struct Element<'a, 'input> {
    node: Node<'a, 'input>,
    at: Location,
}

impl<'a, 'input> Element<'a, 'input> {
    fn new(doc: &Document<'input>, node: Node<'a, 'input>) -> Self {
        Self {
            at: location(doc, &node),
            node,
        }
    }

    fn name(&self) -> String {
        self.node.tag_name().name().to_string()
    }

    fn attr(&self, attribute: &'static str) -> Result<&'a str, ModelError> {
        self.node
            .attribute(attribute)
            .ok_or_else(|| ModelError::MissingAttribute {
                element: self.name(),
                attribute,
                at: self.at,
            })
    }

    fn invalid(&self, attribute: &'static str, value: &str, reason: &'static str) -> ModelError {
        ModelError::InvalidValue {
            element: self.name(),
            attribute,
            value: value.to_string(),
            reason,
            at: self.at,
        }
    }

    fn number(&self, attribute: &'static str, text: &str) -> Result<f64, ModelError> {
        let v: f64 = text
            .trim()
            .parse()
            .map_err(|_| self.invalid(attribute, text, "not a number"))?;
        if v.is_finite() {
            Ok(v)
        } else {
            Err(self.invalid(attribute, text, "not finite"))
        }
    }

    /// A number attribute, or `default` when absent.
    fn number_or(&self, attribute: &'static str, default: f64) -> Result<f64, ModelError> {
        match self.node.attribute(attribute) {
            Some(t) => self.number(attribute, t),
            None => Ok(default),
        }
    }

    /// A three-number attribute, or `default` when absent.
    fn vector_or(
        &self,
        attribute: &'static str,
        default: Vector3<f64>,
    ) -> Result<Vector3<f64>, ModelError> {
        let Some(text) = self.node.attribute(attribute) else {
            return Ok(default);
        };
        let mut out = [0.0; 3];
        let mut parts = text.split_whitespace();
        for slot in &mut out {
            let part = parts
                .next()
                .ok_or_else(|| self.invalid(attribute, text, "expected three numbers"))?;
            *slot = self.number(attribute, part)?;
        }
        if parts.next().is_some() {
            return Err(self.invalid(attribute, text, "expected three numbers"));
        }
        Ok(Vector3::from(out))
    }

    fn child(&self, name: &str) -> Option<Node<'a, 'input>> {
        self.node
            .children()
            .find(|c| c.is_element() && c.tag_name().name() == name)
    }

    fn required_child(&self, name: &'static str) -> Result<Node<'a, 'input>, ModelError> {
        self.child(name).ok_or_else(|| ModelError::MissingElement {
            element: self.name(),
            child: name,
            at: self.at,
        })
    }
}

/// `(xyz, rpy)` of an optional `<origin>` child.
fn origin(
    doc: &Document<'_>,
    parent: &Element<'_, '_>,
) -> Result<(Vector3<f64>, Vector3<f64>), ModelError> {
    match parent.child("origin") {
        None => Ok((Vector3::zeros(), Vector3::zeros())),
        Some(node) => {
            let e = Element::new(doc, node);
            Ok((
                e.vector_or("xyz", Vector3::zeros())?,
                e.vector_or("rpy", Vector3::zeros())?,
            ))
        }
    }
}

fn parse_inertial(doc: &Document<'_>, node: Node<'_, '_>) -> Result<Inertia, ModelError> {
    let e = Element::new(doc, node);
    let mass_el = Element::new(doc, e.required_child("mass")?);
    let mass_text = mass_el.attr("value")?;
    let mass = mass_el.number("value", mass_text)?;
    if mass < 0.0 {
        return Err(mass_el.invalid("value", mass_text, "mass must not be negative"));
    }
    let inertia_el = Element::new(doc, e.required_child("inertia")?);
    let mut six = [0.0; 6];
    for (slot, name) in six
        .iter_mut()
        .zip(["ixx", "ixy", "ixz", "iyy", "iyz", "izz"])
    {
        let text = inertia_el.attr(name)?;
        *slot = inertia_el.number(name, text)?;
    }
    for (i, name) in [(0, "ixx"), (3, "iyy"), (5, "izz")] {
        if six[i] < 0.0 {
            return Err(inertia_el.invalid(
                name,
                &six[i].to_string(),
                "principal moments must not be negative",
            ));
        }
    }
    let (xyz, rpy) = origin(doc, &e)?;
    let local = Inertia {
        mass,
        com: Vector3::zeros(),
        inertia: inertia_tensor(&six),
    };
    Ok(local.transformed(&origin_pose(&xyz, &rpy)))
}

fn parse_link(doc: &Document<'_>, node: Node<'_, '_>) -> Result<RawLink, ModelError> {
    let e = Element::new(doc, node);
    let name = e.attr("name")?.to_string();
    let inertial = match e.child("inertial") {
        Some(n) => Some(parse_inertial(doc, n)?),
        None => None,
    };
    Ok(RawLink {
        name,
        inertial,
        at: e.at,
    })
}

fn parse_joint(doc: &Document<'_>, node: Node<'_, '_>) -> Result<RawJoint, ModelError> {
    let e = Element::new(doc, node);
    let name = e.attr("name")?.to_string();
    let type_text = e.attr("type")?;
    let kind = match type_text {
        "fixed" => RawKind::Fixed,
        "revolute" => RawKind::Movable(JointKind::Revolute),
        "continuous" => RawKind::Movable(JointKind::Continuous),
        "prismatic" => RawKind::Movable(JointKind::Prismatic),
        other => {
            return Err(ModelError::UnsupportedJoint {
                joint: name,
                kind: other.to_string(),
                at: e.at,
            });
        }
    };
    let link_of = |child: &'static str| -> Result<String, ModelError> {
        let el = Element::new(doc, e.required_child(child)?);
        Ok(el.attr("link")?.to_string())
    };
    let parent = link_of("parent")?;
    let child = link_of("child")?;
    let (xyz, rpy) = origin(doc, &e)?;
    let axis = match e.child("axis") {
        None => Vector3::x(),
        Some(n) => {
            let a = Element::new(doc, n);
            let v = a.vector_or("xyz", Vector3::x())?;
            let norm = v.norm();
            if kind != RawKind::Fixed && (norm.is_nan() || norm <= 1e-12) {
                return Err(a.invalid(
                    "xyz",
                    a.node.attribute("xyz").unwrap_or(""),
                    "axis must be non-zero",
                ));
            }
            if norm > 1e-12 { v / norm } else { Vector3::x() }
        }
    };
    let (mut lower, mut upper, mut velocity, mut effort) = (0.0, 0.0, f64::INFINITY, f64::INFINITY);
    let needs_limit = matches!(
        kind,
        RawKind::Movable(JointKind::Revolute | JointKind::Prismatic)
    );
    match e.child("limit") {
        Some(n) => {
            let l = Element::new(doc, n);
            lower = l.number_or("lower", 0.0)?;
            upper = l.number_or("upper", 0.0)?;
            if needs_limit {
                let t = l.attr("effort")?;
                effort = l.number("effort", t)?;
                let t = l.attr("velocity")?;
                velocity = l.number("velocity", t)?;
            } else {
                effort = l.number_or("effort", f64::INFINITY)?;
                velocity = l.number_or("velocity", f64::INFINITY)?;
            }
            if effort < 0.0 {
                return Err(l.invalid("effort", &effort.to_string(), "must not be negative"));
            }
            if velocity < 0.0 {
                return Err(l.invalid("velocity", &velocity.to_string(), "must not be negative"));
            }
            if needs_limit && lower > upper {
                return Err(l.invalid(
                    "upper",
                    &upper.to_string(),
                    "lower limit above upper limit",
                ));
            }
        }
        None if needs_limit => {
            return Err(ModelError::MissingElement {
                element: "joint".to_string(),
                child: "limit",
                at: e.at,
            });
        }
        None => {}
    }
    if e.child("mimic").is_some() {
        tracing::warn!(joint = %name, "<mimic> is ignored: the joint is modelled as independent");
    }
    Ok(RawJoint {
        name,
        kind,
        parent,
        child,
        xyz,
        rpy,
        axis,
        lower,
        upper,
        velocity,
        effort,
        at: e.at,
    })
}

/// Parses URDF text into a [`Model`] whose tip is `tip` (default: the tip a file written by
/// [`Model::to_urdf`] names, else the end of the deepest chain).
pub(crate) fn parse(xml: &str, tip: Option<&str>) -> Result<Model, ModelError> {
    let doc = Document::parse(xml).map_err(|e| ModelError::Xml(e.to_string()))?;
    let root = doc.root_element();
    if root.tag_name().name() != "robot" {
        return Err(ModelError::NotARobot {
            found: root.tag_name().name().to_string(),
            at: location(&doc, &root),
        });
    }
    let name = root.attribute("name").unwrap_or("robot").to_string();
    let mut links = Vec::new();
    let mut joints = Vec::new();
    for node in root.children().filter(|n| n.is_element()) {
        match node.tag_name().name() {
            "link" => links.push(parse_link(&doc, node)?),
            "joint" => joints.push(parse_joint(&doc, node)?),
            _ => {}
        }
    }
    // A file this crate wrote names its model's tip; a tip given by the caller wins.
    let written_tip = root
        .children()
        .find(|n| n.has_tag_name("unibidex_default_tip"))
        .and_then(|n| n.attribute("link"));
    build(name, links, joints, tip.or(written_tip))
}
