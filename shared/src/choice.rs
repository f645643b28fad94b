//! Named choices: the enums a user picks by name (policies, communication models,
//! schedules, ...), each with its command-line name and a one-line description taken from
//! its doc comment, so that front ends can list, parse and print them without this crate
//! depending on a command-line library (the launcher adapts [`Choice`] to clap).
//!
//! [`choice_enum!`](crate::choice_enum) declares such an enum once: the variants, their
//! names and their docs, with serde names equal to the command-line names.

/// An enum picked by name.
pub trait Choice: Copy + Send + Sync + 'static {
    /// Every variant, in declaration order.
    const ALL: &'static [Self];

    /// The name used on the command line, in JSON and in result files.
    fn name(self) -> &'static str;

    /// A one-line description (the variant's doc comment).
    fn about(self) -> &'static str;

    /// The variant called `name`, if any (exact match).
    fn from_name(name: &str) -> Option<Self> {
        Self::ALL.iter().copied().find(|c| c.name() == name)
    }

    /// Every name, in declaration order.
    fn names() -> Vec<&'static str> {
        Self::ALL.iter().map(|c| c.name()).collect()
    }
}

/// Declares an enum of named choices: `Variant => "name",` per variant, each with its doc
/// comment. Generates the enum (with `Debug`, `Clone`, `Copy`, `PartialEq`, `Eq`, `Hash`
/// and serde under the same names), inherent `name()` and `ALL`, [`Choice`] and
/// `Display` (the name).
#[macro_export]
macro_rules! choice_enum {
    (
        $(#[$meta:meta])*
        $vis:vis enum $ty:ident {
            $(
                $(#[doc = $doc:literal])*
                $variant:ident => $name:literal,
            )+
        }
    ) => {
        $(#[$meta])*
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
        $vis enum $ty {
            $(
                $(#[doc = $doc])*
                #[serde(rename = $name)]
                $variant,
            )+
        }

        impl $ty {
            /// Every variant, in declaration order.
            pub const ALL: &'static [Self] = &[$(Self::$variant),+];

            /// The name used on the command line, in JSON and in result files.
            pub fn name(self) -> &'static str {
                match self {
                    $(Self::$variant => $name,)+
                }
            }
        }

        impl $crate::choice::Choice for $ty {
            const ALL: &'static [Self] = <$ty>::ALL;

            fn name(self) -> &'static str {
                <$ty>::name(self)
            }

            fn about(self) -> &'static str {
                match self {
                    $(Self::$variant => concat!($($doc),*).trim_ascii(),)+
                }
            }
        }

        impl std::fmt::Display for $ty {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.write_str(self.name())
            }
        }
    };
}

#[cfg(test)]
mod tests {
    use super::Choice;

    crate::choice_enum! {
        /// A test enum.
        pub enum Fruit {
            /// A red or green fruit,
            /// on two lines.
            Apple => "apple",
            /// Yellow.
            BigBanana => "big-banana",
        }
    }

    #[test]
    fn names_docs_serde_and_display_agree() {
        assert_eq!(Fruit::names(), vec!["apple", "big-banana"]);
        assert_eq!(Fruit::from_name("big-banana"), Some(Fruit::BigBanana));
        assert_eq!(Fruit::from_name("Apple"), None);
        assert_eq!(Fruit::Apple.about(), "A red or green fruit, on two lines.");
        assert_eq!(Fruit::BigBanana.to_string(), "big-banana");
        assert_eq!(
            serde_json::to_string(&Fruit::BigBanana).expect("json"),
            "\"big-banana\""
        );
        let back: Fruit = serde_json::from_str("\"apple\"").expect("parse");
        assert_eq!(back, Fruit::Apple);
    }
}
