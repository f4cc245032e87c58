//! Smooth Hunt-Crossley sphere/half-space contact (OpenSim SmoothSphereHalfSpaceForce).
