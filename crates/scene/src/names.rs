//! Unique, human-readable object names.

use std::collections::HashSet;

/// Hands out names, appending `#2`, `#3`, … to repeats so every name is unique.
#[derive(Clone, Debug, Default)]
pub struct NameTable {
    taken: HashSet<String>,
}

impl NameTable {
    /// A table that already holds `names`.
    pub fn with_names<'a>(names: impl IntoIterator<Item = &'a str>) -> Self {
        Self {
            taken: names.into_iter().map(str::to_owned).collect(),
        }
    }

    /// `base` if unused, else the first free `base#k` for k = 2, 3, …
    pub fn unique(&mut self, base: &str) -> String {
        let base = if base.trim().is_empty() {
            "object"
        } else {
            base
        };
        if self.taken.insert(base.to_owned()) {
            return base.to_owned();
        }
        (2..)
            .map(|k| format!("{base}#{k}"))
            .find(|n| self.taken.insert(n.clone()))
            .expect("an unbounded range always yields a free name")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn repeats_get_suffixes() {
        let mut t = NameTable::default();
        assert_eq!(t.unique("a"), "a");
        assert_eq!(t.unique("a"), "a#2");
        assert_eq!(t.unique("a#2"), "a#2#2");
        assert_eq!(t.unique("a"), "a#3");
        assert_eq!(t.unique(""), "object");
    }
}
