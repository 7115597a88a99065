//! The small domain types every floor shares: [`Side`] (with its names, suffixes and the
//! sagittal mirror), [`Sex`] (selects the de Leva table) and [`Interface`] (lever or handrim).
//! They are plain values with no I/O, so the readers, the models, the measurement algorithms,
//! the simulator and the config can all use them without importing one another.

use serde::{Deserialize, Serialize};

/// A body or chair side. Serialized as `"right"` / `"left"` (pipeline.toml, JSON reports).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[serde(rename_all = "snake_case")]
pub enum Side {
    Left,
    Right,
}

impl Side {
    /// Right first: the order of propel's two-element per-side arrays (index 0 = right).
    pub const BOTH: [Side; 2] = [Side::Right, Side::Left];

    /// `"right"` / `"left"`.
    pub fn name(self) -> &'static str {
        match self {
            Side::Right => "right",
            Side::Left => "left",
        }
    }

    /// `"r"` / `"l"`: the suffix of per-side channel names (`hand_force_r`, `lever_angle_l`).
    pub fn letter(self) -> &'static str {
        match self {
            Side::Right => "r",
            Side::Left => "l",
        }
    }

    /// `"_r"` / `"_l"`: the suffix of joint, link and frame names (`elbow_flex_r`).
    pub fn suffix(self) -> &'static str {
        match self {
            Side::Right => "_r",
            Side::Left => "_l",
        }
    }

    /// `"R"` / `"L"`: the prefix of marker names (`RAC`, `LAC`).
    pub fn prefix(self) -> &'static str {
        match self {
            Side::Right => "R",
            Side::Left => "L",
        }
    }

    /// The other side.
    pub fn other(self) -> Side {
        match self {
            Side::Right => Side::Left,
            Side::Left => Side::Right,
        }
    }

    /// Index in a per-side array ordered as [`Side::BOTH`]: 0 right, 1 left.
    pub fn index(self) -> usize {
        match self {
            Side::Right => 0,
            Side::Left => 1,
        }
    }

    /// +1 for the right side (its lateral direction is ISB +Z), −1 for the left.
    pub fn lateral_sign(self) -> f64 {
        match self {
            Side::Right => 1.0,
            Side::Left => -1.0,
        }
    }

    /// The side named by a `"right"` / `"left"` text (as in file metadata); None otherwise.
    pub fn from_name(s: &str) -> Option<Side> {
        match s {
            "right" => Some(Side::Right),
            "left" => Some(Side::Left),
            _ => None,
        }
    }
}

/// Mirror image of a point or a force (a polar vector) in the sagittal plane: ISB z negated.
pub fn mirror_point(p: [f64; 3]) -> [f64; 3] {
    [p[0], p[1], -p[2]]
}

/// Mirror image of a rotation axis or a moment (an axial vector) in the sagittal plane: x and y
/// negated.
pub fn mirror_axis(a: [f64; 3]) -> [f64; 3] {
    [-a[0], -a[1], a[2]]
}

/// Selects the de Leva (1996) segment table.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Sex {
    Male,
    Female,
}

/// How a trial propels the chair.
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "snake_case")]
pub enum Interface {
    /// A lever with a one-way clutch to the wheel (the paper's chair).
    Lever,
    /// The handrim (SmartWheel recordings).
    Handrim,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn side_names_and_mirror() {
        assert_eq!(Side::BOTH.map(Side::letter), ["r", "l"]);
        assert_eq!(Side::Left.other(), Side::Right);
        assert_eq!(Side::from_name(Side::Left.name()), Some(Side::Left));
        assert_eq!(Side::from_name("up"), None);
        assert_eq!(Side::BOTH.map(Side::index), [0, 1]);
        // Mirroring twice is the identity; a point and an axis mirror differently.
        let v = [1.0, 2.0, 3.0];
        assert_eq!(mirror_point(mirror_point(v)), v);
        assert_eq!(mirror_point(v), [1.0, 2.0, -3.0]);
        assert_eq!(mirror_axis(v), [-1.0, -2.0, 3.0]);
        assert_eq!(
            toml::to_string(&std::collections::BTreeMap::from([("s", Side::Right)])).unwrap(),
            "s = \"right\"\n"
        );
    }
}
