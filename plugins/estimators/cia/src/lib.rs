//! `sysid-cia`: the continuous-time recursive identification algorithm (METHODS.md section 2).
//!
//! Placeholder: the estimator arrives with the CIA and frequency-domain issue.
