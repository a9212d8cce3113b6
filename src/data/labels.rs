//! Labels for both problems: mortality, and GRU-D's four-task problem.

use super::outcomes::Outcome;

/// Task names, in label order.
pub const TASKS: [&str; 4] = ["in_hospital_death", "length_of_stay_lt_3", "cardiac_icutype_le_2", "surgical_icutype_2_or_4"];

/// `[in-hospital death, Length_of_stay < 3, ICUType <= 2, ICUType in {2, 4}]` as 0/1.
///
/// An unknown length of stay (-1) counts as not < 3 (MODELS.md). `icu_type` is the
/// record's ICUType (NaN if not recorded, which makes both ICU labels 0; set-a always
/// records it).
pub fn labels_for(outcome: &Outcome, icu_type: f32) -> [f32; 4] {
    let b = |x: bool| if x { 1.0 } else { 0.0 };
    let los = outcome.length_of_stay;
    let icu = icu_type.round();
    [
        b(outcome.in_hospital_death),
        b((0.0..3.0).contains(&los)),
        b(icu_type.is_finite() && icu <= 2.0),
        b(icu == 2.0 || icu == 4.0),
    ]
}

/// True when the length of stay is unknown (-1, or any negative value).
pub fn los_unknown(outcome: &Outcome) -> bool {
    outcome.length_of_stay < 0.0
}
