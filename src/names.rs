//! One spelling for every value of the core's named enums (model, local
//! frame, joint kind, units, point kind, synthetic chain kind, glTF up
//! axis, body method, reweight kind).
//!
//! Each enum lists its values in `ALL` and spells them with `as_str`; its
//! `FromStr` accepts exactly those spellings (through `parse`) and its
//! `Serialize` writes them (reports, `Joint`, `FitOptions`), so the
//! Python module, the command line, reports and files all use the same
//! words. Lenient readings of what files contain (`Units::parse`: "mm",
//! "millimetres", any case) stay with the readers.

use crate::error::{Error, Result};

/// An enum whose values have one name each.
pub trait Named: Copy + Sized + 'static {
    /// What a value is, for messages: "model", "joint kind".
    const WHAT: &'static str;
    /// Every value, in the order messages list them.
    const ALL: &'static [Self];
    /// The one spelling of this value.
    fn name(self) -> &'static str;

    /// The spellings as a message lists them: `'rigid', 'weighted', 'quadratic'`.
    fn expected() -> String {
        Self::ALL
            .iter()
            .map(|v| format!("'{}'", v.name()))
            .collect::<Vec<_>>()
            .join(", ")
    }
}

/// The value spelled `s`, or an `InvalidInput` error listing the spellings.
pub fn parse<T: Named>(s: &str) -> Result<T> {
    T::ALL
        .iter()
        .copied()
        .find(|v| v.name() == s)
        .ok_or_else(|| {
            Error::invalid(format!(
                "unknown {} {s:?}: expected one of {}",
                T::WHAT,
                T::expected()
            ))
        })
}

/// `impl Named`, `FromStr` (through `parse`) and `Serialize` (as the
/// spelling) for an enum that already has an inherent `as_str`.
macro_rules! named {
    ($t:ty, $what:literal, [$($v:expr),+ $(,)?]) => {
        impl $crate::names::Named for $t {
            const WHAT: &'static str = $what;
            const ALL: &'static [Self] = &[$($v),+];
            fn name(self) -> &'static str {
                <$t>::as_str(self)
            }
        }
        impl std::str::FromStr for $t {
            type Err = $crate::error::Error;
            fn from_str(s: &str) -> $crate::error::Result<Self> {
                $crate::names::parse(s)
            }
        }
        impl serde::Serialize for $t {
            fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
                s.serialize_str(<$t>::as_str(*self))
            }
        }
    };
}
pub(crate) use named;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::capture::{PointKind, Units};
    use crate::fit::{LocalFrame, Model};
    use crate::joints::JointKind;
    use crate::synth::chain::ChainKind;

    fn round_trip<T: Named + PartialEq + std::fmt::Debug + serde::Serialize>() {
        for v in T::ALL {
            assert_eq!(parse::<T>(v.name()).unwrap(), *v);
            assert_eq!(serde_json::to_value(v).unwrap(), v.name());
        }
        let e = parse::<T>("nonsense").unwrap_err().to_string();
        assert!(e.contains(T::WHAT) && e.contains("\"nonsense\""), "{e}");
        assert!(e.contains(&T::expected()), "{e}");
    }

    #[test]
    fn every_spelling_parses_back() {
        round_trip::<Model>();
        round_trip::<LocalFrame>();
        round_trip::<JointKind>();
        round_trip::<Units>();
        round_trip::<PointKind>();
        round_trip::<ChainKind>();
        round_trip::<crate::export::gltf::UpAxis>();
        round_trip::<crate::kinematic::ReweightKind>();
        round_trip::<crate::body_skeleton::BodyMethod>();
    }

    #[test]
    fn message_lists_the_spellings() {
        let e: Error = "cubic".parse::<Model>().unwrap_err();
        assert_eq!(
            e.to_string(),
            "unknown model \"cubic\": expected one of 'rigid', 'weighted', 'quadratic'"
        );
        // One spelling: aliases and other cases are not accepted.
        assert!("Rigid".parse::<Model>().is_err());
        assert!("ball".parse::<JointKind>().is_err());
        assert!("millimetres".parse::<Units>().is_err());
        assert_eq!(Units::parse("Millimetres"), Some(Units::Millimetres));
    }
}
