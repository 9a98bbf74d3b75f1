//! Error metrics against ground truth.
