//! Arm sides and the `Bimanual<T>` pair.

use serde::{Deserialize, Serialize};

/// One side of the bimanual cell.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Arm {
    /// The operator's left / the cell's left arm.
    Left,
    /// The operator's right / the cell's right arm.
    Right,
}

impl Arm {
    /// Both arms, left first (the order used in every flattened vector).
    pub const BOTH: [Arm; 2] = [Arm::Left, Arm::Right];

    /// `0` for left, `1` for right.
    pub fn index(self) -> usize {
        match self {
            Arm::Left => 0,
            Arm::Right => 1,
        }
    }

    /// The lowercase name, `"left"` or `"right"`.
    pub fn name(self) -> &'static str {
        match self {
            Arm::Left => "left",
            Arm::Right => "right",
        }
    }
}

/// A value per arm.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Bimanual<T> {
    /// The left arm's value.
    pub left: T,
    /// The right arm's value.
    pub right: T,
}

impl<T> Bimanual<T> {
    /// Builds a pair from its two values.
    pub const fn new(left: T, right: T) -> Self {
        Self { left, right }
    }

    /// Builds a pair by calling `f` for each arm.
    pub fn from_fn(mut f: impl FnMut(Arm) -> T) -> Self {
        Self {
            left: f(Arm::Left),
            right: f(Arm::Right),
        }
    }

    /// The value of one arm.
    pub fn get(&self, arm: Arm) -> &T {
        match arm {
            Arm::Left => &self.left,
            Arm::Right => &self.right,
        }
    }

    /// The value of one arm, mutably.
    pub fn get_mut(&mut self, arm: Arm) -> &mut T {
        match arm {
            Arm::Left => &mut self.left,
            Arm::Right => &mut self.right,
        }
    }

    /// Maps both values.
    pub fn map<U>(self, mut f: impl FnMut(T) -> U) -> Bimanual<U> {
        Bimanual {
            left: f(self.left),
            right: f(self.right),
        }
    }

    /// References to both values.
    pub fn as_ref(&self) -> Bimanual<&T> {
        Bimanual {
            left: &self.left,
            right: &self.right,
        }
    }

    /// Iterates `(arm, value)`, left first.
    pub fn iter(&self) -> impl Iterator<Item = (Arm, &T)> {
        [(Arm::Left, &self.left), (Arm::Right, &self.right)].into_iter()
    }
}

impl<T: Clone> Bimanual<T> {
    /// The same value for both arms.
    pub fn splat(v: T) -> Self {
        Self {
            left: v.clone(),
            right: v,
        }
    }
}

impl<T> std::ops::Index<Arm> for Bimanual<T> {
    type Output = T;
    fn index(&self, arm: Arm) -> &T {
        self.get(arm)
    }
}

impl<T> std::ops::IndexMut<Arm> for Bimanual<T> {
    fn index_mut(&mut self, arm: Arm) -> &mut T {
        self.get_mut(arm)
    }
}
