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
    /// The EDM calibrated to the run it predicts with the route's speed limit as its
    /// reference, then shown the run's advisory to predict (the paper's reading).
    #[serde(rename = "EDM (fitted to speed limit)")]
    EdmLimitFit,
    /// The EDM calibrated to the run it predicts against the run's own advisory.
    #[serde(rename = "EDM (fitted to advisory)")]
    EdmAdvisoryFit,
    /// Out of sample: the EDM fitted (to the speed limit) on the same participant's other run.
    #[serde(rename = "EDM (other run)")]
    EdmOtherRun,
    /// Out of sample: the median of each calibrated parameter over the training runs' fits
    /// (to the speed limit).
    #[serde(rename = "EDM (population)")]
    EdmPopulation,
    /// The Intelligent Driver Model with Treiber's (2000) parameters.
    #[serde(rename = "IDM")]
    Idm,
    /// Speed held from the forecast origin.
    #[serde(rename = "constant speed")]
    ConstantSpeed,
    /// The recorded acceleration at the forecast origin held.
    #[serde(rename = "constant acceleration")]
    ConstantAcceleration,
    /// A driver who follows the advisory exactly.
    #[serde(rename = "perfect follower")]
    PerfectFollower,
    /// The hybrid (`docs/hybrid.md`): the population EDM as the backbone, the LSTM's bounded
    /// residual on its free-road acceleration (out of sample, as the population EDM).
    #[serde(rename = "hybrid (EDM population + LSTM)")]
    HybridPopulation,
    /// The hybrid on the EDM fitted to the run's own advisory (in sample, as that EDM).
    #[serde(rename = "hybrid (EDM fitted to advisory + LSTM)")]
    HybridAdvisoryFit,
    /// The population EDM with a residual trained as a residual on the training runs
    /// (`hybrid::residual`; out of sample).
    #[serde(rename = "hybrid (EDM population + trained residual)")]
    HybridTrainedPopulation,
    /// The EDM fitted to the run's advisory with a residual trained as a residual on the
    /// training runs, each on its own advisory fit (in sample, as that EDM).
    #[serde(rename = "hybrid (EDM fitted to advisory + trained residual)")]
    HybridTrainedAdvisoryFit,
    /// The hybrid whose backbone is refitted to the run with the LSTM's residual in the loop
    /// (`hybrid::joint`), starting from the EDM fitted to the run's advisory (in sample, as
    /// that EDM).
    #[serde(rename = "hybrid (EDM fitted with the LSTM in the loop + LSTM)")]
    HybridJointFit,
}

impl ModelId {
    /// Every model, in report order.
    pub const ALL: [ModelId; 14] = [
        ModelId::LstmEd,
        ModelId::EdmLimitFit,
        ModelId::EdmAdvisoryFit,
        ModelId::EdmOtherRun,
        ModelId::EdmPopulation,
        ModelId::Idm,
        ModelId::ConstantSpeed,
        ModelId::ConstantAcceleration,
        ModelId::PerfectFollower,
        ModelId::HybridPopulation,
        ModelId::HybridAdvisoryFit,
        ModelId::HybridTrainedPopulation,
        ModelId::HybridTrainedAdvisoryFit,
        ModelId::HybridJointFit,
    ];

    /// The hybrid whose backbone is fitted with the LSTM in the loop, and the EDM variant its
    /// fit starts from (evaluated only when the hybrid's settings ask for it).
    pub const HYBRID_JOINT: (ModelId, ModelId) = (ModelId::HybridJointFit, ModelId::EdmAdvisoryFit);

    /// The hybrid variants with a trained residual, each with its backbone (evaluated with the
    /// other hybrids).
    pub const HYBRID_TRAINED: [(ModelId, ModelId); 2] = [
        (ModelId::HybridTrainedPopulation, ModelId::EdmPopulation),
        (ModelId::HybridTrainedAdvisoryFit, ModelId::EdmAdvisoryFit),
    ];

    /// The hybrid variants, each with the EDM variant it is built on (evaluated only when the
    /// plan asks for them).
    pub const HYBRID: [(ModelId, ModelId); 2] = [
        (ModelId::HybridPopulation, ModelId::EdmPopulation),
        (ModelId::HybridAdvisoryFit, ModelId::EdmAdvisoryFit),
    ];

    /// The EDM variants: one model, parameters from different fits.
    pub const EDM: [ModelId; 4] = [
        ModelId::EdmLimitFit,
        ModelId::EdmAdvisoryFit,
        ModelId::EdmOtherRun,
        ModelId::EdmPopulation,
    ];

    /// The baselines that need no fit.
    pub const BASELINES: [ModelId; 4] = [
        ModelId::Idm,
        ModelId::ConstantSpeed,
        ModelId::ConstantAcceleration,
        ModelId::PerfectFollower,
    ];

    /// The label used in results, reports and figures.
    pub fn label(self) -> &'static str {
        match self {
            ModelId::LstmEd => "LSTM-ED",
            ModelId::EdmLimitFit => "EDM (fitted to speed limit)",
            ModelId::EdmAdvisoryFit => "EDM (fitted to advisory)",
            ModelId::EdmOtherRun => "EDM (other run)",
            ModelId::EdmPopulation => "EDM (population)",
            ModelId::Idm => "IDM",
            ModelId::ConstantSpeed => "constant speed",
            ModelId::ConstantAcceleration => "constant acceleration",
            ModelId::PerfectFollower => "perfect follower",
            ModelId::HybridPopulation => "hybrid (EDM population + LSTM)",
            ModelId::HybridAdvisoryFit => "hybrid (EDM fitted to advisory + LSTM)",
            ModelId::HybridTrainedPopulation => "hybrid (EDM population + trained residual)",
            ModelId::HybridTrainedAdvisoryFit => {
                "hybrid (EDM fitted to advisory + trained residual)"
            }
            ModelId::HybridJointFit => "hybrid (EDM fitted with the LSTM in the loop + LSTM)",
        }
    }

    /// True for the EDM variants.
    pub fn is_edm(self) -> bool {
        Self::EDM.contains(&self)
    }

    /// The predictor of a model: an EDM variant with its parameters for the run (`None` when
    /// the run has none, e.g. no other run of the participant), or a baseline; `None` for the
    /// learned model and the hybrids.
    pub fn predictor(self, edm: Option<EdmParams>) -> Option<Box<dyn Predictor>> {
        if self.is_edm() {
            return edm.map(|params| Box::new(EdmPredictor { params }) as Box<dyn Predictor>);
        }
        Some(match self {
            ModelId::Idm => Box::new(IdmPredictor::default()),
            ModelId::ConstantSpeed => Box::new(ConstantSpeed),
            ModelId::ConstantAcceleration => Box::new(ConstantAcceleration::default()),
            ModelId::PerfectFollower => Box::new(PerfectFollower),
            _ => return None,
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
        assert!(ModelId::LstmEd.predictor(Some(p)).is_none());
        for (h, backbone) in ModelId::HYBRID
            .into_iter()
            .chain(ModelId::HYBRID_TRAINED)
            .chain([ModelId::HYBRID_JOINT])
        {
            assert!(h.predictor(Some(p)).is_none(), "{h}");
            assert!(backbone.is_edm() && !h.is_edm());
        }
        for m in ModelId::EDM {
            assert!(m.predictor(Some(p)).is_some(), "{m}");
            assert!(m.predictor(None).is_none(), "{m}");
        }
        for m in ModelId::BASELINES {
            assert!(m.predictor(None).is_some(), "{m}");
            assert!(!m.is_edm());
        }
        assert_eq!(
            ModelId::EDM.len()
                + ModelId::BASELINES.len()
                + ModelId::HYBRID.len()
                + ModelId::HYBRID_TRAINED.len()
                + 2,
            ModelId::ALL.len()
        );
    }
}
