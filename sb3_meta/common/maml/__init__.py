"""What only the MAML family (MetaTRPO, MetaPPO, ANIL) and ML3's policy problem use (as sb3-contrib keeps common/recurrent/).

- :mod:`~sb3_meta.common.maml.functional`: the policy as a function of its parameters, batched over tasks; the inner SGD step
- :mod:`~sb3_meta.common.maml.inner_loop`: the inner loop, test-time step sizes, the outer objective's post-adaptation terms
- :mod:`~sb3_meta.common.maml.baselines`: the linear feature baseline, discounted returns, GAE over padded episodes
- :mod:`~sb3_meta.common.maml.analysis`: representation analysis of MAML vs ANIL (CCA similarity, per-layer change)
"""
