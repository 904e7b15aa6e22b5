//! Robot model of unibidex: URDF loading, forward kinematics, Jacobians, gravity (RNEA), mass matrix (CRBA), SE(3).
