//! `sysid-export`: model export (placeholder).
