//! The raw serde types: exactly the schema of a topology file, nothing checked beyond
//! TOML types (docs/interface.md, "Topology file (TOML)"). Every table denies unknown
//! keys; values keep their byte spans ([`Spanned`]) so that the rules' problems can be
//! located.

use std::fmt;
use std::ops::Range;

use segment::local::Hold;
use segment::model::{Dimensional, Group, Signal};
use serde::de::{self, DeserializeSeed, MapAccess};
use serde::Deserialize;
use toml::Spanned;

use super::checked::Method;

/// A table of the schema, `T`, read only from a TOML table.
///
/// serde's derived struct visitors also accept an array, filling the fields in order, so
/// without this `time = [400.0, 0.01, 0.05, "zoh"]` would be read as a `[time]` table and
/// `edge = [[1, 2, "strain", 1.0]]` as an `[[edge]]`. An array is an error here
/// ("invalid type: sequence, expected the table ..."), located by toml like any other.
#[derive(Clone, Debug)]
pub(crate) struct Table<T>(pub(crate) T);

impl<T> std::ops::Deref for Table<T> {
    type Target = T;

    fn deref(&self) -> &T {
        &self.0
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Table<T> {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Visitor<T>(std::marker::PhantomData<T>);

        impl<'de, T: Deserialize<'de>> serde::de::Visitor<'de> for Visitor<T> {
            type Value = T;

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a table (`[name]` or `{ key = value, ... }`)")
            }

            fn visit_map<A: serde::de::MapAccess<'de>>(self, map: A) -> Result<T, A::Error> {
                T::deserialize(serde::de::value::MapAccessDeserializer::new(map))
            }
        }

        deserializer
            .deserialize_map(Visitor(std::marker::PhantomData))
            .map(Table)
    }
}

/// An array of tables of the schema (`[[edge]]`, ...), read only from a TOML array: a
/// single `[edge]` table is an error saying that `[[edge]]` was expected.
#[derive(Clone, Debug)]
pub(crate) struct Tables<T>(pub(crate) Vec<T>);

impl<T> Default for Tables<T> {
    fn default() -> Self {
        Tables(Vec::new())
    }
}

impl<T> std::ops::Deref for Tables<T> {
    type Target = Vec<T>;

    fn deref(&self) -> &Vec<T> {
        &self.0
    }
}

impl<'de, T: Deserialize<'de>> Deserialize<'de> for Tables<T> {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Visitor<T>(std::marker::PhantomData<T>);

        impl<'de, T: Deserialize<'de>> serde::de::Visitor<'de> for Visitor<T> {
            type Value = Vec<T>;

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("an array of tables (`[[name]]`, one per item)")
            }

            fn visit_seq<A: serde::de::SeqAccess<'de>>(
                self,
                mut seq: A,
            ) -> Result<Vec<T>, A::Error> {
                let mut out = Vec::new();
                while let Some(item) = seq.next_element()? {
                    out.push(item);
                }
                Ok(out)
            }
        }

        deserializer
            .deserialize_seq(Visitor(std::marker::PhantomData))
            .map(Tables)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTopology {
    pub(super) name: Option<Spanned<String>>,
    pub(super) segments: Option<Spanned<i64>>,
    pub(super) time: Option<Table<RawTime>>,
    pub(super) params: Option<Spanned<Table<RawGroups>>>,
    pub(super) dimensional: Option<Spanned<Table<RawDimensional>>>,
    #[serde(default)]
    pub(super) segment: Tables<Spanned<Table<RawSegment>>>,
    #[serde(default)]
    pub(super) edge: Tables<Spanned<Table<RawEdge>>>,
    #[serde(default)]
    pub(super) stimulus: Tables<Spanned<Table<RawStimulus>>>,
    #[serde(default)]
    pub(super) fault: Tables<Spanned<Table<RawFault>>>,
    pub(super) solver: Option<Table<RawSolver>>,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawTime {
    pub(super) t_end: Option<Spanned<f64>>,
    pub(super) h: Option<Spanned<f64>>,
    pub(super) sample_every: Option<Spanned<f64>>,
    pub(super) hold: Option<Hold>,
    pub(super) scheme: Option<Spanned<super::checked::CosimScheme>>,
    pub(super) window: Option<Spanned<f64>>,
    pub(super) sweeps: Option<Spanned<i64>>,
    pub(super) ghosts: Option<Spanned<i64>>,
    pub(super) waveform_tol: Option<Spanned<f64>>,
    pub(super) waveform_nodes: Option<Spanned<i64>>,
    pub(super) accept_tol: Option<Spanned<f64>>,
}

impl RawTime {
    /// The span of key `key` of `[time]`, when given.
    pub(super) fn span_of(&self, key: &str) -> Option<Range<usize>> {
        match key {
            "t_end" => self.t_end.as_ref(),
            "h" => self.h.as_ref(),
            "sample_every" => self.sample_every.as_ref(),
            "window" => self.window.as_ref(),
            "waveform_tol" => self.waveform_tol.as_ref(),
            "accept_tol" => self.accept_tol.as_ref(),
            _ => None,
        }
        .map(Spanned::span)
        .or(match key {
            "sweeps" => self.sweeps.as_ref().map(Spanned::span),
            "ghosts" => self.ghosts.as_ref().map(Spanned::span),
            "waveform_nodes" => self.waveform_nodes.as_ref().map(Spanned::span),
            "scheme" => self.scheme.as_ref().map(Spanned::span),
            _ => None,
        })
    }
}

/// The groups given in `[params]` (its only keys) or in a `[[segment]]` entry, indexed
/// by [`Group`]; the keys are the names of [`Group::NAMES`].
#[derive(Debug, Default)]
pub(super) struct RawGroups([Option<Spanned<f64>>; 8]);

impl RawGroups {
    /// The given groups, in [`Group::ALL`] order.
    pub(super) fn given(&self) -> impl Iterator<Item = (Group, &Spanned<f64>)> {
        Group::ALL
            .into_iter()
            .zip(&self.0)
            .filter_map(|(g, v)| v.as_ref().map(|v| (g, v)))
    }

    /// Store the value of `g`; a second value of one key is an error.
    fn set<E: de::Error>(&mut self, g: Group, v: Spanned<f64>) -> Result<(), E> {
        let slot = &mut self.0[g as usize];
        if slot.is_some() {
            return Err(E::duplicate_field(g.name()));
        }
        *slot = Some(v);
        Ok(())
    }
}

/// A key of `[params]` or `[[segment]]`.
enum Key {
    Id,
    V0,
    Group(Group),
}

/// The keys of a `[[segment]]` entry, in the order of the error messages.
static SEGMENT_KEYS: [&str; 10] = {
    let mut keys = [""; 10];
    keys[0] = "id";
    keys[1] = "v0";
    let mut i = 0;
    while i < Group::NAMES.len() {
        keys[i + 2] = Group::NAMES[i];
        i += 1;
    }
    keys
};

/// Reads a key of a table whose keys are `keys` (the groups, and for `[[segment]]` also
/// `id` and `v0`); any other key is serde's "unknown field" error, as with
/// `deny_unknown_fields`, located by toml at the key.
struct KeySeed(&'static [&'static str]);

impl<'de> DeserializeSeed<'de> for KeySeed {
    type Value = Key;

    fn deserialize<D: serde::Deserializer<'de>>(self, deserializer: D) -> Result<Key, D::Error> {
        deserializer.deserialize_identifier(self)
    }
}

impl<'de> de::Visitor<'de> for KeySeed {
    type Value = Key;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str("a key")
    }

    fn visit_str<E: de::Error>(self, v: &str) -> Result<Key, E> {
        let with_id = self.0.len() > Group::NAMES.len();
        match v {
            "id" if with_id => Ok(Key::Id),
            "v0" if with_id => Ok(Key::V0),
            _ => Group::from_name(v)
                .map(Key::Group)
                .ok_or_else(|| E::unknown_field(v, self.0)),
        }
    }
}

impl<'de> Deserialize<'de> for RawGroups {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Visitor;

        impl<'de> de::Visitor<'de> for Visitor {
            type Value = RawGroups;

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("the table of dimensionless groups")
            }

            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<RawGroups, A::Error> {
                let mut groups = RawGroups::default();
                while let Some(key) = map.next_key_seed(KeySeed(&Group::NAMES))? {
                    if let Key::Group(g) = key {
                        groups.set(g, map.next_value()?)?;
                    }
                }
                Ok(groups)
            }
        }

        deserializer.deserialize_map(Visitor)
    }
}

#[derive(Debug)]
pub(super) struct RawSegment {
    pub(super) id: Spanned<i64>,
    pub(super) v0: Option<Spanned<f64>>,
    pub(super) groups: RawGroups,
}

impl<'de> Deserialize<'de> for RawSegment {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        struct Visitor;

        impl<'de> de::Visitor<'de> for Visitor {
            type Value = RawSegment;

            fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str("a [[segment]] entry")
            }

            fn visit_map<A: MapAccess<'de>>(self, mut map: A) -> Result<RawSegment, A::Error> {
                let (mut id, mut v0) = (None, None);
                let mut groups = RawGroups::default();
                while let Some(key) = map.next_key_seed(KeySeed(&SEGMENT_KEYS))? {
                    match key {
                        Key::Id if id.is_some() => return Err(de::Error::duplicate_field("id")),
                        Key::Id => id = Some(map.next_value()?),
                        Key::V0 if v0.is_some() => return Err(de::Error::duplicate_field("v0")),
                        Key::V0 => v0 = Some(map.next_value()?),
                        Key::Group(g) => groups.set(g, map.next_value()?)?,
                    }
                }
                Ok(RawSegment {
                    id: id.ok_or_else(|| de::Error::missing_field("id"))?,
                    v0,
                    groups,
                })
            }
        }

        deserializer.deserialize_map(Visitor)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawEdge {
    pub(super) from: Spanned<i64>,
    pub(super) to: Spanned<i64>,
    pub(super) signal: Signal,
    pub(super) gain: Spanned<f64>,
    pub(super) delay: Option<Spanned<f64>>,
}

impl RawEdge {
    /// The span of key `key` of the edge.
    pub(super) fn span_of(&self, key: &str) -> Option<Range<usize>> {
        match key {
            "from" => Some(self.from.span()),
            "to" => Some(self.to.span()),
            "gain" => Some(self.gain.span()),
            "delay" => self.delay.as_ref().map(|d| d.span()),
            _ => None,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawStimulus {
    pub(super) segment: Spanned<i64>,
    pub(super) start: Spanned<f64>,
    pub(super) end: Spanned<f64>,
    pub(super) current: Spanned<f64>,
}

impl RawStimulus {
    /// The span of key `key` of the stimulus.
    pub(super) fn span_of(&self, key: &str) -> Option<Range<usize>> {
        match key {
            "segment" => Some(self.segment.span()),
            "start" => Some(self.start.span()),
            "end" => Some(self.end.span()),
            "current" => Some(self.current.span()),
            _ => None,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawFault {
    pub(super) segment: Spanned<i64>,
    pub(super) kind: Spanned<String>,
    pub(super) at: Spanned<f64>,
    pub(super) until: Option<Spanned<f64>>,
    pub(super) factor: Option<Spanned<f64>>,
}

impl RawFault {
    /// The span of key `key` of the fault.
    pub(super) fn span_of(&self, key: &str) -> Option<Range<usize>> {
        match key {
            "segment" => Some(self.segment.span()),
            "kind" => Some(self.kind.span()),
            "at" => Some(self.at.span()),
            "until" => self.until.as_ref().map(Spanned::span),
            "factor" => self.factor.as_ref().map(Spanned::span),
            _ => None,
        }
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawSolver {
    pub(super) rtol: Option<Spanned<f64>>,
    pub(super) atol: Option<Spanned<f64>>,
    pub(super) method: Option<Method>,
}

impl RawSolver {
    /// The span of key `key` of `[solver]`, when given.
    pub(super) fn span_of(&self, key: &str) -> Option<Range<usize>> {
        match key {
            "rtol" => self.rtol.as_ref(),
            "atol" => self.atol.as_ref(),
            _ => None,
        }
        .map(Spanned::span)
    }
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub(super) struct RawDimensional {
    m: Spanned<f64>,
    l0: Spanned<f64>,
    k: Spanned<f64>,
    b: Spanned<f64>,
    f_max: Spanned<f64>,
    k_v: Spanned<f64>,
    c: Spanned<f64>,
    alpha: Spanned<f64>,
    beta: Spanned<f64>,
    gamma: Spanned<f64>,
    eps_f: Spanned<f64>,
    nf: Spanned<f64>,
}

impl RawDimensional {
    pub(super) fn values(&self) -> Dimensional {
        Dimensional {
            m: *self.m.get_ref(),
            l0: *self.l0.get_ref(),
            k: *self.k.get_ref(),
            b: *self.b.get_ref(),
            f_max: *self.f_max.get_ref(),
            k_v: *self.k_v.get_ref(),
            c: *self.c.get_ref(),
            alpha: *self.alpha.get_ref(),
            beta: *self.beta.get_ref(),
            gamma: *self.gamma.get_ref(),
            eps_f: *self.eps_f.get_ref(),
            nf: *self.nf.get_ref(),
        }
    }

    pub(super) fn span_of(&self, name: &str) -> Option<Range<usize>> {
        let v = match name {
            "m" => &self.m,
            "l0" => &self.l0,
            "k" => &self.k,
            "b" => &self.b,
            "f_max" => &self.f_max,
            "k_v" => &self.k_v,
            "c" => &self.c,
            "alpha" => &self.alpha,
            "beta" => &self.beta,
            "gamma" => &self.gamma,
            "eps_f" => &self.eps_f,
            "nf" => &self.nf,
            _ => return None,
        };
        Some(v.span())
    }
}
