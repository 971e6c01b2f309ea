"""Trainers: MARL (VDN DQN), group-specific MARL, the contextual-bandit predictor (Algorithm 1), DRMARL (Algorithm 2).

Split as pymarl does: ``loop.py`` runs episodes (the runner), ``controller.py`` holds the shared Q' and
chooses joint actions, ``learner.py`` owns the loss and the target network, ``groups.py`` chooses the
induction group of each step, ``cb.py`` trains and evaluates Q_CB, ``train.py`` maps each algorithm's
name to its trainer (``TRAINERS``) and runs a ``TrainJob``. Shared pieces: ``replay.py`` (one ring
buffer; ``Transition`` and ``Batch``), ``curves.py`` (the CSV curve logger), ``loop.linear_schedule``.
"""
