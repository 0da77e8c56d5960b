//! Byte format of [`Mlp`]: `MLP_MAGIC ++ MLP_FORMAT_VERSION (u32 LE) ++ MessagePack(Mlp)`.

use serde::Deserialize;

use super::{Mlp, MlpError, MlpShape};

/// Version of the [`Mlp::to_bytes`] format; [`Mlp::from_bytes`] rejects any other.
pub const MLP_FORMAT_VERSION: u32 = 1;
/// Magic prefix of the [`Mlp::to_bytes`] format.
pub const MLP_MAGIC: [u8; 4] = *b"RMLP";

/// Unvalidated serde image of [`Mlp`].
#[derive(Deserialize)]
pub(super) struct RawMlp {
    shape: MlpShape,
    params: Vec<f32>,
}

impl TryFrom<RawMlp> for Mlp {
    type Error = MlpError;
    fn try_from(raw: RawMlp) -> Result<Self, MlpError> {
        Mlp::from_parts(raw.shape, raw.params)
    }
}

impl Mlp {
    /// Serialises as `MLP_MAGIC ++ MLP_FORMAT_VERSION (u32 little-endian) ++ MessagePack(self)`.
    pub fn to_bytes(&self) -> Result<Vec<u8>, MlpError> {
        let mut out = Vec::with_capacity(8 + 5 * self.params.len() + 64);
        out.extend_from_slice(&MLP_MAGIC);
        out.extend_from_slice(&MLP_FORMAT_VERSION.to_le_bytes());
        rmp_serde::encode::write(&mut out, self)?;
        Ok(out)
    }

    /// Inverse of [`Mlp::to_bytes`]. Checks the magic, the version, the shape, the parameter
    /// count, that every parameter is finite and that no bytes are left over. Never panics.
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, MlpError> {
        let (magic, rest) = bytes.split_at_checked(4).ok_or(MlpError::BadMagic)?;
        if magic != MLP_MAGIC {
            return Err(MlpError::BadMagic);
        }
        let (version, body) = rest.split_at_checked(4).ok_or(MlpError::BadMagic)?;
        let found = u32::from_le_bytes([version[0], version[1], version[2], version[3]]);
        if found != MLP_FORMAT_VERSION {
            return Err(MlpError::Version {
                found,
                expected: MLP_FORMAT_VERSION,
            });
        }
        let mut de = rmp_serde::Deserializer::new(body);
        let raw = RawMlp::deserialize(&mut de)?;
        let left = de.into_inner().len();
        if left != 0 {
            return Err(MlpError::TrailingBytes(left));
        }
        let mlp = Mlp::from_parts(raw.shape, raw.params)?;
        if let Some(index) = mlp.params.iter().position(|p| !p.is_finite()) {
            return Err(MlpError::NonFinite { index });
        }
        Ok(mlp)
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;
    use rand::SeedableRng;
    use rand_pcg::Pcg64Mcg;
    use serde::Serialize;

    use super::*;

    fn sample_net() -> Mlp {
        let shape = MlpShape {
            input: 5,
            hidden: 8,
            heads: vec![2, 3],
            dropout: 0.1,
        };
        Mlp::new(shape, &mut Pcg64Mcg::seed_from_u64(80)).unwrap()
    }

    #[test]
    fn bytes_roundtrip() {
        let net = sample_net();
        let bytes = net.to_bytes().unwrap();
        assert_eq!(&bytes[..4], &MLP_MAGIC);
        assert_eq!(&bytes[4..8], &MLP_FORMAT_VERSION.to_le_bytes());
        let back = Mlp::from_bytes(&bytes).unwrap();
        assert_eq!(back, net);
        assert_eq!(back.to_bytes().unwrap(), bytes);
        // serde of the owned type also validates.
        let direct = rmp_serde::to_vec(&net).unwrap();
        assert_eq!(rmp_serde::from_slice::<Mlp>(&direct).unwrap(), net);
    }

    #[derive(Serialize)]
    struct Fake {
        shape: MlpShape,
        params: Vec<f32>,
    }

    fn fake_bytes(shape: MlpShape, params: Vec<f32>) -> Vec<u8> {
        let mut out = MLP_MAGIC.to_vec();
        out.extend(MLP_FORMAT_VERSION.to_le_bytes());
        rmp_serde::encode::write(&mut out, &Fake { shape, params }).unwrap();
        out
    }

    #[test]
    fn bad_bytes_are_errors() {
        let net = sample_net();
        let bytes = net.to_bytes().unwrap();

        let mut v = bytes.clone();
        v[4..8].copy_from_slice(&(MLP_FORMAT_VERSION + 1).to_le_bytes());
        assert!(
            matches!(Mlp::from_bytes(&v), Err(MlpError::Version { found, .. }) if found == MLP_FORMAT_VERSION + 1)
        );

        let mut v = bytes.clone();
        v[0] = b'X';
        assert!(matches!(Mlp::from_bytes(&v), Err(MlpError::BadMagic)));

        for cut in [0, 3, 7] {
            assert!(matches!(
                Mlp::from_bytes(&bytes[..cut]),
                Err(MlpError::BadMagic)
            ));
        }
        for cut in [8, 9, 20, bytes.len() / 2, bytes.len() - 1] {
            assert!(
                matches!(Mlp::from_bytes(&bytes[..cut]), Err(MlpError::Decode(_))),
                "cut {cut}"
            );
        }

        let mut v = bytes.clone();
        v.push(0);
        assert!(matches!(
            Mlp::from_bytes(&v),
            Err(MlpError::TrailingBytes(1))
        ));

        let (shape, mut params) = net.clone().into_parts();
        params.pop();
        let v = fake_bytes(shape.clone(), params.clone());
        assert!(matches!(
            Mlp::from_bytes(&v),
            Err(MlpError::ParamCount { .. })
        ));
        assert!(rmp_serde::from_slice::<Mlp>(&v[8..]).is_err());

        params.push(f32::NAN);
        let v = fake_bytes(shape.clone(), params.clone());
        assert!(
            matches!(Mlp::from_bytes(&v), Err(MlpError::NonFinite { index }) if index == params.len() - 1)
        );

        let bad_shape = MlpShape {
            dropout: 1.5,
            ..shape
        };
        let n = bad_shape.num_params();
        let v = fake_bytes(bad_shape, vec![0.0; n]);
        assert!(matches!(
            Mlp::from_bytes(&v),
            Err(MlpError::InvalidShape(_))
        ));
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(256))]

        #[test]
        fn from_bytes_never_panics_on_garbage(body in prop::collection::vec(any::<u8>(), 0..256)) {
            let mut v = MLP_MAGIC.to_vec();
            v.extend(MLP_FORMAT_VERSION.to_le_bytes());
            v.extend(body);
            let _ = Mlp::from_bytes(&v);
        }

        #[test]
        fn from_bytes_never_panics_on_mutations(
            edits in prop::collection::vec((any::<prop::sample::Index>(), any::<u8>()), 1..8),
            cut in any::<prop::sample::Index>(),
        ) {
            let mut v = sample_net().to_bytes().unwrap();
            for (i, b) in edits {
                let i = i.index(v.len());
                v[i] = b;
            }
            let keep = 8 + cut.index(v.len() - 7);
            v.truncate(keep);
            if let Ok(m) = Mlp::from_bytes(&v) {
                prop_assert_eq!(m.params().len(), m.shape().num_params());
            }
        }
    }
}
