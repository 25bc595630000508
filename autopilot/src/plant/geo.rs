//! Home and the flat-earth map between geodetic coordinates and local NED.
//!
//! Local tangent plane about home with the WGS-84 meridian and prime-vertical radii of curvature
//! at the home latitude (the "flat earth" model of PX4's `map_projection` family, here in the
//! radii form; Groves, *Principles of GNSS, Inertial, and Multisensor Integrated Navigation*,
//! 2nd ed., eqs. 2.105–2.106). Over the few hundred metres a lab vehicle flies the error against
//! the exact ellipsoid is far below GPS noise.

use nalgebra::Vector3;

/// WGS-84 semi-major axis [m].
const WGS84_A_M: f64 = 6_378_137.0;
/// WGS-84 first eccentricity squared.
const WGS84_E2: f64 = 6.694_379_990_14e-3;

/// The local frame's origin on the globe.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Home {
    /// Latitude [deg].
    pub lat_deg: f64,
    /// Longitude [deg].
    pub lon_deg: f64,
    /// Altitude [m AMSL].
    pub alt_m: f64,
}

impl Default for Home {
    /// The thesis lab: Florida Tech, Melbourne FL, 28.0653° N, 80.6236° W, 10 m AMSL (DESIGN §2).
    fn default() -> Self {
        Self {
            lat_deg: 28.0653,
            lon_deg: -80.6236,
            alt_m: 10.0,
        }
    }
}

impl Home {
    /// Meridian (north) and prime-vertical (east) radii of curvature at home [m].
    fn radii_m(&self) -> (f64, f64) {
        let s = self.lat_deg.to_radians().sin();
        let w2 = 1.0 - WGS84_E2 * s * s;
        let r_n = WGS84_A_M / w2.sqrt();
        let r_m = WGS84_A_M * (1.0 - WGS84_E2) / (w2 * w2.sqrt());
        (r_m, r_n)
    }

    /// Geodetic position → local NED [m] about home.
    pub fn to_ned(&self, lat_deg: f64, lon_deg: f64, alt_m: f64) -> Vector3<f64> {
        let (r_m, r_n) = self.radii_m();
        let mut dlon = lon_deg - self.lon_deg;
        // Keep the shortest way round across the antimeridian.
        if dlon > 180.0 {
            dlon -= 360.0;
        } else if dlon < -180.0 {
            dlon += 360.0;
        }
        Vector3::new(
            (lat_deg - self.lat_deg).to_radians() * r_m,
            dlon.to_radians() * r_n * self.lat_deg.to_radians().cos(),
            -(alt_m - self.alt_m),
        )
    }

    /// Local NED [m] about home → geodetic (latitude [deg], longitude [deg], altitude [m AMSL]).
    pub fn to_geodetic(&self, p_ned: &Vector3<f64>) -> (f64, f64, f64) {
        let (r_m, r_n) = self.radii_m();
        let cos_lat = self.lat_deg.to_radians().cos().max(1e-9);
        (
            self.lat_deg + (p_ned.x / r_m).to_degrees(),
            self.lon_deg + (p_ned.y / (r_n * cos_lat)).to_degrees(),
            self.alt_m - p_ned.z,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_and_scale() {
        let home = Home::default();
        let p = Vector3::new(123.4, -56.7, -8.9);
        let (lat, lon, alt) = home.to_geodetic(&p);
        let back = home.to_ned(lat, lon, alt);
        assert!((back - p).norm() < 1e-9);
        // One arc-second of latitude is about 30.8 m at 28° N.
        let one_sec = home.to_ned(home.lat_deg + 1.0 / 3600.0, home.lon_deg, home.alt_m);
        assert!((one_sec.x - 30.79).abs() < 0.05, "{}", one_sec.x);
    }
}
