# Training settings for the large-scale floor (Section 5.2.1: 200 episodes). Why each differs from the
# simplified floor's is in docs/results.md ("How the learners were set up").
episodes: 200
gamma: 0.95
lr: 0.0005
batch_size: 64
buffer_size: 30000
learning_starts: 500
train_every: 1
target_update: 200
eps_start: 1.0
eps_end: 0.05
eps_fraction: 0.3
exploration: q_noise
td: per_agent
embed_dim: 16
hidden: [64, 64]
worst_case: return  # eq. (17): the group is chosen for reward and next state together
eval_every: 25
select: auto
cb:
  episodes: 40
  lr: 0.001
  batch_size: 64
  eps_start: 1.0
  eps_end: 0.1
  hidden: [64, 64]
