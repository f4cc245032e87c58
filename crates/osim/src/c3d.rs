//! C3D reader: markers and analog force-plate channels.
