//! The simulated bimanual xArm7 cell (rapier3d physics) behind the follower trait.
