"""MAML and ANIL around SB3 policies: MetaTRPO, MetaPPO (``adapt_layers="head"`` for ANIL)."""

from sb3_meta.maml.base import MetaOnPolicyAlgorithm
from sb3_meta.maml.meta_ppo import MetaPPO
from sb3_meta.maml.meta_trpo import MetaTRPO
from sb3_meta.maml.policies import AdaptedPolicy, MAMLTaskPolicies, MlpPolicy

__all__ = ["AdaptedPolicy", "MAMLTaskPolicies", "MetaOnPolicyAlgorithm", "MetaPPO", "MetaTRPO", "MlpPolicy"]
