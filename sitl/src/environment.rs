//! Environment models: ISA atmosphere, flat-earth geodetic projection, and ground contact.
//!
//! - Atmosphere: ICAO/ISA troposphere, p = p0 (1 − L h / T0)^(g0 M / (R L)) with
//!   L = 0.0065 K/m and exponent 5.25588; T = T0 − L h.
//! - Geodesy: the vehicle contract's local projection ([`vehicle_contract::geo`]: tangent plane
//!   at home with WGS-84 meridian and prime-vertical radii), the same one the autopilot maps GPS
//!   fixes and mission items with.
//! - Ground: the caged sphere (centre = body origin) on the plane z = 0 (NED). Normal force is
//!   a one-sided spring-damper on the penetration (Hunt–Crossley style clamp at 0, so it never
//!   pulls), tangential force a stick spring-damper at the contact point limited to Coulomb
//!   friction μN, and a rolling/spinning stick spring-damper limited to N·e. Stiffnesses are
//!   set by natural frequencies of the vehicle so the ODE stays inside RK4's stability region
//!   (fastest root · dt ≤ 2, checked when the simulator is built).

use nalgebra::{Matrix3, Vector2, Vector3};
use vehicle_contract::geo::{GeoPoint, LocalProjection};

use crate::airframe::{Airframe, EnvironmentConfig};

/// ISA temperature lapse rate [K/m].
const LAPSE_K_PER_M: f64 = 0.0065;
/// ISA pressure exponent g0·M/(R·L) [-].
const ISA_EXPONENT: f64 = 5.25588;

/// Atmosphere and geodetic projection about home.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Atmosphere {
    p0_pa: f64,
    t0_k: f64,
}

impl Atmosphere {
    /// From the environment section.
    pub fn new(env: &EnvironmentConfig) -> Self {
        Self {
            p0_pa: env.sea_level_pressure_pa,
            t0_k: env.sea_level_temperature_c + 273.15,
        }
    }

    /// Static pressure [Pa] at altitude `alt_m` [m AMSL].
    pub fn pressure_pa(&self, alt_m: f64) -> f64 {
        let ratio = (1.0 - LAPSE_K_PER_M * alt_m / self.t0_k).max(1e-6);
        self.p0_pa * ratio.powf(ISA_EXPONENT)
    }

    /// Pressure altitude [m AMSL] of a static pressure [Pa] (inverse of [`Self::pressure_pa`]).
    pub fn pressure_altitude_m(&self, pressure_pa: f64) -> f64 {
        let ratio = (pressure_pa.max(1e-3) / self.p0_pa).powf(1.0 / ISA_EXPONENT);
        self.t0_k / LAPSE_K_PER_M * (1.0 - ratio)
    }

    /// Temperature [°C] at altitude `alt_m` [m AMSL].
    pub fn temperature_c(&self, alt_m: f64) -> f64 {
        self.t0_k - LAPSE_K_PER_M * alt_m - 273.15
    }
}

/// Projection of NED offsets from home to latitude, longitude and altitude.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GeoProjection(LocalProjection);

impl GeoProjection {
    /// Tangent plane at the configured home.
    pub fn new(env: &EnvironmentConfig) -> Self {
        Self(LocalProjection::new(GeoPoint {
            lat_deg: env.home_lat_deg,
            lon_deg: env.home_lon_deg,
            alt_m: env.home_alt_m,
        }))
    }

    /// (latitude [deg], longitude [deg], altitude [m AMSL]) of the NED point `p_ned` [m].
    pub fn to_geodetic(&self, p_ned: &Vector3<f64>) -> (f64, f64, f64) {
        let g = self.0.to_geodetic(p_ned);
        (g.lat_deg, g.lon_deg, g.alt_m)
    }

    /// Altitude [m AMSL] of a NED down coordinate [m].
    pub fn altitude_m(&self, down_m: f64) -> f64 {
        self.0.origin().alt_m - down_m
    }
}

/// Ground-contact forces on the body at one state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ContactForces {
    /// Total contact force [N], NED (applied at the contact point).
    pub force_ned: Vector3<f64>,
    /// Contact torque about the body origin [N·m], NED.
    pub torque_ned: Vector3<f64>,
    /// Rate of the tangential stick-spring elongation [m/s], north/east.
    pub slip_rate_ne: Vector2<f64>,
    /// Rate of the rolling/spinning stick-spring angle [rad/s], NED.
    pub twist_rate_ned: Vector3<f64>,
    /// Normal force [N] (0 when airborne).
    pub normal_n: f64,
}

impl ContactForces {
    /// No contact.
    pub const NONE: Self = Self {
        force_ned: Vector3::new(0.0, 0.0, 0.0),
        torque_ned: Vector3::new(0.0, 0.0, 0.0),
        slip_rate_ne: Vector2::new(0.0, 0.0),
        twist_rate_ned: Vector3::new(0.0, 0.0, 0.0),
        normal_n: 0.0,
    };
}

/// Elongations of the contact's stick springs (integrated with the body state).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ContactState {
    /// Tangential stick-spring elongation at the contact point [m], north/east.
    pub slip_ne_m: Vector2<f64>,
    /// Rolling/spinning stick-spring angle [rad], NED.
    pub twist_ned_rad: Vector3<f64>,
}

/// Fastest eigenvalue magnitude of a spring-damper of natural frequency `w` and ratio `zeta`.
fn fastest_root(w: f64, zeta: f64) -> f64 {
    if zeta > 1.0 {
        w * (zeta + (zeta * zeta - 1.0).sqrt())
    } else {
        w
    }
}

/// Caged sphere on the ground plane z = 0 (NED).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroundContact {
    /// Whether the ground exists.
    pub enabled: bool,
    /// Cage radius [m].
    pub radius_m: f64,
    k_n: f64,
    c_n: f64,
    k_t: f64,
    c_t: f64,
    mu: f64,
    k_r: f64,
    c_r: f64,
    roll_arm_m: f64,
    /// Conservative bound on the fastest contact eigenvalue [rad/s] (step-size check): the
    /// normal root, and twice the tangential one (translation and rotation springs act on the
    /// same contact point).
    pub max_rate_rad_s: f64,
}

impl GroundContact {
    /// Contact model of an airframe; `inertia_kg_m2` is the body inertia tensor.
    pub fn new(a: &Airframe, inertia_kg_m2: &Matrix3<f64>) -> Self {
        let g = &a.ground;
        let m = a.body.mass_kg;
        let r = a.body.cage_radius_m;
        let w_n = std::f64::consts::TAU * g.normal_frequency_hz;
        let w_t = std::f64::consts::TAU * g.tangential_frequency_hz;
        // The contact point moves under a tangential force both by translating and by rolling
        // the sphere about its centre: effective mass 1/(1/m + r²/J), with the smallest
        // principal inertia as the stiffest case.
        let j_min = inertia_kg_m2.symmetric_eigenvalues().min().max(1e-9);
        let m_eff = 1.0 / (1.0 / m + r * r / j_min);
        Self {
            enabled: g.enabled,
            radius_m: r,
            k_n: m * w_n * w_n,
            c_n: 2.0 * g.normal_damping_ratio * m * w_n,
            k_t: m_eff * w_t * w_t,
            c_t: 2.0 * g.tangential_damping_ratio * m_eff * w_t,
            mu: g.friction_coefficient,
            k_r: j_min * w_t * w_t,
            c_r: 2.0 * g.tangential_damping_ratio * j_min * w_t,
            roll_arm_m: g.rolling_resistance_arm_m,
            max_rate_rad_s: fastest_root(w_n, g.normal_damping_ratio)
                .max(2.0 * fastest_root(w_t, g.tangential_damping_ratio)),
        }
    }

    /// Body-origin height z [m, NED] at which the sphere rests under `weight_n` (static
    /// compression of the contact spring).
    pub fn rest_z_m(&self, weight_n: f64) -> f64 {
        -self.radius_m + weight_n / self.k_n
    }

    /// Whether the sphere at `p_ned` touches the ground.
    #[inline]
    pub fn touching(&self, p_ned: &Vector3<f64>) -> bool {
        self.enabled && p_ned.z + self.radius_m > 0.0
    }

    /// Contact forces at position `p_ned`, velocity `v_ned`, world angular rate `omega_ned`,
    /// with stick-spring state `st`.
    #[inline]
    pub fn forces(
        &self,
        p_ned: &Vector3<f64>,
        v_ned: &Vector3<f64>,
        omega_ned: &Vector3<f64>,
        st: &ContactState,
    ) -> ContactForces {
        let pen = p_ned.z + self.radius_m;
        if !self.enabled || pen <= 0.0 {
            return ContactForces::NONE;
        }
        // One-sided: the floor pushes, never pulls.
        let normal = (self.k_n * pen + self.c_n * v_ned.z).max(0.0);
        // Velocity of the cage material at the contact point r_c = (0, 0, r): v + ω × r_c.
        let r = self.radius_m;
        let vt = Vector2::new(v_ned.x + omega_ned.y * r, v_ned.y - omega_ned.x * r);
        let mut ft = -self.k_t * st.slip_ne_m - self.c_t * vt;
        let f_limit = self.mu * normal;
        let ft_norm = ft.norm();
        if ft_norm > f_limit {
            ft *= f_limit / ft_norm;
        }
        let mut tr = -self.k_r * st.twist_ned_rad - self.c_r * omega_ned;
        let t_limit = self.roll_arm_m * normal;
        let tr_norm = tr.norm();
        if tr_norm > t_limit {
            tr *= t_limit / tr_norm;
        }
        let force_ned = Vector3::new(ft.x, ft.y, -normal);
        // r_c × F = (0, 0, r) × (fx, fy, −N) = (−r fy, r fx, 0), plus rolling resistance.
        let torque_ned = Vector3::new(-r * ft.y, r * ft.x, 0.0) + tr;
        ContactForces {
            force_ned,
            torque_ned,
            slip_rate_ne: vt,
            twist_rate_ned: *omega_ned,
            normal_n: normal,
        }
    }

    /// After a step: keep the stick springs within their friction limits (the excess is slip
    /// or rolling), and release them when the sphere has left the ground.
    #[inline]
    pub fn project(&self, st: &mut ContactState, p_ned: &Vector3<f64>, normal_n: f64) {
        if !self.touching(p_ned) || normal_n <= 0.0 {
            *st = ContactState::default();
            return;
        }
        let limit = self.mu * normal_n / self.k_t;
        let n = st.slip_ne_m.norm();
        if n > limit {
            st.slip_ne_m *= limit / n;
        }
        let limit = self.roll_arm_m * normal_n / self.k_r;
        let n = st.twist_ned_rad.norm();
        if n > limit {
            st.twist_ned_rad *= limit / n;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn isa_round_trip_and_sea_level() {
        let atm = Atmosphere::new(&EnvironmentConfig::default());
        assert!((atm.pressure_pa(0.0) - 101_325.0).abs() < 1e-9);
        // ISA table: 1000 m → 89 874.6 Pa, 8.5 °C.
        assert!((atm.pressure_pa(1000.0) - 89_874.6).abs() < 2.0);
        assert!((atm.temperature_c(1000.0) - 8.5).abs() < 1e-9);
        for h in [-50.0, 10.0, 123.4, 2000.0] {
            assert!((atm.pressure_altitude_m(atm.pressure_pa(h)) - h).abs() < 1e-6);
        }
    }

    #[test]
    fn flat_earth_scale_near_home() {
        let geo = GeoProjection::new(&EnvironmentConfig::default());
        let (lat, lon, alt) = geo.to_geodetic(&Vector3::new(1000.0, 1000.0, -5.0));
        // At 28° N a degree of latitude is ≈ 110.8 km and of longitude ≈ 98.3 km.
        assert!(((lat - 28.0653) * 110_800.0 - 1000.0).abs() < 3.0);
        assert!(((lon + 80.6236) * 98_300.0 - 1000.0).abs() < 3.0);
        assert!((alt - 15.0).abs() < 1e-12);
    }
}
