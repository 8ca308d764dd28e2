//! Run profiles as data: every size, step count and learning rate of every family, in TOML.
//!
//! `profiles/quick.toml` (seconds; CI and tests), `profiles/default.toml` (the committed table
//! run) and `profiles/paper.toml` (the paper's network sizes) are built in; `--profile FILE`
//! reads a user profile and `--set section.key=value` (repeatable) overrides one key. A
//! profile holds three top-level keys (`goal_tasks`, `rni_tasks`, `seeds`), an optional
//! `base = "NAME|FILE"` whose keys it overrides, and one table per registry name (a learner or
//! an inference phase, e.g. `[fb]`, `[sf]`, `[dqn.q]`), plus `[morl]` for `urlab morl` and
//! `[env]` for the dynamics (`slip`, [`crate::env::EnvParams`]; omitted when at its default).
//!
//! A section is owned by its family's params type: every key the section does not give takes
//! the type's `Default` (the defaults live in the type, next to their measured justification),
//! then the merged table is deserialised with `deny_unknown_fields`, checked by the type's
//! [`ParamGuard`] and handed to the family's constructor ([`FromParams::new`], which checks
//! again), the only way to build a learner or a phase. A [`ParamError`] names only its field;
//! [`Profile::param_error`] places it at the section and key.
//! The registry resolves and validates every section before anything trains
//! (`registry::check_profile`); an unknown section or key, a value of the wrong type or a bad
//! value is an error naming the file, line, section and key. `urlab reproduce --dry-run`
//! prints the resolved profile (defaults filled in).
//!
//! Optional values (`Option` fields) are written as a number (or name) or the string
//! `"none"`, through [`opt`], so every resolved key is explicit.

use crate::error::{Error, Result};
use crate::params::{ParamError, ParamGuard};
use serde::Serialize;
use serde::de::DeserializeOwned;
use std::collections::BTreeMap;
use std::path::Path;

/// A learner or an inference phase built from its profile section: `Params` is the section's
/// type (defaults in its `Default`, rules in its [`ParamGuard`]), `new` the validating
/// constructor. Every family builds the same way: `from_checked` is called only on params
/// that passed [`ParamGuard::validate`].
pub trait FromParams: Sized {
    type Params: ParamGuard + Serialize + DeserializeOwned + Default;
    /// Builds from params that passed their check.
    fn from_checked(params: Self::Params) -> Self;
    /// Checks `params`, then builds.
    fn new(params: Self::Params) -> std::result::Result<Self, ParamError> {
        params.validate()?;
        Ok(Self::from_checked(params))
    }
}

/// The params of a family without knobs: its section must be empty.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct NoParams {}

impl ParamGuard for NoParams {
    fn validate(&self) -> std::result::Result<(), ParamError> {
        Ok(())
    }
}

/// Where a key of a profile came from: a file and line, or a `--set` override.
#[derive(Clone, Debug, PartialEq)]
struct Origin {
    file: String,
    line: Option<usize>,
}

impl std::fmt::Display for Origin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.line {
            Some(l) => write!(f, "{} line {l}", self.file),
            None => write!(f, "{}", self.file),
        }
    }
}

/// A resolved profile: the top-level knobs and the raw tables of its sections.
#[derive(Clone, Debug)]
pub struct Profile {
    /// Built-in name, or the stem of the user's file (names the output directory).
    pub name: String,
    /// Goal tasks per seed (0 = the whole suite, one per free cell).
    pub goal_tasks: usize,
    /// RNI tasks per seed (0 = the whole committed suite).
    pub rni_tasks: usize,
    /// Seeds per row.
    pub seeds: usize,
    sections: BTreeMap<String, toml::Table>,
    /// Origin of every `(section, top-level key)` and of every section header.
    origins: BTreeMap<(String, String), Origin>,
    /// The file the profile was read from (for errors about a section as a whole).
    file: String,
}

const TOP_KEYS: [&str; 4] = ["base", "goal_tasks", "rni_tasks", "seeds"];

impl Profile {
    /// The built-in profiles, their files embedded in the binary.
    pub const NAMES: [&'static str; 3] = ["quick", "default", "paper"];

    fn builtin(name: &str) -> Option<&'static str> {
        match name {
            "quick" => Some(include_str!("../profiles/quick.toml")),
            "default" => Some(include_str!("../profiles/default.toml")),
            "paper" => Some(include_str!("../profiles/paper.toml")),
            _ => None,
        }
    }

    /// The quick profile (`profiles/quick.toml`).
    pub fn quick() -> Self {
        Self::by_name("quick").expect("profiles/quick.toml is valid")
    }
    /// The default profile (`profiles/default.toml`).
    pub fn default_profile() -> Self {
        Self::by_name("default").expect("profiles/default.toml is valid")
    }
    /// The paper profile (`profiles/paper.toml`).
    pub fn paper() -> Self {
        Self::by_name("paper").expect("profiles/paper.toml is valid")
    }

    /// A built-in profile by name, or a TOML file by path.
    pub fn by_name(name_or_file: &str) -> Result<Self> {
        Self::load(name_or_file, 0)
    }

    fn load(name_or_file: &str, depth: usize) -> Result<Self> {
        if depth > 8 {
            return Err(Error::Input(format!(
                "profile {name_or_file:?}: `base` chain deeper than 8 (a cycle?)"
            )));
        }
        if let Some(text) = Self::builtin(name_or_file) {
            let file = format!("profiles/{name_or_file}.toml");
            return Self::parse(text, &file, name_or_file, depth);
        }
        let path = Path::new(name_or_file);
        if !path.exists() {
            return Err(Error::param(
                "profile",
                "name",
                format!(
                    "{name_or_file:?} is neither a built-in profile {:?} nor an existing file",
                    Self::NAMES
                ),
            ));
        }
        // Bounded, UTF-8 checked, a directory refused: errors name the file (exit 2).
        let text = crate::io::read_text(path)?;
        let stem = path
            .file_stem()
            .and_then(|s| s.to_str())
            .unwrap_or("profile")
            .to_string();
        Self::parse(&text, name_or_file, &stem, depth)
    }

    /// Parses a profile's TOML text; `file` names it in errors.
    pub fn parse(text: &str, file: &str, name: &str, depth: usize) -> Result<Self> {
        let doc: toml::Table = text.parse().map_err(|e: toml::de::Error| {
            let line = e.span().map(|s| line_of(text, s.start));
            Error::Input(format!(
                "{}: {}",
                Origin {
                    file: file.into(),
                    line
                },
                e.message()
            ))
        })?;
        let mut profile = match doc.get("base") {
            Some(toml::Value::String(b)) => {
                // A base that is not a built-in name is a file beside this profile.
                let base = match Path::new(file).parent() {
                    Some(dir)
                        if Self::builtin(b).is_none()
                            && Path::new(b).is_relative()
                            && !dir.as_os_str().is_empty()
                            && Path::new(file).exists() =>
                    {
                        dir.join(b).display().to_string()
                    }
                    _ => b.clone(),
                };
                let line = key_lines(text)
                    .get(&(String::new(), "base".into()))
                    .copied();
                let mut p = Self::load(&base, depth + 1).map_err(|e| match e {
                    Error::Param { kind, .. } => Error::Input(format!(
                        "{}: base: {kind}",
                        Origin {
                            file: file.into(),
                            line
                        }
                    )),
                    e => e,
                })?;
                p.name = name.to_string();
                p.file = file.to_string();
                p
            }
            Some(other) => {
                return Err(Error::Input(format!(
                    "{file}: base: expected a profile name or file, got {other}"
                )));
            }
            None => Profile {
                name: name.to_string(),
                goal_tasks: 0,
                rni_tasks: 0,
                seeds: 4,
                sections: BTreeMap::new(),
                origins: BTreeMap::new(),
                file: file.to_string(),
            },
        };
        let lines = key_lines(text);
        for (key, value) in doc {
            let origin = Origin {
                file: file.to_string(),
                line: lines.get(&(String::new(), key.clone())).copied(),
            };
            match (key.as_str(), value) {
                ("base", _) => {}
                (k @ ("goal_tasks" | "rni_tasks" | "seeds"), v) => {
                    let n = v
                        .as_integer()
                        .and_then(|n| usize::try_from(n).ok())
                        .ok_or_else(|| {
                            Error::Input(format!(
                                "{origin}: {k}: expected a whole number >= 0, got {v}"
                            ))
                        })?;
                    match k {
                        "goal_tasks" => profile.goal_tasks = n,
                        "rni_tasks" => profile.rni_tasks = n,
                        _ => profile.seeds = n,
                    }
                }
                (section, toml::Value::Table(table)) => {
                    for k in table.keys() {
                        let line = lines.get(&(section.to_string(), k.clone())).copied();
                        profile.origins.insert(
                            (section.to_string(), k.clone()),
                            Origin {
                                file: file.to_string(),
                                line,
                            },
                        );
                    }
                    let merged = profile.sections.entry(section.to_string()).or_default();
                    deep_merge(merged, table);
                }
                (k, v) => {
                    return Err(Error::Input(format!(
                        "{origin}: {k} = {v}: a top-level key must be one of {TOP_KEYS:?}, \
                         and a family's keys go in its [section]"
                    )));
                }
            }
        }
        Ok(profile)
    }

    /// Applies one `section.key[.subkey]=value` override. The value is read as a TOML value
    /// (`5000`, `0.95`, `[64, 64]`, `"none"`), or as a string when it is not one.
    pub fn set(&mut self, assignment: &str) -> Result<()> {
        let bad = |msg: String| Error::Input(format!("--set {assignment:?}: {msg}"));
        let (path, value) = assignment
            .split_once('=')
            .ok_or_else(|| bad("expected section.key=value, e.g. fb.steps=5000".into()))?;
        let keys: Vec<&str> = path.trim().split('.').map(str::trim).collect();
        if keys.len() < 2 || keys.iter().any(|k| k.is_empty()) {
            return Err(bad(
                "the key must name a section and a key, e.g. fb.steps".into()
            ));
        }
        let value = parse_value(value.trim());
        let origin = Origin {
            file: format!("--set {assignment}"),
            line: None,
        };
        match keys[0] {
            "goal_tasks" | "rni_tasks" | "seeds" | "base" => {
                return Err(bad(format!(
                    "{} is a top-level key; use --seeds or a profile file",
                    keys[0]
                )));
            }
            _ => {}
        }
        self.origins
            .insert((keys[0].to_string(), keys[1].to_string()), origin);
        let mut table = self.sections.entry(keys[0].to_string()).or_default();
        for k in &keys[1..keys.len() - 1] {
            let entry = table
                .entry(k.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            if !entry.is_table() {
                *entry = toml::Value::Table(toml::Table::new());
            }
            table = entry.as_table_mut().expect("just made a table");
        }
        table.insert(keys[keys.len() - 1].to_string(), value);
        Ok(())
    }

    /// The names of the sections the profile gives.
    pub fn section_names(&self) -> impl Iterator<Item = &str> {
        self.sections.keys().map(String::as_str)
    }

    /// The section `name` resolved into its params type: the type's defaults, overridden by
    /// every key the profile gives. Errors name the file, line, section and key.
    pub fn section<T: Serialize + DeserializeOwned + Default>(&self, name: &str) -> Result<T> {
        let table = self.resolved_table::<T>(name)?;
        self.deserialize(name, table)
    }

    /// The section `name` resolved ([`Profile::section`]) and checked by its [`ParamGuard`]; a
    /// fault is placed at its key ([`Profile::param_error`]).
    pub fn checked<T: ParamGuard + Serialize + DeserializeOwned + Default>(
        &self,
        name: &str,
    ) -> Result<T> {
        let params: T = self.section(name)?;
        params.validate().map_err(|e| self.param_error(name, e))?;
        Ok(params)
    }

    /// A parameter fault of section `section`, placed at its key: file and line, or the `--set`
    /// that gave it (a nested field `q.steps` is found at the key `q`).
    pub fn param_error(&self, section: &str, e: ParamError) -> Error {
        let origin = self.origin_of(section, &e.field);
        e.at(origin, section)
    }

    /// The section `name` with every key resolved (for `--dry-run` and the fingerprint).
    pub fn resolved_table<T: Serialize + DeserializeOwned + Default>(
        &self,
        name: &str,
    ) -> Result<toml::Table> {
        let mut table = toml::Table::try_from(T::default()).map_err(|e| {
            Error::Failed(format!("[{name}]: defaults do not serialise as TOML: {e}"))
        })?;
        if let Some(given) = self.sections.get(name) {
            deep_merge(&mut table, given.clone());
        }
        // Round trip through the type, so the printed table is exactly what the family reads.
        let value: T = self.deserialize(name, table)?;
        toml::Table::try_from(value)
            .map_err(|e| Error::Failed(format!("[{name}]: does not serialise as TOML: {e}")))
    }

    fn deserialize<T: DeserializeOwned + Default + Serialize>(
        &self,
        name: &str,
        table: toml::Table,
    ) -> Result<T> {
        toml::Value::Table(table.clone()).try_into().map_err(|e| {
            // Find the key at fault: the first given key that fails on its own.
            let given = self.sections.get(name).cloned().unwrap_or_default();
            let culprit = given.keys().find(|k| {
                let mut one = toml::Table::try_from(T::default()).unwrap_or_default();
                let mut only = toml::Table::new();
                only.insert((*k).clone(), given[*k].clone());
                deep_merge(&mut one, only);
                toml::Value::Table(one).try_into::<T>().is_err()
            });
            let msg = e.message().trim().to_string();
            match culprit {
                Some(k) => self.key_error(name, k, msg),
                None => self.key_error(name, "", msg),
            }
        })
    }

    /// Where `[section] key` was given: its file and line, or its `--set`; the profile's file
    /// when the key was not given (a nested key `q.steps` is found at `q`).
    fn origin_of(&self, section: &str, key: &str) -> String {
        let top = key.split('.').next().unwrap_or(key);
        self.origins
            .get(&(section.to_string(), top.to_string()))
            .map(|o| o.to_string())
            .unwrap_or_else(|| self.file.clone())
    }

    /// An error about `[section] key`, at the key's origin (file and line, or `--set`).
    pub fn key_error(&self, section: &str, key: &str, msg: impl Into<String>) -> Error {
        let origin = self.origin_of(section, key);
        let what = if key.is_empty() {
            format!("[{section}]")
        } else {
            format!("[{section}] {key}")
        };
        Error::Input(format!("{origin}: {what}: {}", msg.into()))
    }

    /// The error for a section no registry entry owns.
    pub fn unknown_section(&self, section: &str, known: &[&str]) -> Error {
        let origin = self
            .origins
            .iter()
            .find(|((s, _), _)| s == section)
            .map(|(_, o)| o.to_string())
            .unwrap_or_else(|| self.file.clone());
        Error::Input(format!(
            "{origin}: [{section}] is not a learner, an inference phase, [morl] or [env]; known sections: {}",
            known.join(", ")
        ))
    }

    /// The profile as TOML, given resolved section tables in order (what `--dry-run` prints).
    pub fn to_toml(&self, resolved: &[(&str, toml::Table)]) -> String {
        let mut out = format!(
            "# profile {} ({}), every key resolved\ngoal_tasks = {}\nrni_tasks = {}\nseeds = {}\n",
            self.name, self.file, self.goal_tasks, self.rni_tasks, self.seeds
        );
        for (name, table) in resolved {
            if table.is_empty() {
                continue;
            }
            let mut doc = toml::Table::new();
            doc.insert(name.to_string(), toml::Value::Table(table.clone()));
            out.push('\n');
            out.push_str(&toml::to_string(&doc).expect("a table serialises"));
        }
        out
    }
}

/// Overlays `over` on `base`: tables merge key by key, any other value replaces.
fn deep_merge(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => deep_merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// A `--set` value: TOML when it parses as one, else the text as a string.
fn parse_value(text: &str) -> toml::Value {
    format!("v = {text}")
        .parse::<toml::Table>()
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(text.to_string()))
}

/// 1-based line of byte offset `at`.
fn line_of(text: &str, at: usize) -> usize {
    text[..at.min(text.len())].matches('\n').count() + 1
}

/// The line of every `(section, top-level key)` of a profile's text (`("", key)` for
/// top-level keys; a key of `[dqn.q]` is filed under `("dqn", "q")`, as is the header).
fn key_lines(text: &str) -> BTreeMap<(String, String), usize> {
    let mut out = BTreeMap::new();
    let mut section = String::new();
    let mut sub: Option<String> = None;
    for (i, raw) in text.lines().enumerate() {
        let line = raw.split('#').next().unwrap_or("").trim();
        if let Some(h) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            let mut parts = h.split('.').map(|p| p.trim().to_string());
            section = parts.next().unwrap_or_default();
            sub = parts.next();
            if let Some(s) = &sub {
                out.entry((section.clone(), s.clone())).or_insert(i + 1);
            }
            continue;
        }
        if let Some((k, _)) = line.split_once('=') {
            let k = k.trim().to_string();
            let key = sub.clone().unwrap_or(k);
            out.entry((section.clone(), key)).or_insert(i + 1);
        }
    }
    out
}

/// Serde for `Option<T>` fields of params: `None` is the string `"none"`, so a resolved
/// profile spells every key (TOML has no null) and `--set fb.train_gamma=none` switches a
/// default-on option off.
pub mod opt {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<T: Serialize, S: Serializer>(v: &Option<T>, s: S) -> Result<S::Ok, S::Error> {
        match v {
            Some(v) => v.serialize(s),
            None => s.serialize_str("none"),
        }
    }

    #[derive(Deserialize)]
    #[serde(untagged)]
    enum OrNone<T> {
        Tag(NoneTag),
        Some(T),
    }

    struct NoneTag;
    impl<'de> Deserialize<'de> for NoneTag {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
            let s = String::deserialize(d)?;
            if s == "none" {
                Ok(NoneTag)
            } else {
                Err(serde::de::Error::custom("not none"))
            }
        }
    }

    pub fn deserialize<'de, T: Deserialize<'de>, D: Deserializer<'de>>(
        d: D,
    ) -> Result<Option<T>, D::Error> {
        match OrNone::<T>::deserialize(d) {
            Ok(OrNone::Tag(_)) => Ok(None),
            Ok(OrNone::Some(v)) => Ok(Some(v)),
            Err(_) => Err(serde::de::Error::custom(
                "expected a value of the key's type or \"none\"",
            )),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn key_lines_file_keys_under_their_sections() {
        let text = "seeds = 2\n[fb]\nsteps = 3 # c\n[dqn.q]\nsteps = 5\n";
        let l = key_lines(text);
        assert_eq!(l[&(String::new(), "seeds".to_string())], 1);
        assert_eq!(l[&("fb".to_string(), "steps".to_string())], 3);
        assert_eq!(l[&("dqn".to_string(), "q".to_string())], 4);
    }

    #[test]
    fn set_parses_values_and_nests_keys() {
        let mut p = Profile::parse("", "x.toml", "x", 0).unwrap();
        p.set("dqn.q.hidden=[8, 8]").unwrap();
        p.set("fb.steps=abc").unwrap();
        assert_eq!(
            p.sections["dqn"]["q"]["hidden"],
            toml::Value::Array(vec![8.into(), 8.into()])
        );
        assert_eq!(p.sections["fb"]["steps"], toml::Value::String("abc".into()));
        assert!(p.set("steps=3").is_err());
        assert!(p.set("fb.steps").is_err());
    }
}
