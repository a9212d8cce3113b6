//! Channel names, their order and the plausibility range of every variable.
//!
//! PhysioNet 2012 records use 42 parameter names: six general descriptors recorded at
//! 00:00 (RecordID, Age, Gender, Height, ICUType, Weight) and 37 time series (Weight is
//! both a descriptor and a series). The model input has D = 41 channels: the 37 series
//! in MODELS.md order, then the static descriptors Age, Gender, Height and ICUType.
//! RecordID is the record's id, not a channel.

/// The 37 time series, in MODELS.md order.
pub const SERIES: [&str; 37] = [
    "ALP", "ALT", "AST", "Albumin", "BUN", "Bilirubin", "Cholesterol", "Creatinine", "DiasABP",
    "FiO2", "GCS", "Glucose", "HCO3", "HCT", "HR", "K", "Lactate", "MAP", "MechVent", "Mg",
    "NIDiasABP", "NIMAP", "NISysABP", "Na", "PaCO2", "PaO2", "Platelets", "RespRate", "SaO2",
    "SysABP", "Temp", "TroponinI", "TroponinT", "Urine", "WBC", "Weight", "pH",
];

/// The static descriptors that enter as observations at t = 0, after the series.
pub const STATIC: [&str; 4] = ["Age", "Gender", "Height", "ICUType"];

/// Number of series channels.
pub const NUM_SERIES: usize = SERIES.len();
/// Number of model input channels (D = 41).
pub const NUM_CHANNELS: usize = SERIES.len() + STATIC.len();
/// Number of parameter names a record may contain (42: the 41 channels + RecordID).
pub const NUM_PARAMETERS: usize = NUM_CHANNELS + 1;

/// Channel index of Weight (a series that is also a descriptor at 00:00).
pub const WEIGHT: usize = 35;
/// Channel index of Age.
pub const AGE: usize = NUM_SERIES;
/// Channel index of Gender.
pub const GENDER: usize = NUM_SERIES + 1;
/// Channel index of Height.
pub const HEIGHT: usize = NUM_SERIES + 2;
/// Channel index of ICUType.
pub const ICUTYPE: usize = NUM_SERIES + 3;

/// What a parameter name refers to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Param {
    RecordId,
    Channel(usize),
}

/// All 41 channel names in input order.
pub fn channel_names() -> Vec<String> {
    SERIES.iter().chain(STATIC.iter()).map(|s| s.to_string()).collect()
}

/// Name of channel `c`.
pub fn channel_name(c: usize) -> &'static str {
    if c < NUM_SERIES {
        SERIES[c]
    } else {
        STATIC[c - NUM_SERIES]
    }
}

/// Looks a parameter name up (exact, case-sensitive, as PhysioNet writes them).
pub fn lookup(name: &str) -> Option<Param> {
    if name == "RecordID" {
        return Some(Param::RecordId);
    }
    if let Some(i) = SERIES.iter().position(|s| *s == name) {
        return Some(Param::Channel(i));
    }
    STATIC.iter().position(|s| *s == name).map(|i| Param::Channel(NUM_SERIES + i))
}

/// True for channels where -1 means "not recorded" (the descriptors, Weight included).
pub fn minus_one_is_missing(c: usize) -> bool {
    c == WEIGHT || c >= NUM_SERIES
}

/// Inclusive plausibility range per channel, in the units PhysioNet uses. A value outside
/// becomes missing and is counted in the report.
///
/// The limits are physiological limits wide enough to keep every believable extreme of an
/// ICU population and drop clear recording errors only (measured on set-a): negative
/// temperatures (24 values; Temp in [15, 45] C), pH recorded x100 (pH in [6.5, 8.0]; such
/// values are dropped, not converted), heights that are not in cm (Height in [100, 250]),
/// weights below 20 kg, potassium above 12 mmol/L (haemolysed samples), PaCO2/PaO2 near 0
/// (not blood gas values). Pressures and rates keep 0 (asystole, disconnected line as
/// charted). Binary and categorical variables keep their defined values only.
pub const RANGES: [(f32, f32); NUM_CHANNELS] = [
    (0.0, 5000.0),   // ALP IU/L
    (0.0, 20000.0),  // ALT IU/L
    (0.0, 20000.0),  // AST IU/L
    (0.5, 8.0),      // Albumin g/dL
    (0.0, 300.0),    // BUN mg/dL
    (0.0, 80.0),     // Bilirubin mg/dL
    (10.0, 1000.0),  // Cholesterol mg/dL
    (0.0, 40.0),     // Creatinine mg/dL
    (0.0, 300.0),    // DiasABP mmHg
    (0.21, 1.0),     // FiO2 fraction
    (3.0, 15.0),     // GCS
    (10.0, 2000.0),  // Glucose mg/dL
    (0.0, 60.0),     // HCO3 mmol/L
    (5.0, 80.0),     // HCT %
    (0.0, 300.0),    // HR bpm
    (1.0, 12.0),     // K mmol/L
    (0.0, 40.0),     // Lactate mmol/L
    (0.0, 300.0),    // MAP mmHg
    (0.0, 1.0),      // MechVent 0/1
    (0.0, 10.0),     // Mg mmol/L
    (0.0, 300.0),    // NIDiasABP mmHg
    (0.0, 300.0),    // NIMAP mmHg
    (0.0, 300.0),    // NISysABP mmHg
    (90.0, 200.0),   // Na mmol/L
    (5.0, 200.0),    // PaCO2 mmHg
    (10.0, 800.0),   // PaO2 mmHg
    (0.0, 2000.0),   // Platelets 1000/uL
    (0.0, 100.0),    // RespRate /min
    (0.0, 100.0),    // SaO2 %
    (0.0, 300.0),    // SysABP mmHg
    (15.0, 45.0),    // Temp C
    (0.0, 100.0),    // TroponinI ug/L
    (0.0, 50.0),     // TroponinT ug/L
    (0.0, 20000.0),  // Urine mL
    (0.0, 500.0),    // WBC 1000/uL
    (20.0, 300.0),   // Weight kg
    (6.5, 8.0),      // pH
    (0.0, 120.0),    // Age years
    (0.0, 1.0),      // Gender 0 female, 1 male
    (100.0, 250.0),  // Height cm
    (1.0, 4.0),      // ICUType 1..4
];

/// True when `v` is within channel `c`'s plausibility range.
pub fn plausible(c: usize, v: f32) -> bool {
    let (lo, hi) = RANGES[c];
    v >= lo && v <= hi
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_unique_and_indices_match() {
        let names = channel_names();
        assert_eq!(names.len(), 41);
        let mut s = names.clone();
        s.sort();
        s.dedup();
        assert_eq!(s.len(), 41);
        assert_eq!(channel_name(WEIGHT), "Weight");
        assert_eq!(channel_name(AGE), "Age");
        assert_eq!(channel_name(ICUTYPE), "ICUType");
        assert_eq!(lookup("RecordID"), Some(Param::RecordId));
        assert_eq!(lookup("HR"), Some(Param::Channel(14)));
        assert_eq!(lookup("Height"), Some(Param::Channel(HEIGHT)));
        assert_eq!(lookup("hr"), None);
        for (lo, hi) in RANGES {
            assert!(lo < hi);
        }
    }
}
