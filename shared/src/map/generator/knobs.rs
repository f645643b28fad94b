//! Realism knobs of generated maps: what real SLAM maps have and clean floor plans lack
//! (clutter, ragged walls, pillared halls, long corridor wings, non-rectangular outlines),
//! each an intensity in [0, 1], and the random streams they draw from.
//!
//! Every knob draws from its own `ChaCha8Rng`, seeded from the spec seed and the knob, and
//! never from the base layout's RNG: with every knob at 0 a map is bit-identical to the
//! knob-free generator, and turning one knob on does not shift the numbers of another.

use crate::rng::splitmix64;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

/// One realism knob.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Knob {
    /// Furniture and clutter inside rooms.
    Clutter,
    /// Ragged, noisy wall faces and speckle obstacles near walls.
    Ragged,
    /// Open halls with a regular grid of pillars.
    Pillars,
    /// Longer corridors and long corridor wings.
    Corridors,
    /// Non-rectangular building outlines (L, T, U, cut corner).
    Outline,
}

impl Knob {
    /// Every knob, in the order the canonical spec prints them.
    pub const ALL: [Knob; 5] = [
        Knob::Clutter,
        Knob::Ragged,
        Knob::Pillars,
        Knob::Corridors,
        Knob::Outline,
    ];

    /// The option key in specs (`clutter=0.3`).
    pub fn name(self) -> &'static str {
        match self {
            Knob::Clutter => "clutter",
            Knob::Ragged => "ragged",
            Knob::Pillars => "pillars",
            Knob::Corridors => "corridors",
            Knob::Outline => "outline",
        }
    }

    /// The knob with option key `name`, if any.
    pub fn from_name(name: &str) -> Option<Knob> {
        Knob::ALL.into_iter().find(|k| k.name() == name)
    }

    /// One line on what the knob does, for `dme maps list`.
    pub fn description(self) -> &'static str {
        match self {
            Knob::Clutter => {
                "furniture in rooms (shelves, tables, boxes of 0.3-1.5 m), never blocking a door"
            }
            Knob::Ragged => {
                "ragged wall faces (1-2 cell bumps, uneven lines) and speckles near walls"
            }
            Knob::Pillars => {
                "with probability F, large rooms become halls with a grid of pillars \
                 (offices and hospitals may get one big hall)"
            }
            Knob::Corridors => {
                "longer corridors with fewer branches; with probability F a long thin wing"
            }
            Knob::Outline => "with probability F an L, T or U outline or a cut corner",
        }
    }

    /// Salt of the knob's random stream (arbitrary distinct constants).
    fn salt(self) -> u64 {
        match self {
            Knob::Clutter => 0x636c_7574_7465_7201,
            Knob::Ragged => 0x7261_6767_6564_0002,
            Knob::Pillars => 0x7069_6c6c_6172_0003,
            Knob::Corridors => 0x636f_7272_6964_0004,
            Knob::Outline => 0x6f75_746c_696e_0005,
        }
    }
}

/// The intensity of every realism knob, each in [0, 1]; the default is all 0 (none).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Realism {
    /// See [`Knob::Clutter`].
    pub clutter: f64,
    /// See [`Knob::Ragged`].
    pub ragged: f64,
    /// See [`Knob::Pillars`].
    pub pillars: f64,
    /// See [`Knob::Corridors`].
    pub corridors: f64,
    /// See [`Knob::Outline`].
    pub outline: f64,
}

impl Realism {
    /// Every knob at `level`.
    pub fn uniform(level: f64) -> Realism {
        let mut out = Realism::default();
        for knob in Knob::ALL {
            *out.knob_mut(knob) = level;
        }
        out
    }

    /// The intensity of `knob`.
    pub fn knob(&self, knob: Knob) -> f64 {
        match knob {
            Knob::Clutter => self.clutter,
            Knob::Ragged => self.ragged,
            Knob::Pillars => self.pillars,
            Knob::Corridors => self.corridors,
            Knob::Outline => self.outline,
        }
    }

    /// The intensity of `knob`, to set it.
    pub fn knob_mut(&mut self, knob: Knob) -> &mut f64 {
        match knob {
            Knob::Clutter => &mut self.clutter,
            Knob::Ragged => &mut self.ragged,
            Knob::Pillars => &mut self.pillars,
            Knob::Corridors => &mut self.corridors,
            Knob::Outline => &mut self.outline,
        }
    }

    /// True if every knob is 0.
    pub fn is_none(&self) -> bool {
        Knob::ALL.iter().all(|&k| self.knob(k) == 0.0)
    }
}

impl std::fmt::Display for Realism {
    /// The non-zero knobs as spec options in canonical order (`:clutter=0.3:ragged=0.5`);
    /// empty when every knob is 0.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        for knob in Knob::ALL {
            let value = self.knob(knob);
            if value != 0.0 {
                write!(f, ":{}={value}", knob.name())?;
            }
        }
        Ok(())
    }
}

/// The random streams of the knobs of one map, one per knob.
#[derive(Debug, Clone)]
pub(super) struct KnobRngs {
    rngs: [ChaCha8Rng; 5],
}

impl KnobRngs {
    /// The streams of the map seeded with `seed`.
    pub(super) fn new(seed: u64) -> KnobRngs {
        KnobRngs {
            rngs: Knob::ALL.map(|k| ChaCha8Rng::seed_from_u64(splitmix64(seed ^ k.salt()))),
        }
    }

    /// The stream of `knob`.
    pub(super) fn get(&mut self, knob: Knob) -> &mut ChaCha8Rng {
        let idx = Knob::ALL
            .iter()
            .position(|&k| k == knob)
            .expect("Knob::ALL lists every knob");
        &mut self.rngs[idx]
    }

    /// True with probability `p`, drawn from `knob`'s stream; never draws when `p <= 0`,
    /// so a knob at 0 leaves its stream untouched.
    pub(super) fn chance(&mut self, knob: Knob, p: f64) -> bool {
        p > 0.0 && self.get(knob).random_bool(p.min(1.0))
    }
}
