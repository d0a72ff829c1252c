"""Child process of the atomicity test: write ever newer learned matrices to one file until killed.

State n: a big matrix whose weights all equal n + 1, step n, n history entries. Prints "ready" after
state 0 is on disk.
"""

import sys

import numpy as np

from aastar_ros.core import AdaptiveMatrix, LearnedMatrix, save_matrix

ROWS, DIMS = 2000, 6


def state(n: int) -> LearnedMatrix:
    rng = np.random.default_rng(0)
    moves = rng.uniform(-1, 1, size=(ROWS, DIMS))
    costs = rng.uniform(0.5, 2, size=ROWS)
    initial = AdaptiveMatrix(moves, costs, names=[f"joint_{j}" for j in range(DIMS)])
    current = initial.with_weights(np.full((ROWS, DIMS + 1), n + 1.0))
    history = tuple({"step": s + 1, "score": float(s)} for s in range(n))
    return LearnedMatrix(initial=initial, matrix=current, step=n, history=history, best=initial)


if __name__ == "__main__":
    path = sys.argv[1]
    save_matrix(path, state(0))
    print("ready", flush=True)
    n = 1
    while True:
        save_matrix(path, state(n))
        n += 1
