//! Integration tests: em.
