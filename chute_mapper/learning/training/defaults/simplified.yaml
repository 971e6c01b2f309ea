# Training settings for the simplified floor (Section 5.1: 300 episodes). Why each is what it is is in
# docs/results.md ("How the learners were set up").
episodes: 300
gamma: 0.99
lr: 0.001
batch_size: 256
buffer_size: 20000
learning_starts: 100
train_every: 1
target_update: 100
eps_start: 1.0
eps_end: 0.05
eps_fraction: 0.5
exploration: uniform_joint
# the paper's per-agent rewards in the TD target, as on the large floor; td: joint was the default until it lost
# to per_agent on the validation days of 5 seeds (docs/learning_ablation.md, "Q_CB on the states that matter")
td: per_agent
double_q: true  # used by td: joint only
# a learner-side price per chute taken (r_i - 0.1 a_i in the TD target; the floor's metrics are untouched): without it
# the greedy plan rests on near-zero Q' differences of quiet destinations and training does not settle. 0.1 has the
# most good validation checkpoints of 0.03, 0.1 and 0.3 over 5 seeds (docs/learning_ablation.md, "Q_CB on the states
# that matter", the 'chute price' rows)
chute_price: 0.1
embed_dim: 8
hidden: [64, 64]
worst_case: reward
# validation after every episode: chosen before the chute price, when training hopped between a good plan and a poor
# one and checkpoint selection needed many candidates, on the validation days of 5 seeds over every 10th episode
# (docs/learning_ablation.md, "Q_CB on the states that matter", the rows 'validation every episode'); it still
# decides for the learners that do not settle (DRMARL with Q_CB fitted once, random group selection)
eval_every: 1
select: auto
# many checkpoints are the same greedy plan (equal validation figures): keep the one with the better other statistic
# (for DRMARL the lower mean among equal worst groups) instead of the first
break_ties: true
cb:
  episodes: 300
  lr: 0.001
  batch_size: 64
  eps_start: 1.0
  eps_end: 0.1
  hidden: [64, 64]
