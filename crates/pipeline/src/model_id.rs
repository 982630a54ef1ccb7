//! The models the study compares, named by a type instead of by strings.

use edm::{
    ConstantAcceleration, ConstantSpeed, EdmParams, EdmPredictor, IdmPredictor, PerfectFollower,
    Predictor,
};
use serde::{Deserialize, Serialize};

/// A model of the comparison. Serialised (and shown) by its label, which is stable: it is a key
/// of `results.json` and of the expected files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum ModelId {
    /// The LSTM encoder-decoder.
    #[serde(rename = "LSTM-ED")]
    LstmEd,
    /// The EDM with the parameters calibrated to the run it predicts.
    #[serde(rename = "EDM (calibrated)")]
    EdmCalibrated,
    /// The Intelligent Driver Model with Treiber's (2000) parameters.
    #[serde(rename = "IDM")]
    Idm,
    /// Speed held from the forecast origin.
    #[serde(rename = "constant speed")]
    ConstantSpeed,
    /// Acceleration held from the forecast origin.
    #[serde(rename = "constant acceleration")]
    ConstantAcceleration,
    /// A driver who follows the advisory exactly.
    #[serde(rename = "perfect follower")]
    PerfectFollower,
}

impl ModelId {
    /// Every model, in report order.
    pub const ALL: [ModelId; 6] = [
        ModelId::LstmEd,
        ModelId::EdmCalibrated,
        ModelId::Idm,
        ModelId::ConstantSpeed,
        ModelId::ConstantAcceleration,
        ModelId::PerfectFollower,
    ];

    /// The physical predictors (everything but the learned model), in report order.
    pub const PHYSICAL: [ModelId; 5] = [
        ModelId::EdmCalibrated,
        ModelId::Idm,
        ModelId::ConstantSpeed,
        ModelId::ConstantAcceleration,
        ModelId::PerfectFollower,
    ];

    /// The label used in results, reports and figures.
    pub fn label(self) -> &'static str {
        match self {
            ModelId::LstmEd => "LSTM-ED",
            ModelId::EdmCalibrated => "EDM (calibrated)",
            ModelId::Idm => "IDM",
            ModelId::ConstantSpeed => "constant speed",
            ModelId::ConstantAcceleration => "constant acceleration",
            ModelId::PerfectFollower => "perfect follower",
        }
    }

    /// The predictor of a physical model (`edm` holds the calibrated parameters of the run
    /// predicted); `None` for the learned model.
    pub fn predictor(self, edm: EdmParams) -> Option<Box<dyn Predictor>> {
        Some(match self {
            ModelId::LstmEd => return None,
            ModelId::EdmCalibrated => Box::new(EdmPredictor { params: edm }),
            ModelId::Idm => Box::new(IdmPredictor::default()),
            ModelId::ConstantSpeed => Box::new(ConstantSpeed),
            ModelId::ConstantAcceleration => Box::new(ConstantAcceleration::default()),
            ModelId::PerfectFollower => Box::new(PerfectFollower),
        })
    }
}

impl std::fmt::Display for ModelId {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.label())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn labels_are_the_serialised_names() {
        for m in ModelId::ALL {
            let json = serde_json::to_string(&m).expect("serialise");
            assert_eq!(json, format!("\"{}\"", m.label()));
            let back: ModelId = serde_json::from_str(&json).expect("parse");
            assert_eq!(back, m);
        }
    }

    #[test]
    fn physical_models_have_predictors_and_the_lstm_has_none() {
        let p = edm::calibration("moderate").expect("named").params;
        assert!(ModelId::LstmEd.predictor(p).is_none());
        for m in ModelId::PHYSICAL {
            assert!(m.predictor(p).is_some(), "{m}");
        }
        assert_eq!(ModelId::PHYSICAL.len() + 1, ModelId::ALL.len());
    }
}
