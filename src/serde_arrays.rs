//! Serde for arrays whose length is a const generic (`[T; D]`, `Vec<[T; D]>`), which serde's own impls (fixed
//! lengths up to 32) do not cover. Use with `#[serde(with = "crate::serde_arrays::one")]` or `…::many`.

use serde::de::Error;
use serde::{Deserialize, Deserializer, Serialize, Serializer};

/// `[T; D]` as a sequence of `D` values.
pub mod one {
    use super::*;

    pub fn serialize<S: Serializer, T: Serialize, const D: usize>(
        a: &[T; D],
        s: S,
    ) -> Result<S::Ok, S::Error> {
        a.as_slice().serialize(s)
    }

    pub fn deserialize<'de, De: Deserializer<'de>, T: Deserialize<'de>, const D: usize>(
        d: De,
    ) -> Result<[T; D], De::Error> {
        let v = Vec::<T>::deserialize(d)?;
        let n = v.len();
        v.try_into()
            .map_err(|_| De::Error::custom(format!("expected {D} values, found {n}")))
    }
}

/// `Vec<[T; D]>` as one flat sequence of `D · len` values.
pub mod many {
    use super::*;

    pub fn serialize<S: Serializer, T: Serialize + Copy, const D: usize>(
        v: &[[T; D]],
        s: S,
    ) -> Result<S::Ok, S::Error> {
        v.as_flattened().serialize(s)
    }

    pub fn deserialize<'de, De: Deserializer<'de>, T: Deserialize<'de> + Copy, const D: usize>(
        d: De,
    ) -> Result<Vec<[T; D]>, De::Error> {
        let flat = Vec::<T>::deserialize(d)?;
        if D == 0 || flat.len() % D != 0 {
            return Err(De::Error::custom(format!(
                "{} values do not split into groups of {D}",
                flat.len()
            )));
        }
        Ok(flat
            .chunks_exact(D)
            .map(|c| std::array::from_fn(|i| c[i]))
            .collect())
    }
}
