//! Collider tags: what a collider belongs to, packed into rapier's `user_data`.

/// What a collider is part of.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TagKind {
    /// A link (or the gripper body) of an arm.
    ArmLink,
    /// A finger of an arm's gripper.
    Finger,
    /// An object added with [`crate::SimCell::add_object`].
    Object,
    /// The table.
    Table,
}

/// A decoded collider tag.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Tag {
    /// What the collider belongs to.
    pub kind: TagKind,
    /// Arm index (0 = left, 1 = right) for arm parts.
    pub arm: u8,
    /// Link, finger or object index.
    pub index: u32,
}

impl Tag {
    /// A new tag.
    pub fn new(kind: TagKind, arm: u8, index: u16) -> Self {
        Self {
            kind,
            arm,
            index: index as u32,
        }
    }

    /// A tag for object `index`.
    pub fn object(index: u32) -> Self {
        Self {
            kind: TagKind::Object,
            arm: 0,
            index,
        }
    }

    /// Packs the tag into a `user_data` value.
    pub fn encode(self) -> u128 {
        let k: u128 = match self.kind {
            TagKind::ArmLink => 1,
            TagKind::Finger => 2,
            TagKind::Object => 3,
            TagKind::Table => 4,
        };
        k | (self.arm as u128) << 8 | (self.index as u128) << 16
    }

    /// Unpacks a `user_data` value (`None` for untagged colliders).
    pub fn decode(v: u128) -> Option<Self> {
        let kind = match v & 0xff {
            1 => TagKind::ArmLink,
            2 => TagKind::Finger,
            3 => TagKind::Object,
            4 => TagKind::Table,
            _ => return None,
        };
        Some(Self {
            kind,
            arm: ((v >> 8) & 0xff) as u8,
            index: ((v >> 16) & 0xffff_ffff) as u32,
        })
    }

    /// `true` for parts of an arm (links, gripper, fingers).
    pub fn is_arm(&self) -> bool {
        matches!(self.kind, TagKind::ArmLink | TagKind::Finger)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip() {
        for t in [
            Tag::new(TagKind::ArmLink, 1, 7),
            Tag::new(TagKind::Finger, 0, 1),
            Tag::object(123_456),
            Tag::new(TagKind::Table, 0, 0),
        ] {
            assert_eq!(Tag::decode(t.encode()), Some(t));
        }
        assert_eq!(Tag::decode(0), None);
    }
}
