//! A suggestion for a mistyped long flag.
//!
//! clap suggests a flag whose name has a Jaro similarity above 0.7 to the one typed. A
//! swap of two letters in a short name falls below it (`pgn` against `png`: 0.56, since
//! Jaro matches letters of a three-letter name only at the same place), so clap finds
//! nothing; and as `build` takes positional inputs, its only tip is then "to pass
//! '--pgn' as a value, use '-- --pgn'". Here the flags of the command that was typed
//! are compared by optimal string alignment distance (Damerau–Levenshtein, where a
//! swap of two neighbours is one edit): a flag within one edit (two for names of seven
//! letters or more) is suggested, and the `--` tip is dropped, as clap drops it for a
//! flag it finds itself.

use clap::error::{ContextKind, ContextValue, ErrorKind};

/// `err` with a suggested flag when it is an unknown long flag of the command named in
/// `args` (the command line without the program name) and one of that command's flags
/// is near enough; otherwise `err` unchanged.
pub(super) fn suggest_flag(
    mut err: clap::Error,
    cmd: &clap::Command,
    args: &[String],
) -> clap::Error {
    if err.kind() != ErrorKind::UnknownArgument || err.get(ContextKind::SuggestedArg).is_some() {
        return err;
    }
    let Some(ContextValue::String(typed)) = err.get(ContextKind::InvalidArg) else {
        return err;
    };
    let Some(name) = typed.strip_prefix("--") else {
        return err;
    };
    let name = name.split('=').next().unwrap_or(name).to_string();
    let Some(best) = nearest_flag(&name, subcommand_of(cmd, args)) else {
        return err;
    };
    err.insert(
        ContextKind::SuggestedArg,
        ContextValue::String(format!("--{best}")),
    );
    err.insert(ContextKind::Suggested, ContextValue::StyledStrs(Vec::new()));
    err
}

/// The (sub)command the arguments name: the deepest subcommand among them.
fn subcommand_of<'a>(cmd: &'a clap::Command, args: &[String]) -> &'a clap::Command {
    let mut cmd = cmd;
    for a in args.iter().filter(|a| !a.starts_with('-')) {
        match cmd.find_subcommand(a) {
            Some(sub) => cmd = sub,
            None => break,
        }
    }
    cmd
}

/// The long flag of `cmd` nearest `name`, if within the edits allowed for its length
/// (ties: the first in the command's order).
fn nearest_flag(name: &str, cmd: &clap::Command) -> Option<String> {
    let allowed = if name.chars().count() >= 7 { 2 } else { 1 };
    cmd.get_arguments()
        .filter(|a| !a.is_hide_set())
        .filter_map(|a| a.get_long())
        .chain(["help"])
        .map(|long| (osa_distance(name, long), long))
        .filter(|&(d, _)| d <= allowed)
        .min_by_key(|&(d, _)| d)
        .map(|(_, long)| long.to_string())
}

/// Optimal string alignment distance: insertions, deletions, substitutions and swaps
/// of two neighbouring letters, each one edit.
fn osa_distance(a: &str, b: &str) -> usize {
    let a: Vec<char> = a.chars().collect();
    let b: Vec<char> = b.chars().collect();
    // d[i][j]: the distance between a[..i] and b[..j].
    let mut d = vec![vec![0usize; b.len() + 1]; a.len() + 1];
    for (i, row) in d.iter_mut().enumerate() {
        row[0] = i;
    }
    d[0] = (0..=b.len()).collect();
    for i in 1..=a.len() {
        for j in 1..=b.len() {
            let cost = usize::from(a[i - 1] != b[j - 1]);
            let mut v = (d[i - 1][j] + 1)
                .min(d[i][j - 1] + 1)
                .min(d[i - 1][j - 1] + cost);
            if i > 1 && j > 1 && a[i - 1] == b[j - 2] && a[i - 2] == b[j - 1] {
                v = v.min(d[i - 2][j - 2] + 1);
            }
            d[i][j] = v;
        }
    }
    d[a.len()][b.len()]
}

#[cfg(test)]
mod tests {
    use super::osa_distance;

    #[test]
    fn a_swap_is_one_edit() {
        assert_eq!(osa_distance("pgn", "png"), 1);
        assert_eq!(osa_distance("svg", "svg"), 0);
        assert_eq!(osa_distance("out-dri", "out-dir"), 1);
        assert_eq!(osa_distance("png", "dxf"), 3);
        assert_eq!(osa_distance("", "png"), 3);
    }
}
