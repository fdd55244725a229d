"""The one Adam loop of the fits: the paper calibration, :func:`clutchjax.fit_targets` and the
robust controller designs.

:class:`AdamFit` is a fit between two steps (the iterate, the optimiser's state, the best point
so far, the loss history); :func:`resume` restores it from a
:class:`clutchjax.io.checkpoint.Checkpoint` that holds this run; :func:`adam_steps` runs Adam
on it until a step count or a patience without improvement, checkpointing as it goes.
"""

from __future__ import annotations

import dataclasses
import math
import time

import jax
import jax.numpy as jnp
import numpy as np
import optax

__all__ = ["AdamFit", "resume", "adam_steps", "IMPROVEMENT"]

IMPROVEMENT = 1e-4  # the relative decrease of the loss that counts as an improvement


@dataclasses.dataclass
class AdamFit:
    """A fit between two steps: the iterate ``u``, the optimiser's ``state``, the best point
    so far (``best_u``, ``best_loss``), the steps taken and the loss history."""

    u: jax.Array
    state: object
    best_u: jax.Array
    step: int = 0
    best_loss: float = math.inf
    history: list = dataclasses.field(default_factory=list)

    def arrays(self) -> dict:
        """The NumPy arrays a checkpoint stores (with the optimiser's state beside them)."""
        return dict(
            u=np.asarray(self.u),
            best_u=np.asarray(self.best_u),
            step=np.asarray(self.step),
            best_loss=np.asarray(self.best_loss),
            history=np.asarray(self.history, dtype=float),
        )


def resume(fit: AdamFit, ckpt, restart: bool, log, what: str = "loss", spec: str = ".4g"):
    """Restore ``fit`` from ``ckpt`` when it holds this run (and ``restart`` is false);
    returns the stored arrays, or None when the run starts afresh."""
    found = ckpt.resume(fit.state, {"u": fit.u}, log, restart)
    if found is None:
        return None
    fit.state, data = found
    fit.u, fit.best_u = jnp.asarray(data["u"]), jnp.asarray(data["best_u"])
    fit.step, fit.best_loss, fit.history = int(data["step"]), float(data["best_loss"]), [float(x) for x in data["history"]]
    log(f"resuming from {ckpt.path} at step {fit.step} (best {what} {fit.best_loss:{spec}})")
    return data


def adam_steps(fit: AdamFit, step, opt, steps: int, checkpoint_every: int, patience: int, save, log, *, name="loss", spec=".5f", since_best=0):
    """Adam steps on ``fit`` until ``steps``, or ``patience`` steps without a relative
    improvement of :data:`IMPROVEMENT` (counted from ``since_best``).
    ``step(u) -> (loss, grad, detail)`` (it refuses a non-finite loss; ``detail``: text for
    the progress line); ``save(since_best)`` checkpoints every ``checkpoint_every`` steps, at
    the last and at an early stop (None: no checkpoint)."""
    t0 = time.perf_counter()
    while fit.step < steps and since_best < patience:  # a resumed run that had stopped early stays stopped
        loss, grad, detail = step(fit.u)
        fit.history.append(loss)
        # the best is the lowest loss seen; patience counts the steps since one that lowered
        # it by more than IMPROVEMENT of itself
        since_best = 0 if loss < fit.best_loss * (1 - IMPROVEMENT) else since_best + 1
        if loss < fit.best_loss:
            fit.best_loss, fit.best_u = loss, fit.u
        updates, fit.state = opt.update(grad, fit.state, fit.u)
        fit.u = optax.apply_updates(fit.u, updates)
        fit.step += 1
        log(f"step {fit.step:4d}/{steps}  {name} {loss:{spec}}  best {fit.best_loss:{spec}}{detail}  ({time.perf_counter() - t0:.0f} s)")
        stop = since_best >= patience
        if save is not None and (fit.step % checkpoint_every == 0 or fit.step == steps or stop):
            save(since_best)
        if stop:
            log(f"no step lowered the {name} by more than {IMPROVEMENT:g} of it in {patience} steps: stopping early")
