//! Reader of OpenSim `.osim` model files (format 3.x `Version="30000"` and 4.x `40000`+).
