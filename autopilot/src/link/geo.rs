//! Geodetic points and the local NED tangent plane about an origin.
//!
//! Azimuthal equidistant projection on a sphere, as PX4's `MapProjection`
//! (`PX4:src/lib/geo/geo.cpp`, `map_projection_project`/`reproject`), so that positions a ground
//! station computes with PX4 in mind land where it expects. Earth radius 6 371 000 m.

use nalgebra::Vector3;

/// Mean Earth radius [m] (PX4 `CONSTANTS_RADIUS_OF_EARTH`).
pub const EARTH_RADIUS_M: f64 = 6_371_000.0;

/// A point on the Earth: latitude and longitude in degrees, altitude in metres AMSL.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoPoint {
    /// Latitude [deg], north positive.
    pub lat_deg: f64,
    /// Longitude [deg], east positive.
    pub lon_deg: f64,
    /// Altitude [m AMSL].
    pub alt_m: f64,
}

impl GeoPoint {
    /// The thesis lab (Florida Tech, Melbourne FL), DESIGN §2: 28.0653° N, 80.6236° W, 10 m.
    pub const FLORIDA_TECH: Self = Self {
        lat_deg: 28.0653,
        lon_deg: -80.6236,
        alt_m: 10.0,
    };

    /// Project `p` into the NED frame whose origin is `self` [m].
    pub fn to_ned(&self, p: &GeoPoint) -> Vector3<f64> {
        let (lat0, lon0) = (self.lat_deg.to_radians(), self.lon_deg.to_radians());
        let (lat, lon) = (p.lat_deg.to_radians(), p.lon_deg.to_radians());
        let (s0, c0) = lat0.sin_cos();
        let (s, c) = lat.sin_cos();
        let cos_dlon = (lon - lon0).cos();
        let arg = (s0 * s + c0 * c * cos_dlon).clamp(-1.0, 1.0);
        let ang = arg.acos();
        // ang / sin(ang) → 1 as ang → 0; guard the division.
        let k = if ang.abs() > 1e-12 {
            ang / ang.sin()
        } else {
            1.0
        };
        let north = k * (c0 * s - s0 * c * cos_dlon) * EARTH_RADIUS_M;
        let east = k * c * (lon - lon0).sin() * EARTH_RADIUS_M;
        Vector3::new(north, east, self.alt_m - p.alt_m)
    }

    /// The geodetic point at `p_ned` [m] from `self`.
    pub fn from_ned(&self, p_ned: &Vector3<f64>) -> GeoPoint {
        let (lat0, lon0) = (self.lat_deg.to_radians(), self.lon_deg.to_radians());
        let (s0, c0) = lat0.sin_cos();
        let x = p_ned.x / EARTH_RADIUS_M;
        let y = p_ned.y / EARTH_RADIUS_M;
        let ang = (x * x + y * y).sqrt();
        let (lat, lon) = if ang > 1e-15 {
            let (sa, ca) = ang.sin_cos();
            let lat = (ca * s0 + x * sa * c0 / ang).clamp(-1.0, 1.0).asin();
            let lon = lon0 + (y * sa).atan2(ang * c0 * ca - x * s0 * sa);
            (lat, lon)
        } else {
            (lat0, lon0)
        };
        GeoPoint {
            lat_deg: lat.to_degrees(),
            lon_deg: lon.to_degrees(),
            alt_m: self.alt_m - p_ned.z,
        }
    }

    /// Latitude in degE7 (MAVLink integer encoding), saturating.
    pub fn lat_e7(&self) -> i32 {
        deg_to_e7(self.lat_deg)
    }

    /// Longitude in degE7, saturating.
    pub fn lon_e7(&self) -> i32 {
        deg_to_e7(self.lon_deg)
    }

    /// Altitude in mm AMSL, saturating.
    pub fn alt_mm(&self) -> i32 {
        (self.alt_m * 1000.0)
            .round()
            .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
    }
}

/// Degrees → degE7 with rounding and saturation.
pub fn deg_to_e7(deg: f64) -> i32 {
    (deg * 1e7)
        .round()
        .clamp(f64::from(i32::MIN), f64::from(i32::MAX)) as i32
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn projection_round_trips_at_lab_scale() {
        let o = GeoPoint::FLORIDA_TECH;
        for p in [
            Vector3::new(100.0, -50.0, -3.0),
            Vector3::new(-2500.0, 4000.0, 20.0),
            Vector3::zeros(),
        ] {
            let g = o.from_ned(&p);
            let back = o.to_ned(&g);
            assert!((back - p).norm() < 1e-6, "{p} -> {back}");
        }
    }

    #[test]
    fn one_degree_of_latitude_is_about_111_km() {
        let o = GeoPoint {
            lat_deg: 0.0,
            lon_deg: 0.0,
            alt_m: 0.0,
        };
        let n = o.to_ned(&GeoPoint {
            lat_deg: 1.0,
            lon_deg: 0.0,
            alt_m: 5.0,
        });
        assert!((n.x - 111_194.9).abs() < 1.0, "{n}");
        assert!(n.y.abs() < 1e-6);
        assert!((n.z + 5.0).abs() < 1e-12);
    }
}
