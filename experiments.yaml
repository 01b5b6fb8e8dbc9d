# Every experiment the book shows. A chapter asks for one by name through
# ddpg.experiments.loading.run_or_load(name, profile); nothing else starts a training run.
#
# Per experiment: figure (the thesis figure it reproduces), title, algorithm (ddpg|dqn),
# overrides (fields of DDPGConfig / DQNConfig; all others keep Table 4.1's defaults),
# task (fields of tasks.TaskConfig) and budget (environment steps per trial in the full
# profile). A profile changes only seeds, steps and the evaluation cadence; with
# keep_networks (default true; not part of any config hash), whether the final networks
# are stored; and with literal (default false), whether it ignores the `setting` below.
# An experiment's native_score (default false; not part of any config hash) scores each
# group's final policies on dm_control's cartpole.swingup as it is stored, and keeps the
# scores in its metrics instead of the networks (ddpg.experiments.scoring): set on the
# remedies' and the future work's runs, whose policies the book never loads, so that
# results/ stays under its 100 MB.
#
# An optional top-level `setting` (pilot, reason, experiments) records the task setting of
# the thesis's experiments once the pilot rule (ddpg.book.pilots.pilot_choice) has chosen
# it: the pilot's task and agent overrides become the base of every listed experiment,
# whose own fields win (ddpg.experiments.registry.Registry._apply_setting), in every profile but a
# literal one.

profiles:
  smoke:          # CI and quick checks: the whole pipeline, no learning to speak of
    seeds: 2
    steps: 4000
    eval_every: 2000
    eval_episodes: 1
  full:           # the thesis: ten trials per setting, each experiment's own budget
    seeds: 10
    steps: budget
    eval_every: 10000
    eval_episodes: 2
  pilot:          # the bridge and the pilot curves: four trials (two per core), the budget
    seeds: 4
    steps: budget
    eval_every: 10000
    eval_episodes: 2
    # The book reads a pilot's curves and outcomes, never its policies; keeping every
    # point's actors would take about 2 MB each of the repository's 100 MB.
    keep_networks: false
    # The pilots measure Table 4.1 on candidate task settings: they stay as declared once
    # a setting is chosen (one candidate is Figure 5.9's own experiment).
    literal: true

# The task setting of the thesis's experiments, chosen by the pilot rule
# (ddpg.book.pilots.pilot_choice; the fidelity chapter shows the curves).
setting:
  pilot: pilot_swingup_no_critic_l2
  reason: >-
    Table 4.1 learns on none of the candidate task settings (the thesis's reward at 0.05 s,
    the handcrafted reward at the largest feasible spin weight at 0.01 s, the sparse reward
    with k = 4 and a 100k warm-up), nor on the thesis's reward at 0.05 s without the
    critic's L2. Without the critic's L2, the one change the bridge names as what stops
    learning, it learns dm_control's own swing-up reward at the pole's 0.01 s step. That
    deviation is the setting; every other field is Table 4.1 and the author's code.
  # The budgets were read off the pilot's first two trials, all it had when the full
  # production began; its later trials are shown, and do not move a budget.
  budget_trials: 2
  experiments: [baseline, batch_norm_canonical, batch_norm_ddpg_paper, no_target_network,
                no_replay, sparse_k1_warmup10k, sparse_k4_warmup10k, sparse_k4_warmup50k,
                sparse_k4_warmup100k, reward_shift, noise_sb3_reading, dqn,
                sparse_k4_warmup10k_freed, sparse_k1_warmup10k_freed, sparse_k4_warmup50k_freed,
                sparse_k4_warmup100k_freed, weight_norm, layer_norm, prioritized_replay,
                shared_phi, shared_phi_model_value, baseline_freed]

# What the book reads, which the library needs to know too (`python -m ddpg status --book`,
# `ddpg.experiments.progress.book_suites`): the profile it shows by default and the one it
# falls back to, the evaluation chapter's experiments (in `plan`'s order: the thesis's
# figures first, the comparisons that explain them after), the remedies among them (they
# change the thesis's agent to test why a figure came out as it did, and are kept out of
# what the book says of the thesis's settings as a whole), the experiments declared for
# the evaluation whose trials are still being run (`status --book` and `plan` list them
# with the rest; no chapter reads them yet), and the fidelity chapter's pilots (in the
# pilot profile, with the bridge's points).
book:
  profile: full
  fallback: smoke
  evaluation: [baseline, batch_norm_canonical, batch_norm_ddpg_paper, no_target_network,
               no_replay, sparse_k1_warmup10k, sparse_k4_warmup10k, sparse_k4_warmup50k,
               sparse_k4_warmup100k, reward_shift, noise_sb3_reading, baseline_literal, dqn,
               sb3_defaults, sparse_k4_warmup10k_freed]
  remedies: [sparse_k4_warmup10k_freed]
  pending: [sparse_k1_warmup10k_freed, sparse_k4_warmup50k_freed, sparse_k4_warmup100k_freed,
            weight_norm, layer_norm, prioritized_replay, shared_phi, shared_phi_model_value,
            baseline_freed]
  pilots: [pilot_thesis_reward_0.05s, pilot_spin_feasible, sparse_k4_warmup100k]
  deviation_pilots: [pilot_thesis_reward_0.05s_no_critic_l2, pilot_swingup_no_critic_l2]

experiments:
  baseline:
    figure: "5.1, 5.2"
    title: The reference, on the chosen task setting, no batch normalization
    algorithm: ddpg
    budget: 1000000

  baseline_literal:
    figure: "5.1, 5.2 (literal)"
    title: "The thesis's reward and Table 4.1 taken literally, at dm_control's 0.01 s step"
    algorithm: ddpg
    # Not in the setting: what the thesis's text specifies, on this pole, with nothing
    # changed; the fidelity chapter shows why it is not the reference here.
    task: {reward: handcrafted}
    budget: 1000000

  batch_norm_canonical:
    figure: "5.3"
    title: Batch normalization before every hidden non-linearity
    algorithm: ddpg
    overrides: {batch_norm: canonical}
    budget: 1000000

  batch_norm_ddpg_paper:
    figure: "5.3"
    title: Batch normalization as in the DDPG paper
    algorithm: ddpg
    overrides: {batch_norm: ddpg_paper}
    budget: 1000000

  no_target_network:
    figure: "5.4"
    title: No target networks (tau = 1)
    algorithm: ddpg
    overrides: {target_update_rate: 1.0}
    budget: 1000000

  no_replay:
    figure: "5.5"
    title: No experience replay (the last 32 transitions)
    algorithm: ddpg
    overrides: {use_replay: false}
    budget: 1000000

  sparse_k1_warmup10k:
    figure: "5.6"
    title: Sparse reward, k = 1, warm-up 10,000
    algorithm: ddpg
    overrides: {warmup_steps: 10000}
    task: {reward: sparse, reward_params: {magnitude: 1.0, threshold: 0.01}}
    budget: 1000000

  sparse_k4_warmup10k:
    figure: "5.7"
    title: Sparse reward, k = 4, warm-up 10,000
    algorithm: ddpg
    overrides: {warmup_steps: 10000}
    task: {reward: sparse, reward_params: {magnitude: 4.0, threshold: 0.01}}
    budget: 1000000

  sparse_k4_warmup50k:
    figure: "5.8"
    title: Sparse reward, k = 4, warm-up 50,000
    algorithm: ddpg
    overrides: {warmup_steps: 50000}
    task: {reward: sparse, reward_params: {magnitude: 4.0, threshold: 0.01}}
    budget: 1000000

  sparse_k4_warmup100k:
    figure: "5.9"
    title: Sparse reward, k = 4, warm-up 100,000
    algorithm: ddpg
    overrides: {warmup_steps: 100000}
    task: {reward: sparse, reward_params: {magnitude: 4.0, threshold: 0.01}}
    budget: 1000000

  reward_shift:
    figure: "5.1 (shift)"
    title: "dm_control's swing-up reward shifted by -0.5, so that hanging scores what the thesis's reward gives it"
    algorithm: ddpg
    # With the time limit terminal (the author's replay memory), a constant added to every
    # reward changes the targets of the last steps, and so what is learned. The thesis
    # compared its reward (about -0.5 per step while the pole hangs) with the same reward
    # shifted to a zero start. The setting's reward already starts at about zero, so the
    # other of the two is the negative start: -0.5, the thesis's 0.5 cos(s1) at hanging
    # (a test checks that one of the two starts at about zero and the other near -0.5 per step).
    task: {reward: swingup, reward_params: {shift: -0.5}}
    budget: 1000000

  noise_sb3_reading:
    figure: "Table 4.1 (noise)"
    title: "Ornstein-Uhlenbeck noise with dt = 0.01 (the stable-baselines3 reading)"
    algorithm: ddpg
    # The same variance as the author's noise (0.133 vs 0.144) but ~670 steps of memory
    # instead of ~6: slow strokes rather than jitter.
    overrides: {noise_dt: 0.01}
    budget: 1000000

  # Pilot curves (run in the pilot profile): which task setting makes Table 4.1 learn?
  pilot_thesis_reward_0.05s:
    figure: "pilot"
    title: "The thesis's reward at 0.05 s per step (200 steps: the same 10 s)"
    algorithm: ddpg
    task: {reward: handcrafted, control_timestep: 0.05, episode_length: 200}
    budget: 1000000

  pilot_spin_feasible:
    figure: "pilot"
    title: "The handcrafted reward with spin weight 0.03, at 0.01 s per step"
    algorithm: ddpg
    # 0.03: the largest spin weight of the sweep at which the reward_objective analysis
    # finds the swing-up the optimum at 0.01 s and gamma 0.99 (the book checks it).
    task: {reward: handcrafted, reward_params: {spin_cost: 0.03}}
    budget: 1000000

  pilot_thesis_reward_0.05s_no_critic_l2:
    figure: "pilot"
    title: "The thesis's reward at 0.05 s per step, without the critic's L2 weight decay"
    algorithm: ddpg
    # The deviation the bridge points to: undoing the critic's L2 alone makes Table 4.1
    # learn dm_control's swing-up, and at 0.05 s the thesis's own reward asks for the
    # swing-up (reward_objective). Does Table 4.1 less the L2 learn on this task?
    overrides: {critic_weight_decay: 0.0}
    task: {reward: handcrafted, control_timestep: 0.05, episode_length: 200}
    budget: 1000000

  pilot_swingup_no_critic_l2:
    figure: "pilot"
    title: "dm_control's swing-up reward at 0.01 s per step, without the critic's L2 weight decay"
    algorithm: ddpg
    # The bridge's own point that learns (bridge_thesis-critic_l2: 3 of 4 trials in 200k
    # steps), carried to the pilots' budget with Table 4.1's replay memory: the setting to
    # fall back on if the thesis's reward cannot be kept, even without the L2.
    overrides: {critic_weight_decay: 0.0}
    task: {reward: swingup}
    budget: 1000000

  dqn:
    figure: "DQN beside DDPG"
    title: DQN on five discrete forces, on the chosen task setting
    algorithm: dqn
    overrides: {num_actions: 5}
    budget: 1000000

  # Not the thesis: Figure 5.7's experiment with both remedies of the critic_ranking reruns
  # (a leaky critic, and a cost on the actor's pre-activation beyond |z| = 3), over the
  # whole budget. Its trials share their seeds with sparse_k4_warmup10k's, so their first
  # 100k steps are those of critic_ranking_sparse_k4_leaky_wall. Do freed actors hold the goal?
  sparse_k4_warmup10k_freed:
    figure: "remedy for 5.7"
    title: "Sparse reward, k = 4, warm-up 10,000, with a leaky critic and the actor kept off its tanh's tails"
    algorithm: ddpg
    overrides: {warmup_steps: 10000, critic_activation: leaky_relu, actor_saturation_penalty: 1.0}
    task: {reward: sparse, reward_params: {magnitude: 4.0, threshold: 0.01}}
    budget: 1000000
    native_score: true

  # The rest of the sparse family with the same two remedies at the same values, so that
  # Figures 5.6, 5.8 and 5.9's questions (does k matter, does a longer warm-up) are asked
  # of agents whose actors and critics do not die. Each shares its seeds with the
  # experiment of Table 4.1's agent that it frees.
  sparse_k1_warmup10k_freed:
    figure: "remedy for 5.6"
    title: "Sparse reward, k = 1, warm-up 10,000, with a leaky critic and the actor kept off its tanh's tails"
    algorithm: ddpg
    overrides: {warmup_steps: 10000, critic_activation: leaky_relu, actor_saturation_penalty: 1.0}
    task: {reward: sparse, reward_params: {magnitude: 1.0, threshold: 0.01}}
    budget: 1000000
    native_score: true

  sparse_k4_warmup50k_freed:
    figure: "remedy for 5.8"
    title: "Sparse reward, k = 4, warm-up 50,000, with a leaky critic and the actor kept off its tanh's tails"
    algorithm: ddpg
    overrides: {warmup_steps: 50000, critic_activation: leaky_relu, actor_saturation_penalty: 1.0}
    task: {reward: sparse, reward_params: {magnitude: 4.0, threshold: 0.01}}
    budget: 1000000
    native_score: true

  sparse_k4_warmup100k_freed:
    figure: "remedy for 5.9"
    title: "Sparse reward, k = 4, warm-up 100,000, with a leaky critic and the actor kept off its tanh's tails"
    algorithm: ddpg
    overrides: {warmup_steps: 100000, critic_activation: leaky_relu, actor_saturation_penalty: 1.0}
    task: {reward: sparse, reward_params: {magnitude: 4.0, threshold: 0.01}}
    budget: 1000000
    native_score: true

  # The thesis's future work (its section 5.2, citing Salimans and Kingma 2016): weight
  # normalization as the remedy for batch normalization's noise, and layer normalization,
  # the field's later answer, each where canonical batch norm is (every hidden layer of
  # both networks). With no batch statistics there is no noise between training and
  # testing. The claims and their rules, written before any result, are in
  # ddpg/book/future_work/claims.py: each learns as well as the reference and balances
  # where batch normalization does not (Figure 5.3).
  weight_norm:
    figure: "future work (section 5.2)"
    title: Weight normalization on every hidden layer
    algorithm: ddpg
    overrides: {batch_norm: weight_norm}
    budget: 1000000
    native_score: true

  layer_norm:
    figure: "future work (section 5.2)"
    title: Layer normalization before every hidden non-linearity
    algorithm: ddpg
    overrides: {batch_norm: layer_norm}
    budget: 1000000
    native_score: true

  # The thesis's future work (its section 6, citing Schaul et al. 2016): prioritized
  # replay, the proportional variant at the paper's alpha 0.6 and beta 0.4 rising to 1
  # over the budget (ddpg.agents.prioritized). Claimed (future_work/claims.py): it learns
  # sooner than the reference.
  prioritized_replay:
    figure: "future work (section 6)"
    title: Prioritized experience replay, proportional variant
    algorithm: ddpg
    overrides: {replay_sampling: prioritized, priority_correction_steps: 1000000}
    budget: 1000000
    native_score: true

  # The thesis's future work (its section 6, Figure 6.1): a preprocessing network phi, the
  # first hidden layer (400 units), shared by actor and critic and trained by both
  # (ddpg.agents.shared_phi). Claimed (future_work/claims.py): it learns as well as the
  # reference with fewer parameters; and with a value head and a model head on phi, it
  # learns better than without. The heads' weights are 1, each loss beside the TD loss
  # on an equal footing: the thesis gives none, and none is tuned here.
  shared_phi:
    figure: "future work (Figure 6.1)"
    title: "A first hidden layer shared by actor and critic"
    algorithm: ddpg
    overrides: {shared_phi: true}
    budget: 1000000
    native_score: true

  shared_phi_model_value:
    figure: "future work (Figure 6.1)"
    title: "The shared first layer with a value head and a model head"
    algorithm: ddpg
    overrides: {shared_phi: true, value_head_weight: 1.0, model_head_weight: 1.0}
    budget: 1000000
    native_score: true

  # The reference with the book's two remedies (appendix B) at the values the sparse twins
  # use: its final actions switch from rail to rail, and dm_control's reward charges for
  # force. Claimed (future_work/claims.py): its final actions switch less and score higher.
  baseline_freed:
    figure: "remedy for 5.2"
    title: "The reference with a leaky critic and the actor kept off its tanh's tails"
    algorithm: ddpg
    overrides: {critic_activation: leaky_relu, actor_saturation_penalty: 1.0}
    budget: 1000000
    native_score: true

  sb3_defaults:
    figure: "cross-check"
    title: "stable-baselines3's DDPG defaults, dm_control's swing-up reward"
    algorithm: ddpg
    # Not a setting of the thesis: the stock configuration of benchmarks/crosscheck_sb3_defaults.py
    # (batch 256, both learning rates 1e-3, tau 0.005, no L2, 100 uniform warm-up steps, the
    # action at the critic's input, PyTorch's default final-layer scale 1/sqrt(300) =
    # 0.057735026918962574, OU noise with dt 0.01 and time limits bootstrapped).
    overrides: {batch_size: 256, actor_learning_rate: 0.001, critic_learning_rate: 0.001,
                critic_weight_decay: 0.0, target_update_rate: 0.005, replay_capacity: 1000000,
                warmup_steps: 100, warmup_policy: uniform, critic_action_layer: 0,
                actor_final_init: 0.057735026918962574, critic_final_init: 0.057735026918962574,
                noise_dt: 0.01, time_limit: bootstrap}
    task: {reward: swingup, observation: dm_control}
    budget: 50000

# A bridge expands into experiments of its own (ddpg.experiments.loading.Registry._expand_bridge):
# NAME_stock, NAME_stock+CHANGE, NAME_thesis (every change) and NAME_thesis-CHANGE (that
# change undone), each with the bridge's budget; run them in the pilot profile.
bridges:
  bridge:
    title: From a stock setting that learns to Table 4.1, one change at a time
    stock: sb3_defaults   # dm_control's swing-up reward and observation, 0.01 s steps
    budget: 200000
    # What Table 4.1 and the author's code set differently. (The replay memory, 1M at the
    # stock end and 500k in Table 4.1, stays at 1M: 200k steps fill neither.)
    changes:
      batch_32: {overrides: {batch_size: 32}}
      actor_lr_1e-4: {overrides: {actor_learning_rate: 0.0001}}
      tau_1e-3: {overrides: {target_update_rate: 0.001}}
      critic_l2: {overrides: {critic_weight_decay: 0.01}}
      warmup_50k: {overrides: {warmup_steps: 50000, warmup_policy: initial}}
      authors_noise: {overrides: {noise_dt: 1.0}}
      small_final_layers: {overrides: {actor_final_init: 0.003, critic_final_init: 0.0003,
                                       critic_action_layer: 1}}
      thesis_state: {task: {observation: state}}
      terminal_time_limit: {overrides: {time_limit: terminal}}
    # Undone together at the Table 4.1 end (NAME_thesis-A-B). Undoing the critic's L2 alone
    # makes Table 4.1 learn while adding it alone to the stock end does not stop it: does
    # the L2 hurt through the slow target updates?
    pairs:
      - [critic_l2, tau_1e-3]

# Analyses of the task itself, without learning (python -m ddpg analyse NAME; ddpg.experiments.analyses).
analyses:
  # The thesis's premise for its sparse-reward experiments (section 5.4): poor exploration
  # "was not the issue in the cart-pole". How often does the warm-up reach the band
  # |s1| < 0.01? The whole 100k-step warm-up of Figure 5.9's ten trials, replayed exactly
  # as training ran it (its first 10k and 50k steps are the warm-ups of Figures 5.6 to 5.8
  # and of the remedies, whose actors and noise are the same), and 20 episodes per trial
  # of two other explorations: the noise read with dt = 0.01 (stable-baselines3's reading,
  # the same variance, a correlation time of about 670 steps) and uniform random actions.
  exploration_reach:
    kind: exploration_reach
    title: How often the warm-up's exploration reaches the sparse reward's band
    experiment: sparse_k4_warmup100k
    trials: [0, 1, 2, 3, 4, 5, 6, 7, 8, 9]
    episodes: 20
    explorations:
      sb3_noise: {noise_dt: 0.01}
      uniform: {warmup_policy: uniform}

  reward_objective:
    kind: reward_objective
    title: What the reward asks of the pole
    # For each reward, discount (per control step) and control step: the best discounted
    # return from the hanging start of policies that swing up and hold the pole, and of
    # policies that never bring it within 0.5 rad of upright, by the cross-entropy method
    # over force sequences on the MJX twin (tasks.objective). 10 s episodes throughout.
    control_timesteps: [0.01, 0.05]
    episode_seconds: 10
    discounts: [0.99, 1.0]
    rewards:
      - {reward: handcrafted}                          # the thesis's: spin weight 0.2
      - {reward: handcrafted, params: {spin_cost: 0.1}}
      - {reward: handcrafted, params: {spin_cost: 0.05}}
      - {reward: handcrafted, params: {spin_cost: 0.03}}
      - {reward: handcrafted, params: {spin_cost: 0.01}}
      - {reward: handcrafted, params: {spin_cost: 0.0}}
      - {reward: sparse, params: {magnitude: 1.0}}
      - {reward: sparse, params: {magnitude: 4.0}}
      - {reward: swingup}                              # dm_control's own
    search: {population: 64, elites: 8, iterations: 30, feasibility_iterations: 20}
    seed: 0
  # A stored result keeps only what acts; this one asks the critic. It reruns the first
  # 100k steps of four full-profile trials of sparse_k4_warmup10k (a seed's run does not
  # depend on its budget, so these are those trials' first steps; most have pinned by
  # then), and evaluates each final critic on a grid of actions at the states of one fresh
  # episode of its actor (ddpg.experiments.critic_ranking).
  critic_ranking_sparse_k4:
    kind: critic_ranking
    title: Which action the sparse reward's critics rank highest
    experiment: sparse_k4_warmup10k
    steps: 100000
    trials: [0, 1, 2, 3]
    actions: 41
  # The same trials with one change, a remedy: a leaky ReLU in the critic (slope 0.01 below
  # zero), whose units cannot all stop passing gradient. Not the thesis: does the actor
  # leave the rail once its critic cannot go flat in the action?
  critic_ranking_sparse_k4_leaky:
    kind: critic_ranking
    title: The sparse reward's critics with a leaky ReLU
    experiment: sparse_k4_warmup10k
    overrides: {critic_activation: leaky_relu}
    steps: 100000
    trials: [0, 1, 2, 3]
    actions: 41
  # The leaky critic plus a second change: a cost on the actor's final pre-activation beyond
  # |z| = 3 (tanh 0.995), so that its tanh cannot sink into the flat tails where no slope of
  # the critic reaches it. Not the thesis: with both locks off, does the actor leave the rail?
  critic_ranking_sparse_k4_leaky_wall:
    kind: critic_ranking
    title: The sparse reward's leaky critics with the actor kept off its tanh's tails
    experiment: sparse_k4_warmup10k
    overrides: {critic_activation: leaky_relu, actor_saturation_penalty: 1.0}
    steps: 100000
    trials: [0, 1, 2, 3]
    actions: 41
  # The actor kept off its tanh's tails with the thesis's ReLU critic: which of the two
  # changes above does the freeing (the four reruns make a two-by-two design).
  critic_ranking_sparse_k4_wall:
    kind: critic_ranking
    title: The sparse reward's critics with the actor kept off its tanh's tails
    experiment: sparse_k4_warmup10k
    overrides: {actor_saturation_penalty: 1.0}
    steps: 100000
    trials: [0, 1, 2, 3]
    actions: 41
  # The same question of the reference, whose critics learn: a control for the measure.
  critic_ranking_baseline:
    kind: critic_ranking
    title: Which action the reference's critics rank highest
    experiment: baseline
    steps: 100000
    trials: [0, 1]
    actions: 41
