//! Kinematics of a transport condition predicted from the seed's laws: hop height, launch
//! and impact speeds, hop time and length, transported mass and grains in flight.
//!
//! These are order-of-magnitude predictions for choosing a run's domain and numerics before
//! it runs (campaign sizing, contact stiffness), not results. Internal units throughout:
//! lengths in d, times in √(d/g̃), velocities in √(g̃d), masses per bed area in ρp d.
//! `d_star` is the D* of the run's drag law (√(24 s/Re_c) d⁺, or (Dgeneral) √f_Kn √s d⁺).
//!
//! Tags as in the reference notes: \[C\] from the seed, \[R\] our reasoning.
//!
//! **Known inconsistency.** The product of [`transported_mass`] and [`grain_speed`],
//! M V = (Θ − Θt)/0.6 · 1.75 s^{1/3} = 2.9 s^{1/3}(Θ − Θt), is 1.7× the seed's own (Q),
//! 1.7 s^{1/3}(Θ − Θt): c_V comes from the grains of the reconstructed threshold *orbits*,
//! which fly faster than the mean of all the transported mass (reptating and rolling grains
//! included), while M = (Θ − Θt)/μ_b counts all of it. For sizing this errs on known sides:
//! the hop length (from V) is long, so boxes are long enough; the grains in flight (from M,
//! counted by the runs only above z_s + 1 d) are optimistic, so a run's measured in-flight
//! count can fall below the campaign's `grains_in_flight` (each run reports it).

use super::{ThresholdLaw, f_s, hop_height_over_d};

/// Bed friction coefficient μ_b = τ_g(0)/p_g(0) near the threshold (physics notes §5.6:
/// μ = 0.63 in Pähtz & Durán 2020; §5.2: 0.57–0.68 from reconstructed threshold orbits).
pub const BED_FRICTION: f64 = 0.6;

/// Coefficient c_V of the characteristic grain speed V_t = c_V s^{1/3} √(g̃d): the seed's
/// V_t ∝ s^{1/3} √(g̃d), with c_V the middle of the 1.4–2.1 that the reconstructed
/// threshold orbits give (physics notes §5.2).
pub const GRAIN_SPEED_COEFF: f64 = 1.75;

/// Mass of a median grain in ρp d³ (π/6); with the quasi-2D slab depth d this is also the
/// mass per unit length of one grain per d of bed.
const GRAIN_MASS: f64 = std::f64::consts::FRAC_PI_6;

fn d_plus(s: f64, ga: f64) -> f64 {
    (ga * ga / s).cbrt()
}

/// The predicted cessation threshold Θ_t of (Utgeneral) with the simulation fit (16, 1.6):
/// Θ_t = u⁺²_{*t}/(s d⁺) with u⁺_{*t} = √f_s · 1.6 max[(D*/16)^{−1/2}, (D*/16)^{1/2}] \[C\].
pub fn threshold_theta(s: f64, ga: f64, d_star: f64) -> f64 {
    let u = ThresholdLaw::SIMULATIONS.general(s, d_star);
    u * u / (s * d_plus(s, ga))
}

/// The predicted hop height (v_z²)‾_t/g̃ in d near the threshold: (delta_vs),
/// u⁺_{*t} (v_z⁺²)‾_t = 1.5 v_s⁺^{3/4} with v_s⁺ = D*²/18 \[C\] and u⁺_{*t} the best estimate of
/// the actual threshold, (Utgeneral) (16, 1.6), as in the seed-law table of the physics notes
/// §6.4 (`laws::predict` uses (Ut); the two differ by √f_s, 3 % at s = 2000). Calibrated on
/// saltation; below 1 d it only says "bedload".
pub fn hop_height(s: f64, ga: f64, d_star: f64) -> f64 {
    hop_height_over_d(
        ThresholdLaw::SIMULATIONS.general(s, d_star),
        d_star,
        d_plus(s, ga),
    )
}

/// Vertical launch speed w of a ballistic hop (no drag) whose time-averaged v_z² is
/// `hop_height` g̃: v_z falls linearly from w to −w, so the time average of v_z² is w²/3 and
/// w = √(3 g̃ h) \[R\]. In √(g̃d) for `hop_height` in d.
pub fn launch_speed(hop_height: f64) -> f64 {
    (3.0 * hop_height.max(0.0)).sqrt()
}

/// Duration 2w/g̃ of the ballistic hop of [`launch_speed`], in √(d/g̃) \[R\].
pub fn hop_time(hop_height: f64) -> f64 {
    2.0 * launch_speed(hop_height)
}

/// Apex w²/(2g̃) = 1.5 h of the ballistic hop of [`launch_speed`], in d \[R\].
pub fn peak_height(hop_height: f64) -> f64 {
    1.5 * hop_height.max(0.0)
}

/// Characteristic horizontal grain speed near the threshold, V_t = c_V s^{1/3} √(g̃d)
/// ([`GRAIN_SPEED_COEFF`]; the seed's V_t ∝ s^{1/3}√(g̃d), independent of Ga) [C form, R
/// coefficient].
pub fn grain_speed(s: f64) -> f64 {
    GRAIN_SPEED_COEFF * s.cbrt()
}

/// How much faster grains move above the threshold: reading (Qgeneral),
/// Q/(ρp d √(g̃d)) = 1.7 s^{1/3}(Θ − Θt)[1 + (13 f_s/1.7)(Θ − Θt)], as Q = M V with
/// M ∝ Θ − Θt, the speed grows by the bracket \[R\]. 1 at and below the threshold.
pub fn speed_factor(s: f64, theta: f64, theta_t: f64) -> f64 {
    1.0 + 13.0 * f_s(s) / 1.7 * (theta - theta_t).max(0.0)
}

/// Predicted hop length V T in d: [`grain_speed`] × [`speed_factor`] × [`hop_time`] \[R\].
pub fn hop_length(s: f64, ga: f64, theta: f64, d_star: f64) -> f64 {
    let h = hop_height(s, ga, d_star);
    grain_speed(s) * speed_factor(s, theta, threshold_theta(s, ga, d_star)) * hop_time(h)
}

/// Expected impact speed |v↓| in √(g̃d): the horizontal grain speed
/// [`grain_speed`] × [`speed_factor`] combined with the vertical impact speed w of the
/// ballistic hop ([`launch_speed`] of [`hop_height`]), |v↓| = √(V² + w²) \[R\].
///
/// Against the impact speeds of the reconstructed periodic threshold orbits (physics notes
/// §6.4, at Θ → Θt): s = 2000, Ga = 10: 23.4 (orbits 21–28); s = 5·10⁴, Ga = 2 and 10: 65.8
/// and 66.7 (57–76); Mars, s = 2.5·10⁵, Ga = 1: 112 (89–117); Pluto, s = 10⁷, Ga = 0.2: 379
/// (235–274, i.e. 1.4–1.6× high: at s = 10⁷ the s^{1/3} speed overestimates, which is the safe
/// side for choosing a contact stiffness).
pub fn expected_impact_speed(s: f64, ga: f64, theta: f64, d_star: f64) -> f64 {
    let w = launch_speed(hop_height(s, ga, d_star));
    let v = grain_speed(s) * speed_factor(s, theta, threshold_theta(s, ga, d_star));
    (v * v + w * w).sqrt()
}

/// Transported mass per bed area M ≈ (Θ − Θt)/μ_b in ρp d: the grain-borne stress at the
/// bed τ − τt carried by grains of weight M g̃ with friction μ_b ([`BED_FRICTION`];
/// physics notes §5.6, M* = (Θ − Θt)/μ) \[C\]. 0 at and below the threshold.
pub fn transported_mass(theta: f64, theta_t: f64) -> f64 {
    (theta - theta_t).max(0.0) / BED_FRICTION
}

/// Grains in flight in a quasi-2D box of length `length` d (slab depth d):
/// M L d/(π d³/6) \[R\]; physics notes §7.4: ≈ 3000 (Θ − Θt) for L = 1000 d.
pub fn grains_in_flight(theta: f64, theta_t: f64, length: f64) -> f64 {
    transported_mass(theta, theta_t) * length / GRAIN_MASS
}

/// The box length in d that holds `n` grains in flight (inverse of [`grains_in_flight`]);
/// infinite at or below the threshold.
pub fn length_for_grains_in_flight(n: f64, theta: f64, theta_t: f64) -> f64 {
    let m = transported_mass(theta, theta_t);
    if m > 0.0 {
        n * GRAIN_MASS / m
    } else {
        f64::INFINITY
    }
}

/// Everything above for one condition.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Kinematics {
    /// Predicted threshold Θ_t ((Utgeneral), (16, 1.6)).
    pub theta_t: f64,
    /// Hop height (v_z²)‾_t/g̃ (d).
    pub hop_height: f64,
    /// Apex of the ballistic hop (d).
    pub peak_height: f64,
    /// Launch speed w (√(g̃d)).
    pub launch_speed: f64,
    /// Hop time (√(d/g̃)).
    pub hop_time: f64,
    /// Horizontal grain speed V_t × speed factor (√(g̃d)).
    pub grain_speed: f64,
    /// Hop length (d).
    pub hop_length: f64,
    /// Expected impact speed (√(g̃d)).
    pub impact_speed: f64,
    /// Transported mass per bed area (ρp d).
    pub transported_mass: f64,
}

impl Kinematics {
    /// The predicted kinematics of condition (s, Ga, Θ) with the drag law's D*.
    pub fn of(s: f64, ga: f64, theta: f64, d_star: f64) -> Self {
        let theta_t = threshold_theta(s, ga, d_star);
        let h = hop_height(s, ga, d_star);
        let v = grain_speed(s) * speed_factor(s, theta, theta_t);
        Self {
            theta_t,
            hop_height: h,
            peak_height: peak_height(h),
            launch_speed: launch_speed(h),
            hop_time: hop_time(h),
            grain_speed: v,
            hop_length: v * hop_time(h),
            impact_speed: expected_impact_speed(s, ga, theta, d_star),
            transported_mass: transported_mass(theta, theta_t),
        }
    }
}
