//! The seed paper's drag law C_d = (√(Re_c/Re_p) + √C_d∞)² with exact derived quantities.

use glam::DVec2;
use serde::{Deserialize, Serialize};
use std::f64::consts::FRAC_PI_8;

use crate::{DragError, DragLaw, DragRates, Fluid, Grain, GrainConstants};

/// The seed's drag form with parameters (Re_c, C_d∞), and its closed forms.
///
/// Writing w = |u_r|, the force is |F| = (π/8) ρf d² (α √w + β w)² with α = √(Re_c ν/d) and
/// β = √C_d∞, so the drag acceleration is a(w) = K (α√w + βw)² with K = 3ρf/(4ρp d).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PaperForm {
    /// Stokes coefficient Re_c (24 for spheres; ≥ 0).
    pub re_c: f64,
    /// Form-drag coefficient C_d∞ at large Re_p (0.5 for natural grains; ≥ 0).
    pub cd_inf: f64,
}

fn check(field: &'static str, value: f64) -> Result<(), DragError> {
    if value.is_finite() && value >= 0.0 {
        Ok(())
    } else {
        Err(DragError::Invalid {
            field,
            value,
            allowed: "must be a finite number >= 0",
        })
    }
}

impl PaperForm {
    /// Checks Re_c ≥ 0, C_d∞ ≥ 0, not both zero.
    pub fn validate(&self) -> Result<(), DragError> {
        check("re_c", self.re_c)?;
        check("cd_inf", self.cd_inf)?;
        if self.re_c == 0.0 && self.cd_inf == 0.0 {
            return Err(DragError::Invalid {
                field: "re_c",
                value: 0.0,
                allowed: "re_c and cd_inf cannot both be zero (no drag at all)",
            });
        }
        Ok(())
    }

    /// C_d at Re_p.
    #[inline]
    pub fn cd(&self, re_p: f64) -> f64 {
        let s = (self.re_c / re_p).sqrt() + self.cd_inf.sqrt();
        s * s
    }

    /// (α, β) with |F| = (π/8) ρf d² (α√w + βw)².
    #[inline]
    fn alpha_beta(&self, fluid: Fluid, diameter: f64) -> (f64, f64) {
        (
            (self.re_c * fluid.viscosity / diameter).sqrt(),
            self.cd_inf.sqrt(),
        )
    }

    /// |F(w)|.
    #[inline]
    pub fn force_magnitude(&self, w: f64, fluid: Fluid, diameter: f64) -> f64 {
        let (a, b) = self.alpha_beta(fluid, diameter);
        let t = a * w.sqrt() + b * w;
        FRAC_PI_8 * fluid.density * diameter * diameter * t * t
    }

    /// d|F|/dw (exact); finite at w → 0 only without a Stokes part, otherwise it diverges
    /// as w^{-1/2}·0 → the Stokes slope (π/8)ρf d² α² at w = 0.
    #[inline]
    pub fn force_derivative(&self, w: f64, fluid: Fluid, diameter: f64) -> f64 {
        let (a, b) = self.alpha_beta(fluid, diameter);
        let sw = w.sqrt();
        // d/dw (a√w + bw)² = 2(a√w + bw)(a/(2√w) + b) = (a + b√w)(a + 2b√w)
        FRAC_PI_8 * fluid.density * diameter * diameter * (a + b * sw) * (a + 2.0 * b * sw)
    }

    /// τ_p(w) = w/a(w) = 1/(K (α + β√w)²); τ_p(0) is the Stokes time 4 s d²/(3 Re_c ν).
    #[inline]
    pub fn response_time(&self, w: f64, fluid: Fluid, grain: Grain) -> f64 {
        let (a, b) = self.alpha_beta(fluid, grain.diameter);
        let k = 0.75 * fluid.density / (grain.density * grain.diameter);
        let t = a + b * w.max(0.0).sqrt();
        1.0 / (k * t * t)
    }

    /// Exact terminal speed: (α√w + βw)² = (4/3) s d g̃, a quadratic in √w solved in its
    /// cancellation-free form √w = 2c/(α + √(α² + 4βc)), c = √(4 s d g̃/3).
    pub fn settling_velocity(&self, fluid: Fluid, grain: Grain, g_tilde: f64) -> f64 {
        let (a, b) = self.alpha_beta(fluid, grain.diameter);
        let c = (4.0 * grain.density * grain.diameter * g_tilde / (3.0 * fluid.density)).sqrt();
        let y = 2.0 * c / (a + (a * a + 4.0 * b * c).sqrt());
        y * y
    }

    /// Exact solution of dw/dt = −K(α√w + βw)² after time `dt`, starting from `w0`.
    ///
    /// With y = √w, dy/dt = −(K/2) y (α + βy)². Separating variables and writing
    /// ρ = y/y₀, B = βy₀/α (form-drag to Stokes ratio at the start), c = B/(1+B) and
    /// T = α²K dt/2, the solution is ρ = v/(1 + B(1 − v)) with v = e^{−q}, where q ≥ 0 is the
    /// unique root of H(q) = q/(1+B) + c (e^{−q} − 1 + q) − T. H is convex and increasing
    /// with the root in [T, T(1+B)], so Newton from the upper end converges monotonically.
    /// Limits: pure Stokes (β = 0) gives w = w₀e^{−2T}; pure Newton (α = 0) gives
    /// w = w₀/(1 + Kβ²w₀dt).
    pub fn relax_speed(&self, w0: f64, fluid: Fluid, grain: Grain, dt: f64) -> f64 {
        if w0 <= 0.0 || dt <= 0.0 {
            return w0.max(0.0);
        }
        let (a, b) = self.alpha_beta(fluid, grain.diameter);
        let k = 0.75 * fluid.density / (grain.density * grain.diameter);
        // Fast path for steps much shorter than the response time: the third-order Taylor
        // series of the exact flow dw/dt = −A(w), A = K(α√w + βw)²,
        //   w(dt) = w0 − A dt + ½ A A′ dt² − ⅙ (A A′² + A² A″) dt³ + O((A′dt)⁴),
        // with A′ = K(α+βy)(α+2βy), A″ = Kβ(3α+4βy)/(2y), y = √w0. Relative error
        // ≲ (A′dt)⁴/24 < 10⁻¹³ below the switch, and it is monotone there.
        let y = w0.sqrt();
        let aa = k * (a * y + b * w0) * (a * y + b * w0);
        let a1 = k * (a + b * y) * (a + 2.0 * b * y);
        if a1 * dt < 1e-3 {
            let a2 = if b > 0.0 {
                k * b * (3.0 * a + 4.0 * b * y) / (2.0 * y)
            } else {
                0.0
            };
            return w0 - aa * dt + 0.5 * aa * a1 * dt * dt
                - (aa * a1 * a1 + aa * aa * a2) * dt * dt * dt / 6.0;
        }
        if a == 0.0 {
            return w0 / (1.0 + k * b * b * w0 * dt);
        }
        let t = 0.5 * a * a * k * dt;
        if b == 0.0 {
            return w0 * (-2.0 * t).exp();
        }
        let big_b = b * w0.sqrt() / a;
        let one_minus_c = 1.0 / (1.0 + big_b);
        let c = big_b * one_minus_c;
        // e^{-q} - 1 + q, accurate for small q.
        let em1q = |q: f64| {
            if q < 1e-3 {
                q * q * (0.5 - q * (1.0 / 6.0 - q * (1.0 / 24.0 - q / 120.0)))
            } else {
                (-q).exp_m1() + q
            }
        };
        let h = |q: f64| q * one_minus_c + c * em1q(q) - t;
        let mut q = t * (1.0 + big_b);
        // Newton from the right on a convex increasing function: monotone decreasing iterates.
        for _ in 0..100 {
            let hq = h(q);
            if hq <= 0.0 {
                break;
            }
            let dq = hq / (1.0 - c * (-q).exp());
            let next = (q - dq).max(t);
            if next >= q {
                break;
            }
            q = next;
            if dq <= 1e-16 * q {
                break;
            }
        }
        let v = (-q).exp();
        let rho = v / (1.0 + big_b * (-(-q).exp_m1()));
        w0 * rho * rho
    }
}

impl PaperForm {
    /// (c₀, c₁, c₂) with φ(w) = a(w)/w = c₀ + c₁√w + c₂w: c₀ = Kα², c₁ = 2Kαβ, c₂ = Kβ²
    /// (K = 3ρf/(4ρp d)); c₀ is the Stokes rate 1/τ_p(0) = 18 ρf ν Re_c/(24 ρp d²).
    pub fn grain_constants(&self, fluid: Fluid, grain: Grain) -> GrainConstants {
        let (a, b) = self.alpha_beta(fluid, grain.diameter);
        let k = 0.75 * fluid.density / (grain.density * grain.diameter);
        GrainConstants([k * a * a, 2.0 * k * a * b, k * b * b, 0.0])
    }

    /// φ = c₀ + c₁√w + c₂w and λ∥ = da/dw = c₀ + (3/2)c₁√w + 2c₂w from the constants of
    /// [`PaperForm::grain_constants`]: one square root, no division.
    #[inline(always)]
    pub fn rates(c: &GrainConstants, w: f64) -> DragRates {
        let [c0, c1, c2, _] = c.0;
        let sw = w.sqrt();
        DragRates {
            phi: c0 + c1 * sw + c2 * w,
            slope: c0 + 1.5 * c1 * sw + 2.0 * c2 * w,
        }
    }
}

impl DragLaw for PaperForm {
    fn name(&self) -> &'static str {
        "paper-form"
    }
    fn grain_constants(&self, fluid: Fluid, grain: Grain) -> GrainConstants {
        PaperForm::grain_constants(self, fluid, grain)
    }
    #[inline(always)]
    fn rates(&self, w: f64, c: &GrainConstants) -> DragRates {
        PaperForm::rates(c, w)
    }
    #[inline]
    fn drag_coefficient(&self, re_p: f64, _diameter: f64) -> f64 {
        self.cd(re_p)
    }
    #[inline]
    fn force_magnitude(&self, w: f64, fluid: Fluid, diameter: f64) -> f64 {
        PaperForm::force_magnitude(self, w, fluid, diameter)
    }
    #[inline]
    fn force_derivative(&self, w: f64, fluid: Fluid, diameter: f64) -> f64 {
        PaperForm::force_derivative(self, w, fluid, diameter)
    }
    fn response_time(&self, w: f64, fluid: Fluid, grain: Grain) -> f64 {
        PaperForm::response_time(self, w, fluid, grain)
    }
    fn settling_velocity(&self, fluid: Fluid, grain: Grain, g_tilde: f64) -> f64 {
        PaperForm::settling_velocity(self, fluid, grain, g_tilde)
    }
    #[inline]
    fn relax(&self, u_rel: DVec2, fluid: Fluid, grain: Grain, dt: f64) -> DVec2 {
        let w0 = u_rel.length();
        if w0 == 0.0 {
            return u_rel;
        }
        u_rel * (self.relax_speed(w0, fluid, grain, dt) / w0)
    }
}

macro_rules! delegate_to_form {
    ($ty:ty, $name:literal, |$s:ident, $d:ident| $form:expr) => {
        impl DragLaw for $ty {
            fn name(&self) -> &'static str {
                $name
            }
            fn grain_constants(&self, fluid: Fluid, grain: Grain) -> GrainConstants {
                let ($s, $d) = (self, grain.diameter);
                $form.grain_constants(fluid, grain)
            }
            #[inline(always)]
            fn rates(&self, w: f64, c: &GrainConstants) -> DragRates {
                PaperForm::rates(c, w)
            }
            #[inline]
            fn drag_coefficient(&self, re_p: f64, diameter: f64) -> f64 {
                let ($s, $d) = (self, diameter);
                $form.cd(re_p)
            }
            #[inline]
            fn force_magnitude(&self, w: f64, fluid: Fluid, diameter: f64) -> f64 {
                let ($s, $d) = (self, diameter);
                $form.force_magnitude(w, fluid, diameter)
            }
            #[inline]
            fn force_derivative(&self, w: f64, fluid: Fluid, diameter: f64) -> f64 {
                let ($s, $d) = (self, diameter);
                $form.force_derivative(w, fluid, diameter)
            }
            fn response_time(&self, w: f64, fluid: Fluid, grain: Grain) -> f64 {
                let ($s, $d) = (self, grain.diameter);
                $form.response_time(w, fluid, grain)
            }
            fn settling_velocity(&self, fluid: Fluid, grain: Grain, g_tilde: f64) -> f64 {
                let ($s, $d) = (self, grain.diameter);
                $form.settling_velocity(fluid, grain, g_tilde)
            }
            #[inline]
            fn relax(&self, u_rel: DVec2, fluid: Fluid, grain: Grain, dt: f64) -> DVec2 {
                let ($s, $d) = (self, grain.diameter);
                DragLaw::relax(&$form, u_rel, fluid, grain, dt)
            }
        }
    };
}

/// The seed's standard drag, C_d = (√(Re_c/Re_p) + √C_d∞)², defaults Re_c = 24 and
/// C_d∞ = 0.5 "close to those for spherical grains (Camenen 2007)". The seed's drag-law
/// experiments are `Spherical(re_c: 6 | 24 | 96, cd_inf: 0.0)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Spherical {
    /// Stokes coefficient Re_c (dimensionless, ≥ 0; default 24).
    pub re_c: f64,
    /// Form-drag coefficient C_d∞ (dimensionless, ≥ 0; default 0.5).
    pub cd_inf: f64,
}

impl Default for Spherical {
    fn default() -> Self {
        Self {
            re_c: 24.0,
            cd_inf: 0.5,
        }
    }
}

impl Spherical {
    /// The parameters as a [`PaperForm`].
    pub fn form(&self) -> PaperForm {
        PaperForm {
            re_c: self.re_c,
            cd_inf: self.cd_inf,
        }
    }
    /// Validates the parameters.
    pub fn validate(&self) -> Result<(), DragError> {
        self.form().validate()
    }
}
delegate_to_form!(Spherical, "spherical", |s, _d| s.form());

/// Stokes drag only: C_d = Re_c/Re_p (C_d∞ = 0), default Re_c = 24. The idealised law of
/// the seed's threshold proof (its assumption 1).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StokesOnly {
    /// Stokes coefficient Re_c (dimensionless, > 0; default 24).
    pub re_c: f64,
}

impl Default for StokesOnly {
    fn default() -> Self {
        Self { re_c: 24.0 }
    }
}

impl StokesOnly {
    /// The parameters as a [`PaperForm`].
    pub fn form(&self) -> PaperForm {
        PaperForm {
            re_c: self.re_c,
            cd_inf: 0.0,
        }
    }
    /// Validates the parameters (Re_c > 0).
    pub fn validate(&self) -> Result<(), DragError> {
        if !(self.re_c.is_finite() && self.re_c > 0.0) {
            return Err(DragError::Invalid {
                field: "re_c",
                value: self.re_c,
                allowed: "must be a finite number > 0",
            });
        }
        Ok(())
    }
}
delegate_to_form!(StokesOnly, "stokes-only", |s, _d| s.form());

/// Rarefied-gas drag: the seed's form with Re_c = 24/f_Kn, f_Kn = 1 + Kn[2.49 +
/// 0.84 exp(−1.74/Kn)] (Crowe et al. 2012), and the grain's own Knudsen number
/// Kn_p = λ/d_p.
///
/// In a scene, `RarefiedKnudsen()` takes Kn from the environment (a gas preset); give
/// `knudsen: Some(1.5)` to set Kn at the median diameter explicitly.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RarefiedKnudsen {
    /// Knudsen number λ/d at the median diameter d (dimensionless, ≥ 0). `None`: taken from
    /// the environment when the scene is resolved.
    pub knudsen: Option<f64>,
    /// Median diameter d in the units of the diameters passed to the law (1 internally).
    pub median_diameter: f64,
    /// Form-drag coefficient C_d∞ (default 0.5).
    pub cd_inf: f64,
}

impl Default for RarefiedKnudsen {
    fn default() -> Self {
        Self {
            knudsen: None,
            median_diameter: 1.0,
            cd_inf: 0.5,
        }
    }
}

impl RarefiedKnudsen {
    /// A law with Knudsen number `kn` at median diameter 1 (internal units).
    pub fn new(kn: f64, cd_inf: f64) -> Self {
        Self {
            knudsen: Some(kn),
            median_diameter: 1.0,
            cd_inf,
        }
    }
    /// Re_c = 24/f_Kn for a grain of diameter `diameter`.
    #[inline]
    pub fn re_c(&self, diameter: f64) -> f64 {
        let kn = self.knudsen.unwrap_or(0.0) * self.median_diameter / diameter;
        24.0 / saltus_units::knudsen_correction(kn)
    }
    /// The equivalent [`PaperForm`] for a grain of diameter `diameter`.
    #[inline]
    pub fn form(&self, diameter: f64) -> PaperForm {
        PaperForm {
            re_c: self.re_c(diameter),
            cd_inf: self.cd_inf,
        }
    }
    /// Validates the parameters; Kn must have been resolved.
    pub fn validate(&self) -> Result<(), DragError> {
        match self.knudsen {
            None => {
                return Err(DragError::Invalid {
                    field: "knudsen",
                    value: f64::NAN,
                    allowed: "RarefiedKnudsen needs a Knudsen number: give `knudsen: Some(..)` or an environment with gas properties (speed of sound)",
                });
            }
            Some(kn) => check("knudsen", kn)?,
        }
        check("cd_inf", self.cd_inf)?;
        if !(self.median_diameter.is_finite() && self.median_diameter > 0.0) {
            return Err(DragError::Invalid {
                field: "median_diameter",
                value: self.median_diameter,
                allowed: "must be a finite number > 0",
            });
        }
        Ok(())
    }
}
delegate_to_form!(RarefiedKnudsen, "rarefied-knudsen", |s, d| s.form(d));
