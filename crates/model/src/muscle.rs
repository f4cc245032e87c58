//! De Groote et al. (2016) muscle-tendon contraction dynamics and activation dynamics.
