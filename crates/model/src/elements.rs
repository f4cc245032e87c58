//! Other force elements: coordinate actuators, MTP springs, aerodynamic drag.
