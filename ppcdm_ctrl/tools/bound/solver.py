"""The QP solver the bound uses (OSQP, with scipy's sparse matrices), imported on first use.

Neither is in the rig computer's core install: they come with the ``bound`` extra
(``pip install 'ppcdm[bound]'``, part of ``dev``). OSQP because the bound solves thousands of
small sparse QPs of one fixed sparsity pattern in a row: it updates the data in place and starts
each solve from the last solution, and its solution polishing makes the active set exact.
"""

from __future__ import annotations

from types import ModuleType

INSTALL_HINT = "pip install 'ppcdm[bound]'"


def osqp_module() -> ModuleType:
    """The ``osqp`` module.

    :raises ModuleNotFoundError: it is not installed; the message says how to install it.
    """
    try:
        import osqp
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(
            f"the control bound needs the QP solver OSQP (osqp is not installed): {INSTALL_HINT}",
            name=exc.name,
        ) from exc
    return osqp


def sparse_module() -> ModuleType:
    """``scipy.sparse`` (OSQP's matrix format).

    :raises ModuleNotFoundError: scipy is not installed; the message says how to install it.
    """
    try:
        from scipy import sparse
    except ModuleNotFoundError as exc:
        raise ModuleNotFoundError(
            f"the control bound needs scipy's sparse matrices (scipy is not installed): "
            f"{INSTALL_HINT}",
            name=exc.name,
        ) from exc
    return sparse
