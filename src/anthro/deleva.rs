//! Body-segment inertial parameters after de Leva (1996), "Adjustments to
//! Zatsiorsky-Seluyanov's segment inertia parameters", J Biomech 29(9):1223-1230,
//! Table 4 (adjusted parameters, referenced to joint centres).
//!
//! For each segment and sex the table gives:
//!
//! * the mean segment length in mm of de Leva's sample, between the endpoints named
//!   below; the sample's mean stature is 1741 mm (males, mean mass 73.0 kg) and
//!   1735 mm (females, 61.9 kg). A subject's segment length is that mean length
//!   scaled by `height / mean stature` (so a 1.741 m male gets exactly 281.7 mm of
//!   upper arm);
//! * the segment mass as a fraction of body mass;
//! * the centre-of-mass position as a fraction of the length, from the proximal
//!   endpoint (the first endpoint below);
//! * the radii of gyration about the centre of mass as fractions of the length:
//!   sagittal, transverse, longitudinal.
//!
//! Endpoints (de Leva's abbreviations): upper arm SJC-EJC (shoulder to elbow joint
//! centre), forearm EJC-WJC (elbow to wrist joint centre), hand WJC-MET3 (wrist joint
//! centre to the third metacarpale, the distal end of the 3rd metacarpal), upper trunk
//! SUPR-XYPH (suprasternale = IJ to xiphion = PX).
//!
//! Axes. [`SegmentParams::inertia_about_com`] is `[Ixx, Iyy, Izz]` in the ISB segment
//! frame: X anterior, Y longitudinal (along the segment, pointing proximally), Z
//! medio-lateral. The "sagittal" radius is taken about the antero-posterior axis (X),
//! the "transverse" radius about the medio-lateral axis (Z), the longitudinal one about
//! Y. de Leva's column names leave this open (Gurchiek's `deleva.m` and the reference
//! model `arms14.urdf`, whose arm inertias are exactly these numbers for a 1.71 m,
//! 57.6 kg male, read them the same way); for the upper limb the two transverse radii
//! differ by under 7 % (hand: 20 %), so the choice matters little. The product terms
//! are zero: the segment axes are taken as principal.

use crate::types::Sex;

/// Mean stature of de Leva's male sample, m.
pub const MEAN_STATURE_MALE_M: f64 = 1.741;
/// Mean stature of de Leva's female sample, m.
pub const MEAN_STATURE_FEMALE_M: f64 = 1.735;
/// Mean body mass of de Leva's male sample, kg.
pub const MEAN_MASS_MALE_KG: f64 = 73.0;
/// Mean body mass of de Leva's female sample, kg.
pub const MEAN_MASS_FEMALE_KG: f64 = 61.9;

/// The segments propel uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Segment {
    /// SJC-EJC.
    UpperArm,
    /// EJC-WJC.
    Forearm,
    /// WJC-MET3.
    Hand,
    /// SUPR-XYPH (de Leva's "UPT"), the thorax link of the arm model.
    UpperTrunk,
}

impl Segment {
    pub fn name(self) -> &'static str {
        match self {
            Segment::UpperArm => "upper arm",
            Segment::Forearm => "forearm",
            Segment::Hand => "hand",
            Segment::UpperTrunk => "upper trunk",
        }
    }
    /// de Leva's endpoint abbreviations, proximal first.
    pub fn endpoints(self) -> (&'static str, &'static str) {
        match self {
            Segment::UpperArm => ("SJC", "EJC"),
            Segment::Forearm => ("EJC", "WJC"),
            Segment::Hand => ("WJC", "MET3"),
            Segment::UpperTrunk => ("SUPR", "XYPH"),
        }
    }
}

/// One row of de Leva's Table 4 for one sex.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DeLevaRow {
    /// Mean segment length of the sample, mm.
    pub length_mm: f64,
    /// Segment mass / body mass.
    pub mass_frac: f64,
    /// Centre of mass from the proximal endpoint / length.
    pub com_frac: f64,
    /// Radius of gyration about the antero-posterior axis / length.
    pub r_sag: f64,
    /// Radius of gyration about the medio-lateral axis / length.
    pub r_trans: f64,
    /// Radius of gyration about the longitudinal axis / length.
    pub r_long: f64,
}

// de Leva (1996) J Biomech 29(9):1223-1230, Table 4. Length in mm; mass in % of body
// mass, CM in % of length from the proximal endpoint, radii in % of length, all
// written here as fractions.

/// Male upper arm (SJC-EJC), Table 4: 281.7 mm, 2.71 %, CM 57.72 %, r 28.5 / 26.9 / 15.8 %.
pub const MALE_UPPER_ARM: DeLevaRow =
    DeLevaRow { length_mm: 281.7, mass_frac: 0.0271, com_frac: 0.5772, r_sag: 0.285, r_trans: 0.269, r_long: 0.158 };
/// Male forearm (EJC-WJC), Table 4: 268.9 mm, 1.62 %, CM 45.74 %, r 27.6 / 26.5 / 12.1 %.
pub const MALE_FOREARM: DeLevaRow =
    DeLevaRow { length_mm: 268.9, mass_frac: 0.0162, com_frac: 0.4574, r_sag: 0.276, r_trans: 0.265, r_long: 0.121 };
/// Male hand (WJC-MET3), Table 4: 86.2 mm, 0.61 %, CM 79.00 %, r 62.8 / 51.3 / 40.1 %.
pub const MALE_HAND: DeLevaRow =
    DeLevaRow { length_mm: 86.2, mass_frac: 0.0061, com_frac: 0.7900, r_sag: 0.628, r_trans: 0.513, r_long: 0.401 };
/// Male upper trunk (SUPR-XYPH), Table 4: 170.7 mm, 15.96 %, CM 29.99 %, r 71.6 / 45.4 / 65.9 %.
pub const MALE_UPPER_TRUNK: DeLevaRow =
    DeLevaRow { length_mm: 170.7, mass_frac: 0.1596, com_frac: 0.2999, r_sag: 0.716, r_trans: 0.454, r_long: 0.659 };

/// Female upper arm (SJC-EJC), Table 4: 275.1 mm, 2.55 %, CM 57.54 %, r 27.8 / 26.0 / 14.8 %.
pub const FEMALE_UPPER_ARM: DeLevaRow =
    DeLevaRow { length_mm: 275.1, mass_frac: 0.0255, com_frac: 0.5754, r_sag: 0.278, r_trans: 0.260, r_long: 0.148 };
/// Female forearm (EJC-WJC), Table 4: 264.3 mm, 1.38 %, CM 45.59 %, r 26.1 / 25.7 / 9.4 %.
pub const FEMALE_FOREARM: DeLevaRow =
    DeLevaRow { length_mm: 264.3, mass_frac: 0.0138, com_frac: 0.4559, r_sag: 0.261, r_trans: 0.257, r_long: 0.094 };
/// Female hand (WJC-MET3), Table 4: 78.0 mm, 0.56 %, CM 74.74 %, r 53.1 / 45.4 / 33.5 %.
pub const FEMALE_HAND: DeLevaRow =
    DeLevaRow { length_mm: 78.0, mass_frac: 0.0056, com_frac: 0.7474, r_sag: 0.531, r_trans: 0.454, r_long: 0.335 };
/// Female upper trunk (SUPR-XYPH), Table 4: 142.5 mm, 15.45 %, CM 20.77 %, r 74.6 / 50.2 / 71.8 %.
pub const FEMALE_UPPER_TRUNK: DeLevaRow =
    DeLevaRow { length_mm: 142.5, mass_frac: 0.1545, com_frac: 0.2077, r_sag: 0.746, r_trans: 0.502, r_long: 0.718 };

/// Mean stature of de Leva's sample for `sex`, m.
pub fn mean_stature_m(sex: Sex) -> f64 {
    match sex {
        Sex::Male => MEAN_STATURE_MALE_M,
        Sex::Female => MEAN_STATURE_FEMALE_M,
    }
}

/// The Table 4 row of a segment.
pub fn row(sex: Sex, segment: Segment) -> &'static DeLevaRow {
    match (sex, segment) {
        (Sex::Male, Segment::UpperArm) => &MALE_UPPER_ARM,
        (Sex::Male, Segment::Forearm) => &MALE_FOREARM,
        (Sex::Male, Segment::Hand) => &MALE_HAND,
        (Sex::Male, Segment::UpperTrunk) => &MALE_UPPER_TRUNK,
        (Sex::Female, Segment::UpperArm) => &FEMALE_UPPER_ARM,
        (Sex::Female, Segment::Forearm) => &FEMALE_FOREARM,
        (Sex::Female, Segment::Hand) => &FEMALE_HAND,
        (Sex::Female, Segment::UpperTrunk) => &FEMALE_UPPER_TRUNK,
    }
}

/// de Leva's segment length scaled to a subject of `height_m` (m): mean length ×
/// height / mean stature.
pub fn length_m(sex: Sex, segment: Segment, height_m: f64) -> f64 {
    row(sex, segment).length_mm * 1e-3 * height_m / mean_stature_m(sex)
}

/// Mass and inertia of one segment, SI units.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SegmentParams {
    /// kg.
    pub mass_kg: f64,
    /// Length between the segment's endpoints, m.
    pub length_m: f64,
    /// Centre of mass from the proximal endpoint along the segment, m.
    pub com_from_proximal_m: f64,
    /// Principal moments about the centre of mass, kg·m², `[Ixx, Iyy, Izz]` in the ISB
    /// segment frame (X anterior, Y longitudinal, Z medio-lateral).
    pub inertia_about_com: [f64; 3],
}

/// Parameters of `segment` for a subject of `height_m` (m) and `mass_kg` (kg), with the
/// length scaled from de Leva's mean by stature.
pub fn segment(sex: Sex, segment: Segment, height_m: f64, mass_kg: f64) -> SegmentParams {
    segment_with_length(sex, segment, length_m(sex, segment, height_m), mass_kg)
}

/// Parameters of `segment` with a given (e.g. measured) length in m: mass from the mass
/// fraction, centre of mass and radii of gyration as de Leva's fractions of that length.
pub fn segment_with_length(sex: Sex, segment: Segment, length_m: f64, mass_kg: f64) -> SegmentParams {
    let r = row(sex, segment);
    let m = r.mass_frac * mass_kg;
    let i = |k: f64| m * (k * length_m) * (k * length_m);
    SegmentParams {
        mass_kg: m,
        length_m,
        com_from_proximal_m: r.com_frac * length_m,
        inertia_about_com: [i(r.r_sag), i(r.r_long), i(r.r_trans)],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol
    }

    /// Published Table 4 values (percent), checked against the constants.
    #[test]
    fn table_values_as_published() {
        assert_eq!(MALE_UPPER_ARM.mass_frac, 0.0271);
        assert_eq!(MALE_FOREARM.mass_frac, 0.0162);
        assert_eq!(MALE_HAND.mass_frac, 0.0061);
        assert_eq!(FEMALE_UPPER_ARM.mass_frac, 0.0255);
        assert_eq!(FEMALE_FOREARM.mass_frac, 0.0138);
        assert_eq!(FEMALE_HAND.mass_frac, 0.0056);
        // Sum of one arm: 4.94 % (male), 4.49 % (female) of body mass.
        let arm = |s: Sex| [Segment::UpperArm, Segment::Forearm, Segment::Hand].map(|g| row(s, g).mass_frac);
        assert!(close(arm(Sex::Male).iter().sum::<f64>(), 0.0494, 1e-12));
        assert!(close(arm(Sex::Female).iter().sum::<f64>(), 0.0449, 1e-12));
        // Every fraction is a fraction; CM inside the segment.
        for s in [Sex::Male, Sex::Female] {
            for g in [Segment::UpperArm, Segment::Forearm, Segment::Hand, Segment::UpperTrunk] {
                let r = row(s, g);
                assert!(r.com_frac > 0.0 && r.com_frac < 1.0, "{g:?}");
                for k in [r.r_sag, r.r_trans, r.r_long] {
                    assert!(k > 0.0 && k < 1.0, "{g:?}");
                }
            }
        }
    }

    /// The reference model arms14.urdf (../shared/reference) was built from de Leva
    /// for the paper's mean subject (male, 1.71 m, 57.6 kg): its numbers are an
    /// independent check of the scaling and the axis assignment.
    #[test]
    fn matches_reference_arms14_inertials() {
        let ua = segment(Sex::Male, Segment::UpperArm, 1.71, 57.6);
        assert!(close(ua.mass_kg, 1.56096, 1e-9));
        assert!(close(ua.length_m, 0.276684, 1e-6));
        assert!(close(ua.com_from_proximal_m, 0.159702, 1e-6));
        // arms14 is Z up: its ixx (antero-posterior) = our Ixx, iyy (medio-lateral) =
        // our Izz, izz (longitudinal) = our Iyy.
        assert!(close(ua.inertia_about_com[0], 0.00970621, 1e-8));
        assert!(close(ua.inertia_about_com[2], 0.00864699, 1e-8));
        assert!(close(ua.inertia_about_com[1], 0.00298314, 1e-8));
        let fa = segment(Sex::Male, Segment::Forearm, 1.71, 57.6);
        assert!(close(fa.mass_kg, 0.93312, 1e-9));
        assert!(close(fa.length_m, 0.264112, 1e-6));
        assert!(close(fa.com_from_proximal_m, 0.120805, 1e-6));
        assert!(close(fa.inertia_about_com[0], 0.00495829, 1e-8));
        assert!(close(fa.inertia_about_com[2], 0.00457094, 1e-8));
        assert!(close(fa.inertia_about_com[1], 0.000952982, 1e-9));
        let h = segment(Sex::Male, Segment::Hand, 1.71, 57.6);
        assert!(close(h.mass_kg, 0.35136, 1e-9));
        assert!(close(h.com_from_proximal_m, 0.0668855, 1e-7));
        assert!(close(h.inertia_about_com[0], 0.000993301, 1e-9));
        assert!(close(h.inertia_about_com[2], 0.000662821, 1e-9));
        assert!(close(h.inertia_about_com[1], 0.000404996, 1e-9));
    }

    #[test]
    fn scales_with_height_and_mass() {
        // At de Leva's mean stature the length is the table's mean length.
        assert!(close(length_m(Sex::Male, Segment::UpperArm, 1.741), 0.2817, 1e-12));
        assert!(close(length_m(Sex::Female, Segment::Forearm, 1.735), 0.2643, 1e-12));
        let a = segment(Sex::Female, Segment::Forearm, 1.60, 55.0);
        let b = segment(Sex::Female, Segment::Forearm, 1.92, 110.0);
        // Length ∝ height, mass ∝ mass, inertia ∝ mass × height².
        assert!(close(b.length_m / a.length_m, 1.2, 1e-12));
        assert!(close(b.mass_kg / a.mass_kg, 2.0, 1e-12));
        assert!(close(b.com_from_proximal_m / a.com_from_proximal_m, 1.2, 1e-12));
        for k in 0..3 {
            assert!(close(b.inertia_about_com[k] / a.inertia_about_com[k], 2.0 * 1.44, 1e-12));
        }
        // Female 61.9 kg: forearm 1.38 % = 0.85422 kg.
        let f = segment(Sex::Female, Segment::Forearm, 1.735, 61.9);
        assert!(close(f.mass_kg, 0.85422, 1e-12));
    }

    #[test]
    fn measured_length_keeps_fractions() {
        let s = segment_with_length(Sex::Male, Segment::Hand, 0.1, 80.0);
        assert!(close(s.mass_kg, 0.488, 1e-12));
        assert!(close(s.com_from_proximal_m, 0.079, 1e-12));
        assert!(close(s.inertia_about_com[0], 0.488 * 0.0628 * 0.0628, 1e-15));
        assert!(close(s.inertia_about_com[1], 0.488 * 0.0401 * 0.0401, 1e-15));
        assert!(close(s.inertia_about_com[2], 0.488 * 0.0513 * 0.0513, 1e-15));
    }
}
