"""TensorDict keys shared by every part of codriver (docs/design.md, "Contracts").

Import these names; never retype a string key.
"""

OBSERVATION = "observation"
"""[B, F] float32: flat observation vector, layout documented per scenario."""
ACTION = "action"
"""[B, A] float32 in [-1, 1]: the EXECUTED action (after human mixing)."""
AGENT_ACTION = ("agent", "action")
"""[B, A]: what the policy proposed (exploration noise included)."""
AGENT_MEAN_ACTION = ("agent", "mean_action")
"""[B, A]: the policy's action without exploration noise (what a simulated human judges)."""
EXPERT_ACTION = ("expert", "action")
"""[B, A]: a scripted expert's own action where the executed one carries DART noise
(``ExpertPolicy(noise_std=...)``): the label of such a demonstration."""
HUMAN_ACTION = ("human", "action")
"""[B, A]: what the human gave, same normalised space; zeros where none."""
HUMAN_INTERVENE = ("human", "intervene")
"""[B, 1] bool: J of Hug-DRL eq. (2), the human had control this step."""
EPISODE = "episode"
"""[B, 1] int64: index of the episode in this env slot (bookkeeping and evaluation; Hug-DRL's
omega**l uses the learner's episode count that the trainer sets on the loss, not this)."""

REWARD = "reward"
DONE = "done"
TERMINATED = "terminated"
TRUNCATED = "truncated"
NEXT = "next"

REWARD_TERMS = "reward_terms"
"""("next", "reward_terms", name) [B, 1]: every named reward term, unweighted, every step."""
INFO = "info"
"""("next", "info", name) [B, ...]: scenario facts for evaluation."""


def reward_term(name: str) -> tuple[str, str, str]:
    """Key of a named reward term in a step's output: ("next", "reward_terms", name)."""
    return (NEXT, REWARD_TERMS, name)


def info(name: str) -> tuple[str, str, str]:
    """Key of a scenario fact in a step's output: ("next", "info", name)."""
    return (NEXT, INFO, name)
