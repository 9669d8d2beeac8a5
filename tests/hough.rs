//! Integration tests: hough.
