//! Test support shared by the drag-law tests here and the workspace's
//! `tests/drag_integration.rs` (which includes this file by path).

use saltus_drag_laws::{PaperForm, RarefiedKnudsen, Spherical, StokesOnly};

/// The laws every drag test runs over, in their closed form: the seed's spherical law at
/// (Re_c, C_d∞) = (24, 0.5) and its drag-law experiments (6, 0) and (96, 0), Stokes drag
/// alone, and the rarefied law at Kn = 1.
pub fn laws() -> Vec<(&'static str, PaperForm)> {
    vec![
        ("Spherical(24, 0.5)", Spherical::default().form()),
        (
            "Spherical(6, 0)",
            Spherical {
                re_c: 6.0,
                cd_inf: 0.0,
            }
            .form(),
        ),
        (
            "Spherical(96, 0)",
            Spherical {
                re_c: 96.0,
                cd_inf: 0.0,
            }
            .form(),
        ),
        ("StokesOnly(24)", StokesOnly::default().form()),
        (
            "RarefiedKnudsen(Kn = 1)",
            RarefiedKnudsen::new(1.0, 0.5).form(1.0),
        ),
    ]
}
