"""Meta-Q-Learning (Fakoor et al., ICLR 2020): TD3 with a context, multi-task meta-training, propensity-weighted adaptation."""

from sb3_meta.mql.adaptation import ContextPolicy, MQLAdaptation, MQLTaskPolicies, ParameterSnapshot
from sb3_meta.mql.buffers import ContextReplayBuffer, ContextReplayBufferSamples
from sb3_meta.mql.mql import MQL
from sb3_meta.mql.policies import ContextActor, ContextCritic, ContextEncoder, MlpPolicy, MQLPolicy
from sb3_meta.mql.propensity import (
    LogisticRegression,
    effective_sample_size,
    fit_logistic_regression,
    propensity_weights,
    proximal_coefficient,
)

__all__ = [
    "MQL",
    "ContextActor",
    "ContextCritic",
    "ContextEncoder",
    "ContextPolicy",
    "ContextReplayBuffer",
    "ContextReplayBufferSamples",
    "LogisticRegression",
    "MQLAdaptation",
    "MQLPolicy",
    "MQLTaskPolicies",
    "MlpPolicy",
    "ParameterSnapshot",
    "effective_sample_size",
    "fit_logistic_regression",
    "propensity_weights",
    "proximal_coefficient",
]
