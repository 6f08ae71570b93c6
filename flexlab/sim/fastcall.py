"""Call a CasADi Function on NumPy arrays bound once, without converting DMs.

A plain call returns ``DM`` objects whose conversion to NumPy goes through
Python lists: for the 27 x 2000 states of one run that costs about as much
as the integration.  CasADi's buffer interface writes the result straight
into a NumPy array instead.  Errors raise as in a plain call.
"""

from __future__ import annotations

from typing import Sequence

import casadi as ca
import numpy as np


class BufferedCall:
    """``fn`` with the inputs ``inputs`` (others: zero / absent) and one dense output bound to arrays."""

    def __init__(self, fn: ca.Function, inputs: Sequence[int], output: int = 0):
        if not fn.sparsity_out(output).is_dense():
            raise ValueError(f"output {output} of {fn.name()} is not dense")
        self._buf, self._eval = fn.buffer()
        self._args = [np.zeros(fn.nnz_in(i)) for i in inputs]
        for i, arg in zip(inputs, self._args):
            self._buf.set_arg(i, memoryview(arg))
        self._out = np.zeros(fn.nnz_out(output))
        self._buf.set_res(output, memoryview(self._out))
        rows, cols = fn.size_out(output)
        self._shape = (cols, rows)

    def __call__(self, *values: np.ndarray) -> np.ndarray:
        """The output, transposed: row k is column k of CasADi's result (a fresh array)."""
        for arg, value in zip(self._args, values):
            arg[:] = np.ravel(value, order="F")
        self._eval()
        return self._out.reshape(self._shape).copy()


def pad_rows(rows: np.ndarray, n: int) -> np.ndarray:
    """``rows`` extended to ``n`` rows by repeating the last one (a map has a fixed size)."""
    return np.vstack([rows, np.repeat(rows[-1:], n - len(rows), axis=0)])
