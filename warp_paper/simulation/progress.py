"""The progress bar of a run: tqdm's (:mod:`tqdm.auto`: a widget in a Jupyter notebook, text on a
terminal), with the steps done, the fractures and nodes so far, the rate and the time left.

It shows only where stderr is a terminal or in a notebook (tqdm's own test), and only once a run
has taken :data:`BAR_DELAY_S`, so a short run, and a run whose stderr goes to a file or a pipe,
print no bar.
"""

from __future__ import annotations

import sys

__all__ = ["RunProgress", "BAR_DELAY_S"]

BAR_DELAY_S = 1.0
"""A run shows its bar once it has taken this long [s]."""


class RunProgress:
    """A bar counting a run's steps up to ``total``, from ``initial`` (a resumed run's step).
    ``enabled=False`` shows nothing. :meth:`update` it with the Simulator after each step, or
    call it with a Run (the CLI's ``Run.execute(progress=...)``)."""

    def __init__(self, total: int, initial: int = 0, enabled: bool = True):
        from tqdm.auto import tqdm

        self.bar = tqdm(total=total, initial=initial, unit="step", disable=None if enabled else True,
                        delay=BAR_DELAY_S, dynamic_ncols=True, file=sys.stderr)

    def update(self, sim) -> None:
        self.bar.set_postfix(events=len(sim.events), nodes=sim.model.node_count, refresh=False)
        self.bar.update(sim.state.step - self.bar.n)

    def __call__(self, run) -> None:
        self.update(run.simulator)

    def close(self) -> None:
        self.bar.close()
