//! CARMEN logs.

use std::io::Write;

use crate::scan::Scan;

/// Writes `scans` as `FLASER` lines (the registered pose in both pose fields), with
/// no-return and invalid readings written as `no_return_m` (CARMEN's sentinel, e.g.
/// 81.91).
pub fn write_flaser(out: &mut impl Write, scans: &[Scan], no_return_m: f32) -> std::io::Result<()> {
    for s in scans {
        write!(out, "FLASER {}", s.ranges_m.len())?;
        for r in &s.ranges_m {
            let r = if r.is_finite() && *r > 0.0 {
                *r
            } else {
                no_return_m
            };
            write!(out, " {r:.3}")?;
        }
        let p = &s.world_from_sensor;
        writeln!(
            out,
            " {x:.6} {y:.6} {t:.6} {x:.6} {y:.6} {t:.6} {ts:.6} linemap-synth {ts:.6}",
            x = p.x_m,
            y = p.y_m,
            t = p.theta_rad,
            ts = s.stamp_s
        )?;
    }
    Ok(())
}
