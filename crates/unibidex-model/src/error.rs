//! Errors of model loading and of the algorithms' set-up.

use std::fmt;

/// Where in a URDF document something was found (1-based line and column).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Location {
    /// 1-based line.
    pub line: u32,
    /// 1-based column.
    pub col: u32,
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        if self.line == 0 {
            write!(f, "(built-in)")
        } else {
            write!(f, "line {}, column {}", self.line, self.col)
        }
    }
}

/// Everything that can go wrong while building a [`crate::Model`] or its [`crate::Data`].
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum ModelError {
    /// The text is not well-formed XML.
    #[error("malformed XML: {0}")]
    Xml(String),
    /// The root element is not `<robot>`.
    #[error("root element is <{found}>, expected <robot> ({at})")]
    NotARobot {
        /// Name of the root element found.
        found: String,
        /// Position of that element.
        at: Location,
    },
    /// A required attribute is missing.
    #[error("<{element}> at {at} lacks the attribute `{attribute}`")]
    MissingAttribute {
        /// Element name.
        element: String,
        /// Attribute name.
        attribute: &'static str,
        /// Position of the element.
        at: Location,
    },
    /// A required child element is missing.
    #[error("<{element}> at {at} lacks a <{child}> element")]
    MissingElement {
        /// Element name.
        element: String,
        /// Child element name.
        child: &'static str,
        /// Position of the element.
        at: Location,
    },
    /// An attribute could not be parsed, or is out of its valid range.
    #[error("<{element}> at {at}: attribute `{attribute}` = {value:?} is invalid: {reason}")]
    InvalidValue {
        /// Element name.
        element: String,
        /// Attribute name.
        attribute: &'static str,
        /// Offending text.
        value: String,
        /// Why it is rejected.
        reason: &'static str,
        /// Position of the element.
        at: Location,
    },
    /// Two links or two joints share a name.
    #[error("duplicate {kind} name {name:?} at {at}")]
    DuplicateName {
        /// `"link"` or `"joint"`.
        kind: &'static str,
        /// The repeated name.
        name: String,
        /// Position of the second definition.
        at: Location,
    },
    /// A joint names a link that does not exist.
    #[error("joint {joint:?} at {at} refers to unknown link {link:?}")]
    UnknownLink {
        /// Joint name.
        joint: String,
        /// Missing link name.
        link: String,
        /// Position of the joint.
        at: Location,
    },
    /// The joint type is not one of revolute, continuous, prismatic, fixed.
    #[error(
        "joint {joint:?} at {at} has unsupported type {kind:?} (supported: revolute, continuous, prismatic, fixed)"
    )]
    UnsupportedJoint {
        /// Joint name.
        joint: String,
        /// The type given.
        kind: String,
        /// Position of the joint.
        at: Location,
    },
    /// A link is the child of more than one joint, or the joints form a cycle.
    #[error(
        "kinematic loop: link {link:?} has more than one parent joint (second one {joint:?} at {at})"
    )]
    Loop {
        /// Link with several parents.
        link: String,
        /// The second parent joint.
        joint: String,
        /// Position of that joint.
        at: Location,
    },
    /// The joints form a cycle with no root link.
    #[error("kinematic loop: no root link (every link is a child of some joint)")]
    NoRoot,
    /// The links do not form a single tree.
    #[error("the URDF has several root links: {0:?}")]
    SeveralRoots(Vec<String>),
    /// The URDF has no link at all.
    #[error("the URDF has no <link>")]
    NoLinks,
    /// The requested tip link does not exist.
    #[error("unknown tip link {0:?}")]
    UnknownTip(String),
    /// The tree has several chain ends and no tip was given.
    #[error("the tip is ambiguous: the tree ends in several links {0:?}; choose one as the tip")]
    AmbiguousTip(Vec<String>),
    /// The model lacks inertial data that an algorithm needs.
    #[error(
        "link {link:?} (moved by joint {joint:?}) and everything after it have no mass or inertia: {reason}"
    )]
    MissingInertial {
        /// First link of the massless subchain.
        link: String,
        /// Joint moving it.
        joint: String,
        /// What cannot be computed.
        reason: &'static str,
    },
    /// A `Data<N>` was created for a model with a different number of joints.
    #[error("model has {model} degrees of freedom, Data was built for {data}")]
    DofMismatch {
        /// Model degrees of freedom.
        model: usize,
        /// Degrees of freedom of the `Data<N>` type.
        data: usize,
    },
    /// A payload with a non-finite or negative mass, centre of mass or inertia, or a model
    /// without a movable joint to carry it.
    #[error("invalid payload: {0}")]
    InvalidPayload(&'static str),
    /// The URDF file could not be read.
    #[error("cannot read {path}: {source}")]
    Io {
        /// File path.
        path: String,
        /// Underlying error.
        #[source]
        source: std::io::Error,
    },
}
