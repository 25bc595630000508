//! Geodetic points and the local NED tangent plane about an origin.
//!
//! Flat earth with the WGS-84 meridian and prime-vertical radii of curvature at the origin's
//! latitude (Groves, *Principles of GNSS, Inertial, and Multisensor Integrated Navigation*,
//! 2nd ed., eqs. 2.105–2.106; the small-area form of PX4's `map_projection`). Over the few
//! kilometres a lab vehicle flies, the error against the exact ellipsoid is far below GPS noise;
//! what matters more is that every process uses this one model: before it existed the autopilot
//! mapped mission items and GLOBAL_POSITION_INT with a 6 371 km sphere and GPS fixes with these
//! radii, 0.34 m apart per 100 m north at 28° N.

use nalgebra::Vector3;

/// WGS-84 semi-major axis [m].
pub const WGS84_A_M: f64 = 6_378_137.0;
/// WGS-84 first eccentricity squared.
pub const WGS84_E2: f64 = 6.694_379_990_14e-3;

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

    /// PX4 SITL's default home (Zürich), DESIGN §2: 47.397742° N, 8.545594° E, 488 m.
    pub const PX4_SITL: Self = Self {
        lat_deg: 47.397742,
        lon_deg: 8.545594,
        alt_m: 488.0,
    };

    /// Project `p` into the NED frame whose origin is `self` [m] ([`LocalProjection::to_ned`]).
    pub fn to_ned(&self, p: &GeoPoint) -> Vector3<f64> {
        LocalProjection::new(*self).to_ned(p)
    }

    /// The geodetic point at `p_ned` [m] from `self` ([`LocalProjection::to_geodetic`]).
    pub fn from_ned(&self, p_ned: &Vector3<f64>) -> GeoPoint {
        LocalProjection::new(*self).to_geodetic(p_ned)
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

/// The local tangent plane about an origin, its scale factors computed once.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalProjection {
    origin: GeoPoint,
    /// Metres per radian of latitude (meridian radius of curvature).
    r_north_m: f64,
    /// Metres per radian of longitude (prime-vertical radius × cos latitude).
    r_east_m: f64,
}

impl LocalProjection {
    /// The tangent plane at `origin`.
    pub fn new(origin: GeoPoint) -> Self {
        let (s, c) = origin.lat_deg.to_radians().sin_cos();
        let w2 = 1.0 - WGS84_E2 * s * s;
        let r_prime_vertical = WGS84_A_M / w2.sqrt();
        let r_meridian = WGS84_A_M * (1.0 - WGS84_E2) / (w2 * w2.sqrt());
        Self {
            origin,
            r_north_m: r_meridian,
            // Keeps the east scale finite at the poles, where longitude is degenerate anyway.
            r_east_m: r_prime_vertical * c.max(1e-9),
        }
    }

    /// The origin.
    pub fn origin(&self) -> GeoPoint {
        self.origin
    }

    /// Geodetic point → local NED [m].
    pub fn to_ned(&self, p: &GeoPoint) -> Vector3<f64> {
        let mut dlon_deg = p.lon_deg - self.origin.lon_deg;
        // The shortest way round across the antimeridian.
        if dlon_deg > 180.0 {
            dlon_deg -= 360.0;
        } else if dlon_deg < -180.0 {
            dlon_deg += 360.0;
        }
        Vector3::new(
            (p.lat_deg - self.origin.lat_deg).to_radians() * self.r_north_m,
            dlon_deg.to_radians() * self.r_east_m,
            self.origin.alt_m - p.alt_m,
        )
    }

    /// Local NED [m] → geodetic point (longitude wrapped to ±180°).
    pub fn to_geodetic(&self, p_ned: &Vector3<f64>) -> GeoPoint {
        let mut lon_deg = self.origin.lon_deg + (p_ned.y / self.r_east_m).to_degrees();
        if lon_deg > 180.0 {
            lon_deg -= 360.0;
        } else if lon_deg < -180.0 {
            lon_deg += 360.0;
        }
        GeoPoint {
            lat_deg: self.origin.lat_deg + (p_ned.x / self.r_north_m).to_degrees(),
            lon_deg,
            alt_m: self.origin.alt_m - p_ned.z,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_at_lab_scale() {
        for o in [GeoPoint::FLORIDA_TECH, GeoPoint::PX4_SITL] {
            let proj = LocalProjection::new(o);
            for p in [
                Vector3::new(100.0, -50.0, -3.0),
                Vector3::new(-2500.0, 4000.0, 20.0),
                Vector3::zeros(),
            ] {
                let back = proj.to_ned(&proj.to_geodetic(&p));
                assert!((back - p).norm() < 1e-6, "{p} -> {back}");
                assert_eq!(o.to_ned(&o.from_ned(&p)), back);
            }
        }
    }

    #[test]
    fn scales_are_the_wgs84_radii() {
        // One arc-second of latitude is 30.79 m at 28° N (meridian radius 6 344 km there), one
        // degree of latitude 110.57 km at the equator and 111.69 km at the pole.
        let o = GeoPoint::FLORIDA_TECH;
        let one_sec = o.to_ned(&GeoPoint {
            lat_deg: o.lat_deg + 1.0 / 3600.0,
            ..o
        });
        assert!((one_sec.x - 30.79).abs() < 0.01, "{}", one_sec.x);
        let equator = GeoPoint {
            lat_deg: 0.0,
            lon_deg: 0.0,
            alt_m: 0.0,
        };
        let n = equator.to_ned(&GeoPoint {
            lat_deg: 1.0,
            lon_deg: 1.0,
            alt_m: 5.0,
        });
        assert!((n.x - 110_574.3).abs() < 1.0, "{n}");
        assert!((n.y - 111_319.5).abs() < 1.0, "{n}");
        assert!((n.z + 5.0).abs() < 1e-12);
    }

    #[test]
    fn the_antimeridian_is_crossed_the_short_way() {
        let o = GeoPoint {
            lat_deg: 0.0,
            lon_deg: 179.9999,
            alt_m: 0.0,
        };
        let p = GeoPoint {
            lon_deg: -179.9999,
            ..o
        };
        let n = o.to_ned(&p);
        assert!((n.y - 22.26).abs() < 0.01, "{n}");
        let back = o.from_ned(&n);
        assert!((back.lon_deg - p.lon_deg).abs() < 1e-9, "{back:?}");
    }

    #[test]
    fn degrees_encode_to_e7_with_saturation() {
        assert_eq!(deg_to_e7(47.397742), 473_977_420);
        assert_eq!(deg_to_e7(-80.6236), -806_236_000);
        assert_eq!(deg_to_e7(1e9), i32::MAX);
        let g = GeoPoint {
            alt_m: 488.0004,
            ..GeoPoint::PX4_SITL
        };
        assert_eq!(g.alt_mm(), 488_000);
    }
}
