//! Home: the origin of the local NED frame that GPS fixes are mapped into.
//!
//! The projection is the vehicle contract's ([`vehicle_contract::geo::LocalProjection`],
//! WGS-84 radii of curvature at home), the same one the links use for mission items and
//! GLOBAL_POSITION_INT and the simulator uses for its GPS and ground truth.

use nalgebra::Vector3;
use vehicle_contract::geo::{GeoPoint, LocalProjection};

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
        Self::from(GeoPoint::FLORIDA_TECH)
    }
}

impl From<GeoPoint> for Home {
    fn from(g: GeoPoint) -> Self {
        Self {
            lat_deg: g.lat_deg,
            lon_deg: g.lon_deg,
            alt_m: g.alt_m,
        }
    }
}

impl Home {
    /// Home as a geodetic point.
    pub fn point(&self) -> GeoPoint {
        GeoPoint {
            lat_deg: self.lat_deg,
            lon_deg: self.lon_deg,
            alt_m: self.alt_m,
        }
    }

    /// Geodetic position → local NED [m] about home.
    pub fn to_ned(&self, lat_deg: f64, lon_deg: f64, alt_m: f64) -> Vector3<f64> {
        LocalProjection::new(self.point()).to_ned(&GeoPoint {
            lat_deg,
            lon_deg,
            alt_m,
        })
    }

    /// Local NED [m] about home → geodetic (latitude [deg], longitude [deg], altitude [m AMSL]).
    pub fn to_geodetic(&self, p_ned: &Vector3<f64>) -> (f64, f64, f64) {
        let g = LocalProjection::new(self.point()).to_geodetic(p_ned);
        (g.lat_deg, g.lon_deg, g.alt_m)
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
