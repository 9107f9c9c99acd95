//! Command-line options: `--name value` pairs, `--flag`s and positional arguments, each
//! checked against what the command knows, with errors that name the option.

/// Command options: `--name value` pairs and `--flag`s, each known to the command.
pub struct Options<'a> {
    command: &'a str,
    args: &'a [String],
}

impl<'a> Options<'a> {
    /// Fails on any option the command does not know.
    pub fn new(command: &'a str, args: &'a [String], valued: &[&str], flags: &[&str]) -> Result<Options<'a>, String> {
        Options::parse(command, args, valued, flags, false)
    }

    /// As `new`, also accepting positional arguments (anything not starting with `--`).
    pub fn with_positional(command: &'a str, args: &'a [String], valued: &[&str], flags: &[&str]) -> Result<Options<'a>, String> {
        Options::parse(command, args, valued, flags, true)
    }

    fn parse(command: &'a str, args: &'a [String], valued: &[&str], flags: &[&str], positional: bool) -> Result<Options<'a>, String> {
        let mut i = 0;
        while i < args.len() {
            let a = args[i].as_str();
            if valued.contains(&a) {
                if i + 1 >= args.len() {
                    return Err(format!("{a} needs a value"));
                }
                i += 2;
            } else if flags.contains(&a) || (positional && !a.starts_with("--")) {
                i += 1;
            } else {
                return Err(format!("{command}: unexpected argument {a:?} (see rpnet-gpu help)"));
            }
        }
        Ok(Options { command, args })
    }

    /// The value of an option; given twice, the last one counts (as in most tools).
    pub fn value(&self, name: &str) -> Option<&'a str> {
        self.args.iter().rposition(|a| a == name).and_then(|i| self.args.get(i + 1)).map(String::as_str)
    }

    pub fn flag(&self, name: &str) -> bool {
        self.args.iter().any(|a| a == name)
    }

    pub fn required(&self, name: &str) -> Result<&'a str, String> {
        self.value(name).ok_or_else(|| format!("{} needs {name}", self.command))
    }

    pub fn number<T: std::str::FromStr>(&self, name: &str, default: T) -> Result<T, String> {
        match self.value(name) {
            None => Ok(default),
            Some(v) => v.parse().map_err(|_| format!("{name} expects a number, got {v:?}")),
        }
    }
}

impl<'a> Options<'a> {
    /// The arguments that are neither options nor their values, in order.
    pub fn positional(&self, valued: &[&str]) -> Vec<&'a str> {
        let mut out = Vec::new();
        let mut i = 0;
        while i < self.args.len() {
            let a = self.args[i].as_str();
            if valued.contains(&a) {
                i += 2;
            } else {
                if !a.starts_with("--") {
                    out.push(a);
                }
                i += 1;
            }
        }
        out
    }

    /// A number option that is only set when given.
    pub fn maybe<T: std::str::FromStr>(&self, name: &str) -> Result<Option<T>, String> {
        match self.value(name) {
            None => Ok(None),
            Some(v) => v.parse().map(Some).map_err(|_| format!("{name} expects a number, got {v:?}")),
        }
    }
}
