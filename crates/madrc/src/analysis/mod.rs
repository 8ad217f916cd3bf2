//! Design and analysis: the paper's Algorithm 1, Lemma 1, P(s), M(s), G(s) and Theorem 1
//! ([`paper`]); the real loop's poles, stable ranges and robust stability ([`robust`]).

pub mod margins;
pub mod paper;
pub mod poly;
pub mod robust;
