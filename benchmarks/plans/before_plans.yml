# The runs made before benchmark plans existed (2026-12-15 to 2026-12-18), recorded on 2026-12-19 from their
# run.json files. These are NOT plans written before their runs: each group says what its settings and budget were
# and, where a budget or a seed was added after a held-out number fell short of its target, says so. They stay in
# docs/results.md; a README row comes from one of them only where its settings are the package's defaults (or its
# benchmark's zoo block) and no planned run replaces it (benchmarks/report.py's README_ROWS).
# Keys: runs = folders under benchmarks/results/<benchmark>/; extends = the group whose every seed it continued.
groups:
  - name: navigation_maml_paper_text_ls05
    benchmark: navigation
    algo: MetaTRPO (MAML)
    runs: [meta_trpo_seed0, meta_trpo_seed1, meta_trpo_seed2]
    settings: MAML paper's text (inner_lr 0.1, 20 tasks x 20 episodes, 2x100 ReLU, KL 0.01), line_search_shrinking_factor 0.5 (the default then)
    budget: 500 meta-iterations per seed
  - name: navigation_anil_paper_text_ls05
    benchmark: navigation
    algo: MetaTRPO, adapt_layers="head" (ANIL)
    runs: [anil_trpo_seed0, anil_trpo_seed1, anil_trpo_seed2]
    settings: as navigation_maml_paper_text_ls05, adapt_layers head
    budget: 500 meta-iterations per seed
  - name: navigation_metappo_paper_text
    benchmark: navigation
    algo: MetaPPO (MAML, ProMP-like)
    runs: [meta_ppo_seed0, meta_ppo_seed1, meta_ppo_seed2]
    settings: inner_lr 0.1, 20 tasks x 20 episodes, 2x100 ReLU, learning_rate 3e-4, n_epochs 5, clip_range 0.2 (the meta_ppo.yml Navigation2D block holds them since 2026-12-19)
    budget: 500 meta-iterations per seed
  - name: navigation_maml_paper_text_ls08
    benchmark: navigation
    algo: MetaTRPO (MAML), line_search_shrinking_factor 0.8
    runs: [meta_trpo_ls08_seed0, meta_trpo_ls08_seed1]
    settings: as navigation_maml_paper_text_ls05 with line_search_shrinking_factor 0.8 (the default since 2026-12-16)
    budget: 500 meta-iterations per seed; two seeds (no third was run)
  - name: navigation_maml_exact_hvp
    benchmark: navigation
    algo: MetaTRPO (MAML), exact Hessian-vector products
    runs: [meta_trpo_exact_seed0]
    settings: as navigation_maml_paper_text_ls05 with hvp_subsample 1.0 (an ablation of the sub-sampled HVPs)
    budget: 250 meta-iterations, one seed
  - name: cheetah_dir_maml_ls05
    benchmark: cheetah_dir
    algo: MetaTRPO (MAML)
    runs: [meta_trpo_seed0, meta_trpo_seed1]
    settings: MAML's (40 tasks x 20 episodes, 2x100 ReLU, inner_lr 0.1, KL 0.01), line_search_shrinking_factor 0.5 (the default then); gymnasium v5 HalfCheetah
    budget: 63 meta-iterations (20.2M env steps) per seed
  - name: cheetah_dir_anil_ls05
    benchmark: cheetah_dir
    algo: MetaTRPO, adapt_layers="head" (ANIL)
    runs: [anil_trpo_seed0, anil_trpo_seed1]
    settings: as cheetah_dir_maml_ls05, adapt_layers head
    budget: 63 meta-iterations (20.2M env steps) per seed
  - name: cheetah_dir_maml
    benchmark: cheetah_dir
    algo: MetaTRPO (MAML)
    runs: [meta_trpo_ls08_seed0, meta_trpo_ls08_seed1]
    settings: MAML's, line_search_shrinking_factor 0.8 (the default); gymnasium v5 HalfCheetah (17-D observation)
    budget: 63 meta-iterations (20.2M env steps) per seed
  - name: cheetah_dir_maml_40M
    benchmark: cheetah_dir
    algo: MetaTRPO (MAML)
    runs: [meta_trpo_ls08_cont_seed0, meta_trpo_ls08_cont_seed1]
    extends: cheetah_dir_maml
    settings: as cheetah_dir_maml
    budget: 63 more meta-iterations from each cheetah_dir_maml model (40.3M env steps in all), env seed + 1000
    note: decided after cheetah_dir_maml's held-out return (111.3) fell short of the 170 target
  - name: cheetah_dir_anil
    benchmark: cheetah_dir
    algo: MetaTRPO, adapt_layers="head" (ANIL)
    runs: [anil_trpo_ls08_seed0, anil_trpo_ls08_seed1]
    settings: as cheetah_dir_maml, adapt_layers head
    budget: 63 meta-iterations (20.2M env steps) per seed
  - name: cheetah_dir_anil_40M
    benchmark: cheetah_dir
    algo: MetaTRPO, adapt_layers="head" (ANIL)
    runs: [anil_trpo_ls08_cont_seed0, anil_trpo_ls08_cont_seed1]
    extends: cheetah_dir_anil
    settings: as cheetah_dir_anil
    budget: 63 more meta-iterations from each cheetah_dir_anil model (40.3M env steps in all), env seed + 1000
    note: decided after cheetah_dir_anil's held-out return (95.5) fell short of the 170 target
  - name: cheetah_dir_anil_inner_lr_03
    benchmark: cheetah_dir
    algo: MetaTRPO, adapt_layers="head" (ANIL), inner_lr 0.3
    runs: [anil_trpo_ls08_lr03_seed0, anil_trpo_ls08_lr03_seed1]
    settings: as cheetah_dir_anil with inner_lr 0.3 (test steps 0.3, then 0.15)
    budget: 63 meta-iterations (20.2M env steps) per seed
    note: a setting tried after cheetah_dir_anil fell short
  - name: cheetah_vel_maml_ls05
    benchmark: cheetah_vel
    algo: MetaTRPO (MAML)
    runs: [meta_trpo_seed0, meta_trpo_seed1]
    settings: MAML's, target velocities U[0, 2] (MAML's range), line_search_shrinking_factor 0.5 (the default then); gymnasium v5 HalfCheetah
    budget: 63 meta-iterations (20.2M env steps) per seed
  - name: cheetah_vel_anil_ls05
    benchmark: cheetah_vel
    algo: MetaTRPO, adapt_layers="head" (ANIL)
    runs: [anil_trpo_seed0, anil_trpo_seed1]
    settings: as cheetah_vel_maml_ls05, adapt_layers head
    budget: 63 meta-iterations (20.2M env steps) per seed
  - name: cheetah_vel_maml
    benchmark: cheetah_vel
    algo: MetaTRPO (MAML)
    runs: [meta_trpo_ls08_seed0, meta_trpo_ls08_seed1]
    settings: MAML's, U[0, 2], line_search_shrinking_factor 0.8 (the default); gymnasium v5 HalfCheetah (17-D observation)
    budget: 30 meta-iterations (9.6M env steps) per seed
  - name: cheetah_vel_maml_20M
    benchmark: cheetah_vel
    algo: MetaTRPO (MAML)
    runs: [meta_trpo_ls08_cont_seed0, meta_trpo_ls08_cont_seed1]
    extends: cheetah_vel_maml
    settings: as cheetah_vel_maml
    budget: 33 more meta-iterations from each cheetah_vel_maml model (20.2M env steps in all), env seed + 1000
    note: decided after cheetah_vel_maml's held-out return (-197.8) fell short of the -139 target
  - name: cheetah_vel_maml_40M
    benchmark: cheetah_vel
    algo: MetaTRPO (MAML)
    runs: [meta_trpo_ls08_cont2_seed0, meta_trpo_ls08_cont2_seed1]
    extends: cheetah_vel_maml_20M
    settings: as cheetah_vel_maml
    budget: 63 more meta-iterations from each cheetah_vel_maml_20M model (40.3M env steps in all), env seed + 1000
    note: decided after cheetah_vel_maml_20M's held-out return (-145.8) fell short of the -139 target
  - name: cheetah_vel_anil
    benchmark: cheetah_vel
    algo: MetaTRPO, adapt_layers="head" (ANIL)
    runs: [anil_trpo_ls08_seed0, anil_trpo_ls08_seed1]
    settings: as cheetah_vel_maml, adapt_layers head
    budget: 63 meta-iterations (20.2M env steps) per seed
  - name: cheetah_vel_anil_40M
    benchmark: cheetah_vel
    algo: MetaTRPO, adapt_layers="head" (ANIL)
    runs: [anil_trpo_ls08_cont_seed0, anil_trpo_ls08_cont_seed1]
    extends: cheetah_vel_anil
    settings: as cheetah_vel_anil
    budget: 63 more meta-iterations from each cheetah_vel_anil model (40.3M env steps in all), env seed + 1000
    note: decided after cheetah_vel_anil's held-out return (-143.2) fell short of the -121 target
  - name: cheetah_vel_0_3_maml_ls05
    benchmark: cheetah_vel_0_3
    algo: MetaTRPO (MAML)
    runs: [meta_trpo_seed0]
    settings: as cheetah_vel_maml_ls05 with U[0, 3] (a range neither the MAML nor the ANIL paper reports); one seed
    budget: 63 meta-iterations (20.2M env steps)
  - name: ml1_reach_maml_ls05
    benchmark: ml1_reach
    algo: MetaTRPO (MAML)
    runs: [meta_trpo_seed0, meta_trpo_seed1]
    settings: 10 goals x 10 episodes, 2x100 ReLU, inner_lr 0.1, KL 0.01, line_search_shrinking_factor 0.5 (the default then); MetaWorld v3
    budget: 70 meta-iterations (seed 0) and 20 (seed 1, what that session had time for)
  - name: ml1_reach_anil_ls05
    benchmark: ml1_reach
    algo: MetaTRPO, adapt_layers="head" (ANIL)
    runs: [anil_trpo_seed0, anil_trpo_seed1]
    settings: as ml1_reach_maml_ls05, adapt_layers head
    budget: 30 meta-iterations per seed
    note: seed 1 was added (2026-12-18) after seed 0's held-out success (0.885) fell short of the 0.9 target
  - name: ml1_push_maml_ls05
    benchmark: ml1_push
    algo: MetaTRPO (MAML)
    runs: [meta_trpo_seed0]
    settings: as ml1_reach_maml_ls05 on push-v3; one seed
    budget: 36 meta-iterations (3.6M env steps)
  - name: mql_cheetah_vel
    benchmark: mql_cheetah_vel
    algo: TD3, oracle TD3, TD3-context, MQL
    runs: [td3_seed0, oracle_seed0, context_seed0, td3_seed1, oracle_seed1, context_seed1, td3_seed2, oracle_seed2, context_seed2]
    settings: mql_reproduce.py's cheetah_vel preset (U[0, 3] = PEARL's and the MQL paper's range, 100 train / 30 test velocities, batch 128, 2x128 ReLU, lr 1e-3, H=20)
    budget: 200k env steps per model
    note: seed 2 was added (2026-12-18) after the two-seed mean score (0.78) missed the 0.8 stretch target
  - name: mql_cheetah_dir
    benchmark: mql_cheetah_dir
    algo: TD3, oracle TD3, TD3-context, MQL
    runs: [td3_seed0, oracle_seed0, context_seed0, td3_seed1, oracle_seed1, context_seed1]
    settings: mql_reproduce.py's cheetah_dir preset (batch 128, 2x128 ReLU, lr 1e-3, H=20)
    budget: 200k env steps per model
