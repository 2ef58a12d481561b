//! The model kinds (`[model] kind`), parsed once, and the one dispatch from a kind to its
//! model type: `process`, `dgkf observability` and the simulator's device all go through
//! [`ModelKind::visit`], so adding a model is one match arm here.

use serde::{Deserialize, Serialize};

use crate::dg15::{Dg15, Dg15Consistent, Dg15Params, EastParams};
use crate::dg9::{Dg9, Dg9Consistent, DgParams};
use crate::ins::{Ins, InsParams};
use crate::model::Model;

/// The model kinds this build implements, as written in `[model] kind`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ModelKind {
    /// The seed's 9-state model, paper form.
    #[default]
    Dg9,
    /// The same states in the consistent form (acceleration coupling, no γ in y2).
    Dg9Consistent,
    /// dg9 plus the east channel, paper form.
    Dg15,
    /// dg9 plus the east channel, consistent form.
    Dg15Consistent,
    /// The software DG of a strapdown IMU: consistent form, both channels, body-fixed IMU
    /// errors. Chosen automatically for IMU logs.
    Ins,
}

impl ModelKind {
    /// Every kind, in the order the docs list them.
    pub const ALL: [ModelKind; 5] = [
        ModelKind::Dg9,
        ModelKind::Dg9Consistent,
        ModelKind::Dg15,
        ModelKind::Dg15Consistent,
        ModelKind::Ins,
    ];

    /// The `[model] kind` name.
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Dg9 => "dg9",
            ModelKind::Dg9Consistent => "dg9-consistent",
            ModelKind::Dg15 => "dg15",
            ModelKind::Dg15Consistent => "dg15-consistent",
            ModelKind::Ins => "ins",
        }
    }

    /// Builds the kind's model from `params` and hands it to `visitor`.
    pub fn visit<V: ModelVisitor>(self, params: &ModelParams, visitor: V) -> V::Output {
        let (dg, dg15) = (
            params.dg,
            Dg15Params {
                dg: params.dg,
                east: params.east,
            },
        );
        match self {
            ModelKind::Dg9 => visitor.visit(&Dg9 { params: dg }),
            ModelKind::Dg9Consistent => visitor.visit(&Dg9Consistent { params: dg }),
            ModelKind::Dg15 => visitor.visit(&Dg15 { params: dg15 }),
            ModelKind::Dg15Consistent => visitor.visit(&Dg15Consistent { params: dg15 }),
            ModelKind::Ins => visitor.visit(&Ins { params: params.ins }),
        }
    }
}

impl std::str::FromStr for ModelKind {
    type Err = String;
    /// A `[model] kind` name.
    fn from_str(name: &str) -> Result<Self, String> {
        ModelKind::ALL
            .into_iter()
            .find(|k| k.name() == name)
            .ok_or_else(|| format!("model kind `{name}` is not known"))
    }
}

impl std::fmt::Display for ModelKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// The parameters every model kind is built from.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ModelParams {
    /// The H channel, gyro z and the Earth constants (every dg model).
    pub dg: DgParams,
    /// The east channel (dg15 kinds).
    pub east: EastParams,
    /// The strapdown model (ins).
    pub ins: InsParams,
}

impl Default for ModelParams {
    fn default() -> Self {
        let Dg15Params { dg, east } = Dg15Params::default();
        ModelParams {
            dg,
            east,
            ins: InsParams::default(),
        }
    }
}

/// Something to do with a model of any size (the one place generic code meets a kind).
pub trait ModelVisitor {
    /// What the visit returns.
    type Output;
    /// Called with the kind's model.
    fn visit<Mo: Model<N, M> + Clone + 'static, const N: usize, const M: usize>(
        self,
        model: &Mo,
    ) -> Self::Output;
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Sizes;
    impl ModelVisitor for Sizes {
        type Output = (usize, usize, bool);
        fn visit<Mo: Model<N, M> + Clone + 'static, const N: usize, const M: usize>(
            self,
            m: &Mo,
        ) -> Self::Output {
            (N, M, m.uses_east_channel())
        }
    }

    #[test]
    fn each_kind_visits_its_model() {
        let sizes: Vec<_> = ModelKind::ALL
            .iter()
            .map(|k| k.visit(&ModelParams::default(), Sizes))
            .collect();
        assert_eq!(
            sizes,
            [
                (9, 2, false),
                (9, 2, false),
                (15, 4, true),
                (15, 4, true),
                (12, 6, true)
            ]
        );
    }

    #[test]
    fn names_are_the_serde_names() {
        for k in ModelKind::ALL {
            let text = serde_json::to_string(&k).unwrap();
            assert_eq!(text, format!("\"{}\"", k.name()));
            assert_eq!(serde_json::from_str::<ModelKind>(&text).unwrap(), k);
            assert_eq!(k.name().parse::<ModelKind>(), Ok(k));
        }
    }
}
