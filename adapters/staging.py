"""What an adapter whose solver compiles in the background shows (``runtime.staged.Staged``): ``configuration``,
``pending``, ``wait_compiled``, ``on_switch``. ``IKOptimizerBranch`` and ``TrajectoryIKBranch`` derive from it.

An adapter chooses its configuration (``_chosen``: ``tuning.choose``'s info), hands a ``Staged`` to ``_stage`` and
calls ``_staged.poll()`` at the start of every ``step``; ``_adopt`` takes the solver in use and its attributes
(at construction and after the switch). A CUDA graph captured before the switch keeps launching the kernels
and workspace it captured (the quick configuration's, kept alive): ``on_switch`` says when to capture again.
"""

from __future__ import annotations

from collections.abc import Callable

from newton_branch.runtime.staged import Staged


class BackgroundCompiled:
    """The background compile's state and control, for an adapter holding ``_staged`` and ``_chosen``."""

    _staged: Staged
    _chosen: dict

    def _stage(self, staged: Staged) -> None:
        self._staged, self._switch_callbacks = staged, []
        staged.on_switch(self._switched)
        self._adopt()

    def _adopt(self) -> None:
        """Take ``self._staged.solver`` and its configuration's attributes (the adapter's own)."""
        raise NotImplementedError

    def _switched(self, old: str, new: str) -> None:
        self._adopt()
        for callback in list(self._switch_callbacks):
            callback(self)

    @property
    def configuration(self) -> dict:
        """How the configuration in use was chosen: ``configuration`` (its name), ``source`` (given, tuned, cost
        model, rule; ``"quick"`` while one serves until the chosen one compiles: ``final`` names that), ``why``."""
        staged = self._staged
        if staged.configuration == staged.final.name:
            return self._chosen
        kept = {k: self._chosen[k] for k in ("structure", "rows") if k in self._chosen}
        return {"source": "quick", "configuration": staged.configuration, "why": staged.why, "final": staged.final.name, **kept}

    @property
    def pending(self) -> str | None:
        """The configuration compiling in another process (its name), or ``None``."""
        return self._staged.pending

    def wait_compiled(self, timeout: float | None = None) -> bool:
        """Wait up to ``timeout`` seconds (``None``: as long as it takes) for the background compile and switch to
        the chosen configuration once it has landed; whether that configuration runs now (``False``: timed out,
        or the compile failed and the quick one stays). A graph captured before keeps the kernels it captured."""
        return self._staged.wait(timeout)

    def on_switch(self, callback: Callable) -> Callable:
        """Call ``callback(self)`` right after the switch to the chosen configuration, e.g. to capture a CUDA graph
        again (one captured before keeps launching the quick configuration's kernels). Returns ``callback``."""
        self._switch_callbacks.append(callback)
        return callback
