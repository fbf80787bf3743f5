//! Variable keys: a character and an index packed into one `u64`, as GTSAM's `Symbol`.
//!
//! Poses are `x0, x1, ...` ([`Key::pose`]), landmarks `l0, l1, ...` ([`Key::landmark`]); dataset ids map
//! to these so that pose and landmark ids may overlap, as they do in the iSAM text format.

use std::fmt;

/// A map from keys, by rustc-hash's multiply-rotate hash of the key's 64 bits: the solver looks up
/// a variable's index for every factor it adds, and the standard library's SipHash was ~0.7% of a
/// run (`Values`, `FactorGraph`).
pub(crate) type KeyMap<V> = std::collections::HashMap<Key, V, rustc_hash::FxBuildHasher>;

/// The key of one variable: a character (`x` for poses, `l` for landmarks, anything else for user
/// variables) and a 56-bit index.
#[derive(Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, serde::Serialize, serde::Deserialize)]
pub struct Key(pub u64);

const INDEX_BITS: u32 = 56;
const INDEX_MASK: u64 = (1u64 << INDEX_BITS) - 1;

impl Key {
    /// A key from a character and an index (the index is truncated to 56 bits).
    pub const fn symbol(character: u8, index: u64) -> Key {
        Key(((character as u64) << INDEX_BITS) | (index & INDEX_MASK))
    }
    /// The key of pose `index` (`x<index>`).
    pub const fn pose(index: u64) -> Key {
        Key::symbol(b'x', index)
    }
    /// The key of landmark `index` (`l<index>`).
    pub const fn landmark(index: u64) -> Key {
        Key::symbol(b'l', index)
    }
    /// The key's character.
    pub const fn character(self) -> u8 {
        (self.0 >> INDEX_BITS) as u8
    }
    /// The key's index.
    pub const fn index(self) -> u64 {
        self.0 & INDEX_MASK
    }
    /// Whether this is a pose key (`x`).
    pub const fn is_pose(self) -> bool {
        self.character() == b'x'
    }
    /// Whether this is a landmark key (`l`).
    pub const fn is_landmark(self) -> bool {
        self.character() == b'l'
    }
}

impl fmt::Display for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let c = self.character();
        if c.is_ascii_graphic() {
            write!(f, "{}{}", c as char, self.index())
        } else {
            write!(f, "#{}", self.0)
        }
    }
}

impl fmt::Debug for Key {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        fmt::Display::fmt(self, f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    #[test]
    fn pack_and_display() {
        let k = Key::landmark(42);
        assert_eq!(k.character(), b'l');
        assert_eq!(k.index(), 42);
        assert!(k.is_landmark() && !k.is_pose());
        assert_eq!(k.to_string(), "l42");
        assert_ne!(Key::pose(42), Key::landmark(42));
        assert!(Key::pose(1) < Key::pose(2));
    }
}
