//! Multibody model: bodies, joints, coordinates and the rigid-body algorithms.
