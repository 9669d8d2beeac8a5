//! Plain point files: `x y` per line, metres, world frame.
