//! OpenSim ExternalLoads XML.
