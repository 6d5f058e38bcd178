//! A deterministic closed-loop simulator for the local planner (paper section 5).
