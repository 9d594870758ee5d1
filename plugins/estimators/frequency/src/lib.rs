//! `sysid-frequency`: CIFER-style frequency-domain identification (METHODS.md section 6).
//!
//! Placeholder: the estimator arrives with the CIA and frequency-domain issue.
