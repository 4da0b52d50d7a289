//! The parser of every integer flag: a whole number within the flag's range, or an error naming
//! the flag and the range (clap's own says only "number too large to fit in target type" for
//! 2⁶⁴, and the settings' TOML layer "u64 value was too large" from 2⁶³ on, naming neither).

use std::ffi::OsStr;

use clap::builder::TypedValueParser;
use clap::error::ErrorKind;

/// A `usize` flag between `lo` and `hi` (inclusive).
#[derive(Clone, Copy, Debug)]
pub struct Bounded {
    lo: usize,
    hi: usize,
}

/// The value parser of an integer flag between `lo` and `hi`.
pub const fn bounded(lo: usize, hi: usize) -> Bounded {
    Bounded { lo, hi }
}

impl TypedValueParser for Bounded {
    type Value = usize;

    fn parse_ref(&self, cmd: &clap::Command, arg: Option<&clap::Arg>, value: &OsStr) -> Result<usize, clap::Error> {
        let text = value.to_string_lossy();
        match text.trim().parse::<u128>() {
            Ok(v) if (self.lo as u128..=self.hi as u128).contains(&v) => Ok(v as usize),
            _ => {
                let name = arg.map_or("the value".to_string(), |a| a.to_string());
                let msg = format!(
                    "invalid value '{text}' for '{name}': a whole number from {} to {}\n",
                    self.lo, self.hi
                );
                Err(clap::Error::raw(ErrorKind::ValueValidation, msg).with_cmd(cmd))
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser, Debug)]
    struct Args {
        #[arg(long, value_parser = bounded(1, 64))]
        width: usize,
    }

    #[test]
    fn out_of_range_and_too_large_values_name_the_flag_and_its_range() {
        assert_eq!(Args::try_parse_from(["x", "--width", "64"]).unwrap().width, 64);
        for bad in [
            "0",
            "65",
            "-1",
            "9223372036854775808",
            "18446744073709551616",
            "1e3",
            "x",
        ] {
            let err = Args::try_parse_from(["x".to_string(), format!("--width={bad}")])
                .unwrap_err()
                .to_string();
            assert!(err.contains("--width"), "{bad}: {err}");
            assert!(err.contains("a whole number from 1 to 64"), "{bad}: {err}");
            assert!(err.contains(bad), "{bad}: {err}");
        }
    }
}
