//! Foundations every layer may use: log-spaced grids and extents ([`grid`]), eigenvalues and the
//! matrix exponential ([`spectrum`]), and numbers written for people ([`text`]).

pub mod grid;
pub mod spectrum;
pub mod text;
