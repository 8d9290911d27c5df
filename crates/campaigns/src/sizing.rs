//! Domain sizing that follows the physics: a run's periodic length L, height H and bed
//! depth are chosen from the seed's laws for its condition (`saltus_analysis::laws::kinematics`)
//! unless the campaign fixes them.
//!
//! The rule (constants are [`Sizing`] fields; defaults in brackets):
//!
//! * **L** = max(L_flight, L_hops, `min_length` \[60 d\]), rounded up to 10 d, capped at
//!   `max_length` \[none\]:
//!   L_flight holds `grains_in_flight` \[30\] grains in flight, N = M L/(π/6) with the
//!   transported mass M = (Θ − Θt)/μ_b (μ_b = 0.6), Θ − Θt at least
//!   `near_threshold_floor` \[0.1\] × Θt (the rule has no finite answer at the threshold);
//!   L_hops = `hop_lengths` \[3\] predicted hop lengths V T (V = 1.75 s^{1/3} √(g̃d) × the
//!   (Qgeneral) speed factor, T = 2√(3h)).
//! * **bed layers** = max(`min_bed_layers` \[10\], `bed_safety` \[2\] × (½ v↓²)^{1/3} + M/(π/6)),
//!   rounded up: the depth of a gravity-regime crater of a 2D impact of energy ½ m v↓²
//!   (lifting ~D² grains by ~D takes ~D³ m g̃ d) at the expected impact speed v↓, times a
//!   safety factor, plus the layers the transported mass takes out of the bed. This gives
//!   14 layers on Earth, 27 at s = 5·10⁴ (Ga = 2) and 38 on Mars (at 2 Θt; `saltus sweep
//!   --dry-run`), near the physics notes' ≥ 15 (≥ 30 for s ≥ 10⁴) mobile layers (§7.3, §8)
//!   but one to three layers short of them at the first two.
//! * **H** = bed layers + max(`height_over_hop` \[5\] × h, `min_height_above_bed` \[20 d\]),
//!   rounded up to 5 d, with h the predicted hop height (v_z²)‾_t/g̃ (physics notes §2.5:
//!   the top at ≥ 5× the hop height).
//!
//! Every run records what was chosen and why ([`SizingRecord`], `sizing.json`).

use serde::{Deserialize, Serialize};

use saltus_analysis::laws::kinematics::{self, Kinematics};
use saltus_coupling::Scene;

/// How one domain dimension is chosen.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub enum Size {
    /// From the physics rule (the default).
    #[default]
    Auto,
    /// As in the base scene.
    Base,
    /// This value (d, or layers).
    Fixed(f64),
}

/// The sizing rule's settings (see the module documentation).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Sizing {
    /// Periodic length L.
    pub length: Size,
    /// Domain height H.
    pub height: Size,
    /// Mobile bed layers.
    pub bed_layers: Size,
    /// Grains in flight the box must hold (≥ 1).
    pub grains_in_flight: f64,
    /// Predicted hop lengths the box must hold (≥ 0).
    pub hop_lengths: f64,
    /// Smallest L (d).
    pub min_length: f64,
    /// Largest L (d); `None`: no cap.
    pub max_length: Option<f64>,
    /// Height above the bed in predicted hop heights.
    pub height_over_hop: f64,
    /// Smallest height above the bed (d).
    pub min_height_above_bed: f64,
    /// Fewest mobile bed layers.
    pub min_bed_layers: f64,
    /// Safety factor on the impact crater depth.
    pub bed_safety: f64,
    /// Smallest (Θ − Θt)/Θt used in the grains-in-flight rule.
    pub near_threshold_floor: f64,
}

impl Default for Sizing {
    fn default() -> Self {
        Self {
            length: Size::Auto,
            height: Size::Auto,
            bed_layers: Size::Auto,
            grains_in_flight: 30.0,
            hop_lengths: 3.0,
            min_length: 60.0,
            max_length: None,
            height_over_hop: 5.0,
            min_height_above_bed: 20.0,
            min_bed_layers: 10.0,
            bed_safety: 2.0,
            near_threshold_floor: 0.1,
        }
    }
}

/// One chosen dimension: its value, the rule that set it and the numbers behind it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Choice {
    /// The value (d, or layers).
    pub value: f64,
    /// Which rule set it: `grains_in_flight`, `hop_lengths`, `min_length`, `max_length`,
    /// `impact_crater`, `min_bed_layers`, `hop_height`, `min_height_above_bed`, `fixed`,
    /// `base`.
    pub rule: String,
    /// The candidates in words.
    pub why: String,
}

/// What the sizing chose for a run and why.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SizingRecord {
    /// Periodic length (d).
    pub length: Choice,
    /// Domain height (d).
    pub height: Choice,
    /// Mobile bed layers.
    pub bed_layers: Choice,
    /// The predicted kinematics used (`None` when no rule needed them or without a flow).
    pub kinematics: Option<Kinematics>,
    /// Predicted grains in flight in the chosen box.
    pub grains_in_flight: Option<f64>,
    /// The rule's settings.
    pub settings: Sizing,
}

impl Sizing {
    /// Checks the settings; errors name the field.
    pub fn validate(&self) -> Result<(), crate::CampaignError> {
        let bad = |field: &str, v: f64, allowed: &str| crate::CampaignError::Invalid {
            field: format!("sizing.{field}"),
            value: format!("{v}"),
            allowed: allowed.into(),
        };
        for (f, s) in [
            ("length", self.length),
            ("height", self.height),
            ("bed_layers", self.bed_layers),
        ] {
            if let Size::Fixed(v) = s
                && !(v.is_finite() && v > 0.0)
            {
                return Err(bad(f, v, "Fixed(..) must be a finite number > 0"));
            }
        }
        let pos = [
            ("grains_in_flight", self.grains_in_flight),
            ("min_length", self.min_length),
            ("height_over_hop", self.height_over_hop),
            ("min_height_above_bed", self.min_height_above_bed),
            ("min_bed_layers", self.min_bed_layers),
            ("bed_safety", self.bed_safety),
            ("near_threshold_floor", self.near_threshold_floor),
        ];
        for (f, v) in pos {
            if !(v.is_finite() && v > 0.0) {
                return Err(bad(f, v, "must be a finite number > 0"));
            }
        }
        if !(self.hop_lengths.is_finite() && self.hop_lengths >= 0.0) {
            return Err(bad("hop_lengths", self.hop_lengths, "must be >= 0"));
        }
        if let Some(m) = self.max_length
            && !(m.is_finite() && m >= self.min_length)
        {
            return Err(bad("max_length", m, "must be finite and >= min_length"));
        }
        Ok(())
    }

    /// Sizes `scene` for condition (s, Ga, Θ) with its drag law's D* (`None`: no flow or
    /// no Stokes drag, then Auto falls back to the base scene's value).
    pub fn apply(
        &self,
        scene: &mut Scene,
        s: f64,
        ga: f64,
        theta: f64,
        d_star: Option<f64>,
    ) -> SizingRecord {
        let k = d_star.map(|ds| Kinematics::of(s, ga, theta, ds));
        let fixed = |v: f64| Choice {
            value: v,
            rule: "fixed".into(),
            why: "fixed by the campaign".into(),
        };
        let base = |v: f64, why: &str| Choice {
            value: v,
            rule: "base".into(),
            why: why.into(),
        };
        let no_flow =
            "no flow or no Stokes drag: the physics rule does not apply; base scene value";
        // bed first: the height builds on it
        let bed = match (self.bed_layers, &k) {
            (Size::Fixed(v), _) => fixed(v),
            (Size::Base, _) => base(scene.domain.bed_layers, "base scene value"),
            (Size::Auto, None) => base(scene.domain.bed_layers, no_flow),
            (Size::Auto, Some(k)) => {
                let crater = (0.5 * k.impact_speed * k.impact_speed).cbrt();
                let eroded = k.transported_mass / std::f64::consts::FRAC_PI_6;
                let want = self.bed_safety * crater + eroded;
                let (value, rule) = if want >= self.min_bed_layers {
                    (want.ceil(), "impact_crater")
                } else {
                    (self.min_bed_layers.ceil(), "min_bed_layers")
                };
                Choice {
                    value,
                    rule: rule.into(),
                    why: format!(
                        "{:.3} x crater depth (v_impact^2/2)^(1/3) = {:.3} d at v_impact = {:.3} sqrt(g~ d), plus {:.3} layers in transport; at least {}",
                        self.bed_safety, crater, k.impact_speed, eroded, self.min_bed_layers
                    ),
                }
            }
        };
        let height = match (self.height, &k) {
            (Size::Fixed(v), _) => fixed(v),
            (Size::Base, _) => base(scene.domain.height, "base scene value"),
            (Size::Auto, None) => base(scene.domain.height, no_flow),
            (Size::Auto, Some(k)) => {
                let hop = self.height_over_hop * k.hop_height;
                let (above, rule) = if hop >= self.min_height_above_bed {
                    (hop, "hop_height")
                } else {
                    (self.min_height_above_bed, "min_height_above_bed")
                };
                Choice {
                    value: ((bed.value + above) / 5.0).ceil() * 5.0,
                    rule: rule.into(),
                    why: format!(
                        "bed {} layers + max({} x hop height {:.3} d, {} d), rounded up to 5 d",
                        bed.value, self.height_over_hop, k.hop_height, self.min_height_above_bed
                    ),
                }
            }
        };
        let length = match (self.length, &k) {
            (Size::Fixed(v), _) => fixed(v),
            (Size::Base, _) => base(scene.domain.length, "base scene value"),
            (Size::Auto, None) => base(scene.domain.length, no_flow),
            (Size::Auto, Some(k)) => {
                let floor = (1.0 + self.near_threshold_floor) * k.theta_t;
                let th = theta.max(floor);
                let l_flight =
                    kinematics::length_for_grains_in_flight(self.grains_in_flight, th, k.theta_t);
                let l_hops = self.hop_lengths * k.hop_length;
                let mut cands = [
                    (l_flight, "grains_in_flight"),
                    (l_hops, "hop_lengths"),
                    (self.min_length, "min_length"),
                ];
                cands.sort_by(|a, b| b.0.total_cmp(&a.0));
                let (mut value, mut rule) = ((cands[0].0 / 10.0).ceil() * 10.0, cands[0].1);
                if let Some(m) = self.max_length
                    && value > m
                {
                    value = m;
                    rule = "max_length";
                }
                Choice {
                    value,
                    rule: rule.into(),
                    why: format!(
                        "max({} grains in flight: {:.1} d (M = {:.4e} rho_p d at Theta - Theta_t = {:.4e}), {} hop lengths of {:.1} d: {:.1} d, min {} d), rounded up to 10 d{}",
                        self.grains_in_flight,
                        l_flight,
                        kinematics::transported_mass(th, k.theta_t),
                        th - k.theta_t,
                        self.hop_lengths,
                        k.hop_length,
                        l_hops,
                        self.min_length,
                        self.max_length
                            .map_or(String::new(), |m| format!(", capped at {m} d"))
                    ),
                }
            }
        };
        scene.domain.length = length.value;
        scene.domain.height = height.value;
        scene.domain.bed_layers = bed.value;
        let in_flight = k
            .as_ref()
            .map(|k| kinematics::grains_in_flight(theta, k.theta_t, length.value));
        SizingRecord {
            length,
            height,
            bed_layers: bed,
            kinematics: k,
            grains_in_flight: in_flight,
            settings: self.clone(),
        }
    }
}
