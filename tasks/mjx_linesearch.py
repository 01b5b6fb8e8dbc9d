"""MJX's constraint-solver line search, stopped when it is done instead of padded out.

MJX runs the line search of its Newton solver as a `lax.scan` of `ls_iterations` (50
here) steps, each a `lax.cond` that turns into a no-op once the search has converged,
so that the loop can be differentiated in reverse mode. The solver runs at every one of
RK4's four stages (the cart-pole's slider limit is a constraint), and a search here
converges in about two iterations: the other ~48 no-op steps per search add up to
thousands of tiny kernels per environment step, a large share of a step on the CPU
(`benchmarks/throughput.py` measures a step with either loop).

`early_exit` is the same loop as a `lax.while_loop`: the same body applied the same
number of times, in the same order, so the physics is bit-identical (tested in
tests/tasks/test_tasks.py); it cannot be differentiated in reverse mode, which nothing here
needs. `mjx_step` applies it to one `mjx.step` while that step is traced, and leaves MJX
alone otherwise; if MJX no longer has the function this replaces, `mjx_step` is plain
`mjx.step`.
"""
from __future__ import annotations

import contextlib

import jax
from tasks.mjx_import import mjx

try:
    from mujoco.mjx._src import solver as _solver
except ImportError:  # pragma: no cover - a future MJX without this layout
    _solver = None

_NAME = "_while_loop_scan"  # solver._while_loop_scan(cond_fun, body_fun, init_val, max_iter)


def early_exit(cond_fun, body_fun, init_val, max_iter):
    """Apply body_fun while cond_fun holds, at most max_iter times: what MJX's scan
    computes, without the padding steps after cond_fun turns false."""
    def keep_going(carry):
        _, going, i = carry
        return going & (i < max_iter)

    def step(carry):
        value, _, i = carry
        value = body_fun(value)
        return value, cond_fun(value), i + 1

    return jax.lax.while_loop(keep_going, step, (init_val, cond_fun(init_val), 0))[0]


def available() -> bool:
    return _solver is not None and callable(getattr(_solver, _NAME, None))


@contextlib.contextmanager
def _early_exit_linesearch():
    # Swaps a module global of MJX for the duration of one trace; traces run one at a
    # time here, so no other trace sees the swap.
    if not available():
        yield
        return
    original = getattr(_solver, _NAME)
    setattr(_solver, _NAME, early_exit)
    try:
        yield
    finally:
        setattr(_solver, _NAME, original)


def mjx_step(model, data, fast_linesearch: bool):
    """`mjx.step(model, data)`, with the early-exit line search if `fast_linesearch`."""
    if not fast_linesearch:
        return mjx.step(model, data)
    with _early_exit_linesearch():
        return mjx.step(model, data)
