//! A map placed on the Earth: the map's plane as the local tangent plane at a WGS 84
//! origin (`build --geo-origin LAT,LON,HEADING`).
//!
//! The map's origin sits on the ellipsoid at latitude `LAT` and longitude `LON`
//! (degrees, WGS 84), its plane is the tangent plane there, and its +x axis points at
//! the compass bearing `HEADING` (degrees clockwise from north; 90 puts +x east and +y
//! north). A map point `(x, y)` is first turned into east and north metres,
//! `e = x sin h - y cos h`, `n = x cos h + y sin h`, then taken from that east-north-up
//! frame to Earth-centred coordinates and to geodetic latitude and longitude (Bowring's
//! iteration, to well under a millimetre). The point's height above the ellipsoid (the
//! plane rises off the curved Earth, 8 cm at 1 km) is dropped: what GIS tools get is the
//! point's foot on the ellipsoid, which is where a floor plan drawn on a map belongs.

use crate::geom::Point2;

/// WGS 84 semi-major axis, metres.
const A: f64 = 6_378_137.0;
/// WGS 84 flattening.
const F: f64 = 1.0 / 298.257_223_563;
/// First eccentricity squared.
const E2: f64 = F * (2.0 - F);

/// Where the map's origin is on the Earth and where its +x axis points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoOrigin {
    /// Latitude, degrees (WGS 84), in [-90, 90].
    pub lat_deg: f64,
    /// Longitude, degrees (WGS 84), in [-180, 180].
    pub lon_deg: f64,
    /// Compass bearing of the map's +x axis, degrees clockwise from north.
    pub heading_deg: f64,
}

impl std::str::FromStr for GeoOrigin {
    type Err = String;

    /// Parses `LAT,LON,HEADING` (degrees).
    fn from_str(s: &str) -> Result<Self, String> {
        let parts: Vec<&str> = s.split(',').map(str::trim).collect();
        let [lat, lon, heading] = parts.as_slice() else {
            return Err(format!(
                "'{s}': expected LAT,LON,HEADING in degrees (e.g. 48.0128,7.8353,90)"
            ));
        };
        let number = |name: &str, v: &str, limit: f64| -> Result<f64, String> {
            let x: f64 = v
                .parse()
                .map_err(|_| format!("'{s}': {name} '{v}' is not a number"))?;
            if !x.is_finite() || x.abs() > limit {
                return Err(format!(
                    "'{s}': {name} {v} is outside [-{limit}, {limit}] degrees"
                ));
            }
            Ok(x)
        };
        let origin = GeoOrigin {
            lat_deg: number("latitude", lat, 90.0)?,
            lon_deg: number("longitude", lon, 180.0)?,
            heading_deg: number("heading", heading, 360.0)?,
        };
        if origin.lat_deg.abs() > 89.9 {
            return Err(format!(
                "'{s}': latitude within 0.1 degrees of a pole: longitudes there are not a usable map frame"
            ));
        }
        Ok(origin)
    }
}

/// Earth-centred, Earth-fixed coordinates of the geodetic point (`lat`, `lon`
/// radians, height 0).
fn ecef(lat: f64, lon: f64) -> [f64; 3] {
    let n = A / (1.0 - E2 * lat.sin().powi(2)).sqrt();
    [
        n * lat.cos() * lon.cos(),
        n * lat.cos() * lon.sin(),
        n * (1.0 - E2) * lat.sin(),
    ]
}

/// Geodetic latitude and longitude (radians) of an Earth-centred point.
fn geodetic(p: [f64; 3]) -> (f64, f64) {
    let lon = p[1].atan2(p[0]);
    let r = p[0].hypot(p[1]);
    let mut lat = p[2].atan2(r * (1.0 - E2));
    for _ in 0..6 {
        let n = A / (1.0 - E2 * lat.sin().powi(2)).sqrt();
        let h = r / lat.cos() - n;
        lat = p[2].atan2(r * (1.0 - E2 * n / (n + h)));
    }
    (lat, lon)
}

impl GeoOrigin {
    /// East and north metres of map point `p` (see the module docs).
    pub fn east_north(&self, p: Point2) -> (f64, f64) {
        let (s, c) = self.heading_deg.to_radians().sin_cos();
        (p.x * s - p.y * c, p.x * c + p.y * s)
    }

    /// `[longitude, latitude]` in degrees (GeoJSON's order) of map point `p`.
    pub fn lon_lat(&self, p: Point2) -> [f64; 2] {
        let (lat0, lon0) = (self.lat_deg.to_radians(), self.lon_deg.to_radians());
        let (e, n) = self.east_north(p);
        let o = ecef(lat0, lon0);
        let (sla, cla) = lat0.sin_cos();
        let (slo, clo) = lon0.sin_cos();
        let east = [-slo, clo, 0.0];
        let north = [-sla * clo, -sla * slo, cla];
        let q = [0, 1, 2].map(|i| o[i] + e * east[i] + n * north[i]);
        let (lat, lon) = geodetic(q);
        [lon.to_degrees(), lat.to_degrees()]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The meridian radius of curvature at latitude `lat` (radians).
    fn meridian_radius(lat: f64) -> f64 {
        A * (1.0 - E2) / (1.0 - E2 * lat.sin().powi(2)).powf(1.5)
    }

    #[test]
    fn parses_and_refuses_origins() {
        let o: GeoOrigin = "48.0128, 7.8353,90".parse().unwrap();
        assert_eq!(
            (o.lat_deg, o.lon_deg, o.heading_deg),
            (48.0128, 7.8353, 90.0)
        );
        for bad in ["48,7", "x,7,0", "91,7,0", "48,181,0", "48,7,NaN", "90,0,0"] {
            assert!(bad.parse::<GeoOrigin>().is_err(), "{bad}");
        }
    }

    #[test]
    fn the_origin_is_the_origin_and_distances_hold() {
        let o = GeoOrigin {
            lat_deg: 48.0,
            lon_deg: 7.8,
            heading_deg: 90.0,
        };
        let [lon, lat] = o.lon_lat(Point2::new(0.0, 0.0));
        assert!((lon - 7.8).abs() < 1e-12 && (lat - 48.0).abs() < 1e-12);
        // 100 m along +y with +x east is 100 m north: the meridian arc.
        let [lon, lat] = o.lon_lat(Point2::new(0.0, 100.0));
        let arc = (lat - 48.0).to_radians() * meridian_radius(48f64.to_radians());
        assert!((arc - 100.0).abs() < 1e-3, "{arc}");
        assert!((lon - 7.8).abs() < 1e-12);
        // 100 m along +x is 100 m east: the parallel's radius N cos(lat).
        let [lon, _] = o.lon_lat(Point2::new(100.0, 0.0));
        let lat0 = 48f64.to_radians();
        let n = A / (1.0 - E2 * lat0.sin().powi(2)).sqrt();
        let east = (lon - 7.8).to_radians() * n * lat0.cos();
        assert!((east - 100.0).abs() < 1e-3, "{east}");
    }

    #[test]
    fn heading_turns_the_map() {
        // Heading 0: +x north, +y west.
        let o = GeoOrigin {
            lat_deg: 0.0,
            lon_deg: 0.0,
            heading_deg: 0.0,
        };
        let (e, n) = o.east_north(Point2::new(10.0, 0.0));
        assert!(e.abs() < 1e-12 && (n - 10.0).abs() < 1e-12);
        let (e, n) = o.east_north(Point2::new(0.0, 10.0));
        assert!((e + 10.0).abs() < 1e-12 && n.abs() < 1e-12);
        let [lon, lat] = o.lon_lat(Point2::new(1000.0, 0.0));
        let want = 1000.0 / meridian_radius(0.0);
        assert!((lat.to_radians() - want).abs() < 1e-10 && lon.abs() < 1e-12);
    }
}
