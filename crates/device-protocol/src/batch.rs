//! A fixed-capacity sequence that serialises like a slice: a telemetry frame without allocation.

use core::fmt;
use core::marker::PhantomData;
use serde::de::{Error as _, SeqAccess, Visitor};
use serde::ser::SerializeSeq;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// Up to `N` items, stored inline. On the wire it is a length-prefixed sequence (postcard:
/// varint length, then the items); decoding more than `N` items is an error, never a panic.
#[derive(Clone, Copy, PartialEq)]
pub struct Batch<T, const N: usize> {
    len: usize,
    items: [T; N],
}

impl<T: Copy + Default, const N: usize> Default for Batch<T, N> {
    fn default() -> Self {
        Self {
            len: 0,
            items: [T::default(); N],
        }
    }
}

impl<T: Copy + Default, const N: usize> Batch<T, N> {
    /// An empty batch.
    pub fn new() -> Self {
        Self::default()
    }

    /// Appends `item`; gives it back if the batch is full.
    pub fn push(&mut self, item: T) -> Result<(), T> {
        if self.len == N {
            return Err(item);
        }
        self.items[self.len] = item;
        self.len += 1;
        Ok(())
    }

    /// Removes every item.
    pub fn clear(&mut self) {
        self.len = 0;
    }

    /// Number of items.
    pub fn len(&self) -> usize {
        self.len
    }

    /// True if there are no items.
    pub fn is_empty(&self) -> bool {
        self.len == 0
    }

    /// True if no more items fit.
    pub fn is_full(&self) -> bool {
        self.len == N
    }

    /// The items, oldest first.
    pub fn as_slice(&self) -> &[T] {
        &self.items[..self.len]
    }
}

impl<T: fmt::Debug, const N: usize> fmt::Debug for Batch<T, N> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_list().entries(&self.items[..self.len]).finish()
    }
}

impl<T: Serialize, const N: usize> Serialize for Batch<T, N> {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut seq = s.serialize_seq(Some(self.len))?;
        for it in &self.items[..self.len] {
            seq.serialize_element(it)?;
        }
        seq.end()
    }
}

struct BatchVisitor<T, const N: usize>(PhantomData<T>);

impl<'de, T: Deserialize<'de> + Copy + Default, const N: usize> Visitor<'de>
    for BatchVisitor<T, N>
{
    type Value = Batch<T, N>;

    fn expecting(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "at most {N} items")
    }

    fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Self::Value, A::Error> {
        if seq.size_hint().is_some_and(|n| n > N) {
            return Err(A::Error::invalid_length(N + 1, &self));
        }
        let mut b = Batch::<T, N>::default();
        while let Some(it) = seq.next_element()? {
            b.push(it)
                .map_err(|_| A::Error::invalid_length(N + 1, &self))?;
        }
        Ok(b)
    }
}

impl<'de, T: Deserialize<'de> + Copy + Default, const N: usize> Deserialize<'de> for Batch<T, N> {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        d.deserialize_seq(BatchVisitor::<T, N>(PhantomData))
    }
}
