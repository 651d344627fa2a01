"""Driving a method by hand in tests: ask, roll out, tell."""


def reward_of(task, data, weights):
    """The task's reward of the ProMP trajectory of ``weights`` (D,) for a DemoSet ``data``."""
    return task.rollout(data.promp.trajectory(weights, data.n_steps)).reward


def drive(method, task, data, n, batch=1):
    """n proposals asked in batches of ``batch`` and told; returns the proposals."""
    made = []
    while len(made) < n:
        proposals = method.ask(min(batch, n - len(made)))
        method.tell(proposals, [reward_of(task, data, p.weights) for p in proposals])
        made += proposals
    return made
