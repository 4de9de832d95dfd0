"""What the paper reports, stated once: the reproduction compares against these.

Delivered heat (eta * P * dt, 190 Wh per on-step) in Wh, from the paper's sweeps
(``shared/paper.tex``); a range is ``"low-high"``.
"""

BANG_BANG_WH = {30: 4370.0, 90: 10450.0}  # T0 20, target 60, at D = 30 and 90
PPO_WH = 3230.0  # the paper's PPO on the whole deadline sweep (17 on-steps)
UCB_RANGE_WH = (4180.0, 6460.0)  # the paper's MCTS on the deadline sweep
UCB_SIMULATIONS = 25_000  # per decision, in the paper
DEADLINES = (30, 45, 60, 75, 90)

PAPER_WH = {
    **{("bang-bang", "deadline", d): f"{wh:.0f}" for d, wh in BANG_BANG_WH.items()},
    **{("ppo", "deadline", d): f"{PPO_WH:.0f}" for d in DEADLINES},
    **{("mcts-ucb1", "deadline", d): f"{UCB_RANGE_WH[0]:.0f}-{UCB_RANGE_WH[1]:.0f}" for d in DEADLINES},
}
ORDER = ("bang-bang", "mcts-ucb1", "mcts-mctx", "latest-start", "ppo", "optimum")
