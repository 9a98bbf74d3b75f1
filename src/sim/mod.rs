//! The lab's simulated worlds.
