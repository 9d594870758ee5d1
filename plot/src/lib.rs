//! `sysid-plot`: SVG plots of fit reports (placeholder).
