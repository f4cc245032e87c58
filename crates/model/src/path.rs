//! Muscle-tendon paths (path points, wrapping) and their polynomial approximation.
