//! The command-line side of [`shared::choice::Choice`]: a clap value parser that accepts
//! a choice's names, lists them with their descriptions in `--help`, and suggests the
//! valid names on a typo, so that `shared` needs no command-line library.

use clap::builder::{PossibleValue, PossibleValuesParser, TypedValueParser};
use shared::choice::Choice;

/// A value parser for the choice `T` (`#[arg(value_parser = choice::<T>())]`).
pub fn choice<T: Choice>() -> impl TypedValueParser<Value = T> {
    let values = T::ALL
        .iter()
        .map(|c| PossibleValue::new(c.name()).help(c.about()));
    PossibleValuesParser::new(values).try_map(|name: String| {
        T::from_name(&name).ok_or_else(|| format!("unknown value {name:?}"))
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;
    use shared::config::{PolicyKind, WakeMode};

    #[derive(Debug, Parser)]
    struct Cli {
        #[arg(long, value_parser = choice::<PolicyKind>(), default_value_t = PolicyKind::Nf)]
        policy: PolicyKind,
        #[arg(long, value_parser = choice::<PolicyKind>(), value_delimiter = ',')]
        policies: Vec<PolicyKind>,
        #[arg(long, value_parser = choice::<WakeMode>())]
        wake: Option<WakeMode>,
    }

    #[test]
    fn parses_names_lists_and_defaults_and_refuses_unknown_names() {
        let cli = Cli::try_parse_from([
            "x",
            "--policies",
            "dme-drl,nf-sector",
            "--wake",
            "every-tick",
        ])
        .expect("parses");
        assert_eq!(cli.policy, PolicyKind::Nf);
        assert_eq!(cli.policies, vec![PolicyKind::DmeDrl, PolicyKind::NfSector]);
        assert_eq!(cli.wake, Some(WakeMode::EveryTick));
        let err = Cli::try_parse_from(["x", "--policy", "dme_drl"]).expect_err("refused");
        assert_eq!(err.kind(), clap::error::ErrorKind::InvalidValue);
        let text = err.to_string();
        assert!(
            text.contains("dme-drl") && text.contains("nf-sector"),
            "{text}"
        );
    }

    #[test]
    fn help_lists_every_name_with_its_description() {
        use clap::CommandFactory;
        let help = Cli::command().render_long_help().to_string();
        for p in PolicyKind::ALL {
            assert!(help.contains(p.name()), "{} missing from\n{help}", p.name());
        }
        assert!(help.contains("Nearest frontier"), "{help}");
    }
}
